"""The buildability checks on both cores: a forked helper judges designs beside solve, safely.

solve checks its complete designs in order until `wanted` of them are buildable or `top`
have been checked (workflows.buildable.check_designs). A design's verdicts are a pure
function of its record, the part meshes, the settings and the loads, so another process can
compute them. A ``Pool`` forks one helper per spare core (os.fork: the child already holds
every module, mesh and setting, so it starts in milliseconds; it only computes, touching no
database, file or terminal, and leaves by os._exit). solve forks it right after reading the
parts, and from then on:

- the helper warms up (``start``: manifold3d's pool on one thread, the parts' solids and
  hulls, the templates) while this process searches;
- ``ahead``: after each verification round, the designs that verified on every part so far
  (final from then on), best first, go to the helper, which judges them while this process
  verifies the others;
- ``ordered``: once the ranking is known, the verdicts are yielded in its order, taking those
  judged ahead; the rest are handed to the helper (the first free ones) or judged here (the
  one the caller waits for when nobody has it). The caller applies its stopping rule to them,
  so the verdicts it keeps are exactly the serial ones whatever the number of helpers, their
  speed or what they judged ahead; no design is started that the rule could not need, and a
  helper still judging when the caller stops is killed.

A helper that dies, stalls, or fails with anything but a GripError has its design judged
here (the same answer, or the same error with its traceback); an error on a design judged
ahead is not kept (the design is judged again in order, under its rank).

When a fork is safe (``fork_safe``): a fork copies only the calling thread, so a library whose
thread pool is running would reach the child as a copy of that pool's state without its
threads, and its next parallel call could wait for them forever. manifold3d links oneTBB, and
HiGHS has a pool of its own: helpers are forked only while neither is loaded in this process
(a fresh `gripdesign solve`; an in-process solve after an export or a solve, e.g. the demo
or the tests, judges everything here), and never inside FreeCAD. numpy's OpenBLAS stops its
threads around a fork (pthread_atfork), the child never touches DuckDB (solve forks between
closing the catalog and opening the search connection), and it writes nothing to the
parent's terminal (a progress bar's thread may hold its streams' locks).

One thread each: the checks' booleans are small, and manifold3d's pool gains them next to
nothing on two cores (``bench_buildable.py --calls``: 0.38 s on two cores, 0.40 s pinned to
one), while its idle worker spins, taking the core another process would judge a design on.
So each process that judges designs here starts the pool with one thread (``start``, e.g.
engine.fingers.single_thread_pool) before its first design.

Helpers: HELPERS_ENV of them when set (0: every design here), else one per usable core beyond
the first; none where a fork is not safe. A helper that gains no CPU time for STALL_S while
its design is awaited is taken for stuck: killed, and its design judged here.
"""
from __future__ import annotations

import os
import signal
import socket
import sys
import time
import warnings
from multiprocessing.connection import Connection, wait

from gripdesign.engine.errors import GripError

HELPERS_ENV = "GRIPDESIGN_CHECK_HELPERS"
POOLED = ("manifold3d", "highspy")  # modules whose thread pools a fork cannot carry (module docstring)
STALL_S = 3.0  # s: a helper awaited this long without gaining CPU time is stuck
POLL_S = 0.25  # s: how often an awaited helper's CPU time is read
DEPTH = 2  # items a helper holds at most: the one it judges and the next


def fork_safe() -> bool:
    """Whether this process may fork a helper (module docstring): Linux, no module with a thread
    pool a fork cannot carry loaded yet, and not inside FreeCAD (a host with threads and state
    of its own)."""
    return sys.platform.startswith("linux") and hasattr(os, "fork") and not any(m in sys.modules
                                                                                for m in (*POOLED, "FreeCAD"))


def helpers_wanted() -> int:
    """How many helper processes the checks use (module docstring); GripError on a bad HELPERS_ENV."""
    from gripdesign.engine.executors import usable_cores

    text = os.environ.get(HELPERS_ENV, "").strip()
    if text and not text.isdigit():
        raise GripError(f"{HELPERS_ENV}={text!r}: expected a whole number of helper processes (0: none)")
    if not fork_safe():
        return 0
    return int(text) if text else usable_cores() - 1


