"""The buildability checks on every core: forked helper processes judge designs beside solve.

solve checks its complete designs in order until `wanted` of them are buildable or `top`
have been checked (workflows.buildable.check_designs). A design's verdicts are a pure
function of its record, the part meshes, the settings and the loads, so another process can
compute them. ``ordered`` forks one helper per spare core (os.fork: the child already holds
every module, mesh and setting, so it starts in milliseconds, where a fresh interpreter
spends about 1.3 s importing; it only computes, touching no database, file or terminal, and
leaves by os._exit), hands each helper the next design nobody has started while this process
judges another, and yields the verdicts in design order. The caller applies its stopping rule
to them, so the verdicts it keeps are exactly the serial ones whatever the number of helpers
or their speed; no design is started that the rule could not need, and a helper still judging
when the caller stops is killed. A helper that dies, or fails with anything but a GripError,
has its design judged here (the same answer, or the same error with its traceback).

Helpers: HELPERS_ENV of them when set (0: every design here), else one per usable core
beyond the first, on Linux only (fork is the platform's own there; macOS and Windows judge
everything here). manifold3d's thread pool survives the fork (tests/test_checkpool.py runs
booleans in forked children of a process that used it, and compares every verdict with the
serial ones).
"""
from __future__ import annotations

import os
import signal
import socket
import sys
import warnings
from multiprocessing.connection import Connection, wait

from gripdesign.engine.errors import GripError

HELPERS_ENV = "GRIPDESIGN_CHECK_HELPERS"


def helpers_wanted() -> int:
    """How many helper processes the checks use (module docstring); GripError on a bad HELPERS_ENV."""
    from gripdesign.engine.executors import usable_cores

    text = os.environ.get(HELPERS_ENV, "").strip()
    if text:
        if not text.isdigit():
            raise GripError(f"{HELPERS_ENV}={text!r}: expected a whole number of helper processes (0: none)")
        return int(text) if hasattr(os, "fork") else 0
    return usable_cores() - 1 if sys.platform.startswith("linux") else 0


class _Helper:
    """One forked helper and its socket; job: the index of the design it is judging, or None."""

    def __init__(self, judge):
        mine, theirs = socket.socketpair()
        with warnings.catch_warnings():  # Python >= 3.12 warns of fork in a threaded process; the child only computes
            warnings.simplefilter("ignore", DeprecationWarning)
            pid = os.fork()
        if pid == 0:  # the child: never returns
            mine.close()
            _serve(Connection(theirs.detach()), judge)
        theirs.close()
        self.pid, self.conn, self.job = pid, Connection(mine.detach()), None

    def stop(self) -> None:
        """Kill and reap it (it may be judging a design nobody needs any more)."""
        self.conn.close()
        try:
            os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
        except (ProcessLookupError, ChildProcessError):  # already gone, or reaped by someone else
            pass


def _serve(conn: Connection, judge) -> None:
    """A helper's loop: judge(index) for each index it is sent, replying (index, "ok",
    verdicts), (index, "error", GripError) or (index, "here", None) for any other failure;
    it leaves by os._exit whatever happens, so that nothing of the parent's program (its
    cleanup, its tests) runs twice."""
    code = 0
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the parent, which kills this
        while True:
            try:
                index = conn.recv()
            except EOFError:
                break
            conn.send((index, *_judged(judge, index)))
    except BaseException:  # noqa: BLE001 - the parent reads EOF and judges the design itself
        code = 1
    finally:
        os._exit(code)


def ordered(count: int, judge, wanted: int, passes, helpers: int):
    """Yield judge(0), judge(1), ... judge(count - 1) in order (module docstring), computed
    here and in `helpers` forked processes; wanted and passes(verdicts): the caller stops once
    `wanted` verdicts pass, so no process starts a design beyond those in hand that could
    still be needed (a wasted design would only take the core manifold3d's threads use)."""
    pool: list[_Helper] = []
    try:
        pool = [_Helper(judge) for _ in range(helpers)]
        done, taken, found = {}, set(), 0
        for want in range(count):
            while want not in done:
                _collect(pool, done, block=False)
                room = wanted - found - sum(1 for i in taken if i >= want)  # designs worth starting now
                mine = want if want not in taken else _first_free(count, taken, room)
                if mine is not None:  # this process's next design: the one wanted when nobody has it
                    taken.add(mine)
                    room -= 1
                _hand_out(pool, count, taken, room)
                if mine == want:  # the serial loop would judge it now: its error is raised now
                    done[mine] = ("ok", judge(mine))
                elif mine is not None:  # ahead of the caller: an error waits until the caller gets there
                    done[mine] = _judged(judge, mine)
                elif want not in done:
                    _collect(pool, done, block=True)
            status, value = done.pop(want)
            if status == "error":
                raise value
            value = judge(want) if status == "here" else value
            found += bool(passes(value))
            yield value
    finally:
        for h in pool:
            h.stop()


def _judged(judge, index: int) -> tuple:
    """(status, value) of judge(index) as a helper replies it."""
    try:
        return "ok", judge(index)
    except GripError as exc:
        return "error", exc
    except Exception:  # noqa: BLE001 - judged again if the caller gets there, and raised then
        return "here", None


def _first_free(count: int, taken: set, room: int):
    """The first design nobody has taken, when there is room for one more; else None."""
    return next((i for i in range(count) if i not in taken), None) if room > 0 else None


def _hand_out(pool: list, count: int, taken: set, room: int) -> None:
    """Give idle helpers the first designs nobody has taken, `room` of them at most."""
    for h in pool:
        if h.job is not None:
            continue
        index = _first_free(count, taken, room)
        if index is None:
            return
        try:
            h.conn.send(index)
        except OSError:  # it died: _collect reads its EOF
            continue
        h.job = index
        taken.add(index)
        room -= 1


def _collect(pool: list, done: dict, block: bool) -> None:
    """Read the busy helpers' replies (waiting for one when block); a dead helper's design
    is marked to be judged here, and the helper leaves the pool."""
    busy = [h for h in pool if h.job is not None]
    if not busy:
        return
    ready = wait([h.conn for h in busy], timeout=None if block else 0)  # a dead one's EOF too
    for h in busy:
        if h.conn not in ready:
            continue
        try:
            index, status, value = h.conn.recv()
        except (EOFError, OSError):
            done[h.job] = ("here", None)
            h.job = None
            h.stop()
            pool.remove(h)
            continue
        h.job = None
        done[index] = (status, value)