def _cpu_ticks(pid: int) -> int | None:
    """utime + stime (clock ticks) of process pid from /proc, or None when it cannot be read."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            fields = fh.read().rsplit(b")", 1)[1].split()
        return int(fields[11]) + int(fields[12])
    except (OSError, IndexError, ValueError):
        return None


class _Helper:
    """One forked helper and its socket; jobs: [(key, handed ahead?)] of the items sent to it and
    not answered yet, oldest first (it answers in that order; at most DEPTH, so that it finds
    its next item waiting when it answers one); ticks, since: its CPU time when last seen to
    grow, and when (the stall watchdog)."""

    def __init__(self, judge, start):
        mine, theirs = socket.socketpair()
        with warnings.catch_warnings():  # Python >= 3.12 warns of fork in a threaded process; see fork_safe
            warnings.simplefilter("ignore", DeprecationWarning)
            pid = os.fork()
        if pid == 0:  # the child: never returns
            mine.close()
            _serve(Connection(theirs.detach()), judge, start)
        theirs.close()
        self.pid, self.conn, self.jobs = pid, Connection(mine.detach()), []
        self.ticks, self.since = None, time.monotonic()

    @property
    def idle(self) -> bool:
        """Whether it can take one more item (fewer than DEPTH in hand)."""
        return len(self.jobs) < DEPTH

    def give(self, key, item, ahead: bool) -> None:
        """Send it (key, item), queued behind the items it has."""
        self.conn.send((key, item))
        if not self.jobs:
            self.ticks, self.since = _cpu_ticks(self.pid), time.monotonic()
        self.jobs.append((key, ahead))

    def stalled(self, now: float) -> bool:
        """Whether it gained no CPU time for STALL_S (read now; unreadable counts as gaining)."""
        ticks = _cpu_ticks(self.pid)
        if ticks is None or ticks != self.ticks:
            self.ticks, self.since = ticks, now
            return False
        return now - self.since >= STALL_S

    def stop(self) -> None:
        """Kill and reap it (it may be judging a design nobody needs any more)."""
        self.conn.close()
        try:
            os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
        except (ProcessLookupError, ChildProcessError):  # already gone, or reaped by someone else
            pass


def _serve(conn: Connection, judge, start) -> None:
    """A helper's loop: start(), then judge(item) for each (key, item) it is sent, replying (key,
    "ok", verdicts), (key, "error", GripError) or (key, "here", None) for any other failure; it
    leaves by os._exit whatever happens, so that nothing of the parent's program (its cleanup,
    its tests) runs twice."""
    code = 0
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the parent, which kills this
        # nothing of the parent's terminal: its streams' locks may have been held by another of
        # its threads (a progress bar's) when it forked
        warnings.simplefilter("ignore")
        sys.stdout = sys.stderr = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 - os._exit closes it
        if start is not None:
            start()
        while True:
            try:
                key, item = conn.recv()
            except EOFError:
                break
            conn.send((key, *_judged(judge, item)))
    except BaseException:  # noqa: BLE001 - the parent reads EOF and judges the design itself
        code = 1
    finally:
        os._exit(code)


class Pool:
    """`helpers` forked helpers that judge items with judge(item) (item: anything picklable, e.g. a
    DesignRecord; each known by a hashable key), each after calling start() (None: not); forked
    now, so that their start runs beside whatever this process does next; start_here() runs in
    this process before the first item it judges itself (None: not). ``ahead`` hands them
    items before the caller knows its order (solve: the designs that verified, during the later
    verification rounds); ``ordered`` then yields the verdicts in the caller's order, taking
    those already judged ahead. A context manager: leaving it kills and reaps the helpers."""

    def __init__(self, helpers: int, judge, start=None, start_here=None):
        self.judge, self.start_here, self.started = judge, start_here, False
        self.queue: list = []  # [(key, item)] handed ahead, not started yet
        self.judged: dict = {}  # key -> verdicts judged ahead (errors are judged again in order)
        self.helpers: list[_Helper] = []
        try:
            self.helpers = [_Helper(judge, start) for _ in range(helpers)]
        except BaseException:
            self.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        for h in self.helpers:
            h.stop()
        self.helpers = []

    def ahead(self, pairs: list) -> None:
        """[(key, item)], best first: what idle helpers (never this process) judge next, in that
        order, replacing what was queued before; returns at once."""
        known = set(self.judged) | self._flying()
        self.queue = [(k, item) for k, item in pairs if k not in known]
        self.pump()

    def pump(self) -> None:
        """Read the helpers' replies in hand and give idle helpers the next queued items."""
        _collect(self.helpers, {}, self.judged, block=False)
        for h in list(self.helpers):  # one item at a time: the caller's order may change what comes next
            while not h.jobs and self.queue:
                key, item = self.queue.pop(0)
                if key not in self.judged and not _give(self.helpers, h, key, item, ahead=True):
                    break

    def _flying(self) -> set:
        return {key for h in self.helpers for key, _ in h.jobs}

    def ordered(self, pairs: list, wanted: int, passes):
        """Yield judge(item) for each (key, item) of pairs, in order (module docstring), computed
        here and in the helpers, or taken from those judged ahead; wanted and passes(verdicts):
        the caller stops once `wanted` verdicts pass, so no process starts an item beyond those
        in hand that could still be needed. Helpers get the first free items; this process
        judges the one the caller waits for when nobody has it, else the next free one."""
        keys, items = [k for k, _ in pairs], dict(pairs)
        self.queue.clear()
        done = {k: ("ok", self.judged[k]) for k in keys if k in self.judged}
        found = 0
        try:
            for want, key in enumerate(keys):
                while key not in done:
                    _collect(self.helpers, done, self.judged, block=False)
                    if key in done:
                        break
                    later = keys[want:]
                    flying = self._flying()
                    room = wanted - found - sum(1 for k in later if k in done or k in flying)  # worth starting
                    room = _hand_out(self.helpers, [k for k in later if k not in done and k not in flying],
                                     items, room)
                    flying = self._flying()
                    free = [k for k in later if k not in done and k not in flying]
                    if key in free:  # the serial loop would judge it now: its error is raised now
                        done[key] = self._here(items[key], raise_now=True)
                    elif room > 0 and free:  # ahead of the caller: an error waits until the caller gets there
                        done[free[0]] = self._here(items[free[0]], raise_now=False)
                    else:
                        _collect(self.helpers, done, self.judged, block=True)
                status, value = done.pop(key)
                if status == "error":
                    raise value
                value = self._here(items[key], raise_now=True)[1] if status == "here" else value
                found += bool(passes(value))
                yield value
        finally:
            self.close()

    def _here(self, item, raise_now: bool) -> tuple:
        """(status, value) of item judged in this process (start_here() first, once); an error is
        raised now when the serial loop would meet it now, else kept for later."""
        if not self.started and self.start_here is not None:
            self.start_here()
        self.started = True
        return ("ok", self.judge(item)) if raise_now else _judged(self.judge, item)


def _judged(judge, item) -> tuple:
    """(status, value) of judge(item) as a helper replies it."""
    try:
        return "ok", judge(item)
    except GripError as exc:
        return "error", exc
    except Exception:  # noqa: BLE001 - judged again if the caller gets there, and raised then
        return "here", None


def _give(pool: list, h: _Helper, key, item, ahead: bool) -> bool:
    """Hand h an item; a helper that died meanwhile leaves the pool (False)."""
    try:
        h.give(key, item, ahead)
        return True
    except OSError:
        h.stop()
        pool.remove(h)
        return False


def _hand_out(pool: list, free: list, items: dict, room: int) -> int:
    """Give idle helpers the first of the free keys, `room` of them at most; returns the room left."""
    free = list(free)
    for h in list(pool):
        while h in pool and h.idle and free and room > 0:
            key = free.pop(0)
            if _give(pool, h, key, items[key], ahead=False):
                room -= 1
            else:
                free.insert(0, key)
    return room


def _collect(pool: list, done: dict, judged: dict, block: bool) -> None:
    """Read the busy helpers' replies into done (key -> (status, value)); a reply to an item
    handed ahead goes to judged too when it is a verdict, and nowhere else (an error is judged
    again in order). When block, wait until one replies or stalls; a dead or stalled helper
    leaves the pool, and its item (unless it was handed ahead) is marked to be judged here."""
    while True:
        busy = [h for h in pool if h.jobs]
        if not busy:
            return
        ready = wait([h.conn for h in busy], timeout=POLL_S if block else 0)  # a dead one's EOF too
        now = time.monotonic()
        for h in busy:
            if h.conn in ready:
                try:
                    key, status, value = h.conn.recv()
                except (EOFError, OSError):
                    _drop(pool, h, done)
                    continue
                ahead = h.jobs.pop(0)[1]
                h.ticks, h.since = _cpu_ticks(h.pid), now  # its next item starts now
                if not ahead:
                    done[key] = (status, value)
                elif status == "ok":
                    judged[key] = value
                    done[key] = (status, value)
            elif block and h.stalled(now):
                _drop(pool, h, done)
        if ready or not block or len(busy) != len([h for h in pool if h.jobs]):
            return


def _drop(pool: list, h: _Helper, done: dict) -> None:
    """A helper that died or stalled: its item is judged here (one handed ahead is simply free
    again); it is killed and leaves the pool."""
    for key, ahead in h.jobs:
        if not ahead:
            done[key] = ("here", None)
    h.jobs = []
    h.stop()
    pool.remove(h)
