"""The checks on both cores (workflows.checkpool): the verdicts are the serial ones whatever the
number of helper processes, their speed, their deaths, stalls and errors, and whatever was
judged ahead; no helper outlives the call; helpers fork only where it is safe; a fresh
`gripdesign solve` uses them and prints exactly what it prints without them."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from gripdesign.engine.errors import GripError
from gripdesign.workflows import checkpool
from small_family import CONTACTS, write_family
from store_checks import project_with


def _serial(items, judge, wanted, passes):
    """The caller's loop without helpers: judge in order until `wanted` pass."""
    out, found = [], 0
    for item in items:
        if found >= wanted:
            break
        out.append(judge(item))
        found += passes(out[-1])
    return out


def _consume(stream, wanted, passes):
    """check_designs' loop: the next verdict only while fewer than `wanted` passed."""
    out, found = [], 0
    try:
        while found < wanted:
            try:
                v = next(stream)
            except StopIteration:
                break
            out.append(v)
            found += passes(v)
    finally:
        stream.close()
    return out


def _passes(v):
    return v[1]


def _pairs(count):
    return [(f"k{i}", i) for i in range(count)]


@pytest.fixture
def forked(monkeypatch):
    """The pids of the helpers forked during the test; every one must be gone (killed and
    reaped) when the call that forked it returns."""
    pids, fork = [], os.fork

    def recording():
        pid = fork()
        if pid:
            pids.append(pid)
        return pid

    monkeypatch.setattr(os, "fork", recording)
    return pids


def _gone(pids) -> bool:
    for pid in pids:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            continue
        return False
    return True


@pytest.mark.parametrize("helpers", [1, 2, 3])
@pytest.mark.parametrize("wanted", [1, 2, 5, 100])
def test_ordered_gives_the_serial_verdicts(helpers, wanted, forked):
    """Items that pass or not, judged at different speeds (helpers finish out of order): the
    same verdicts as the serial loop, for every stopping rule."""
    parent = os.getpid()

    def judge(i):
        time.sleep(0.002 * ((7 * i) % 5) if os.getpid() != parent else 0.001)
        return (i, i % 3 == 1)

    want = _serial(range(12), judge, wanted, _passes)
    with checkpool.Pool(helpers, judge) as pool:
        got = _consume(pool.ordered(_pairs(12), wanted, _passes), wanted, _passes)
    assert got == want
    assert _gone(forked) and len(forked) == helpers


@pytest.mark.parametrize("ahead", [[0, 1, 2], [5, 3, 0], list(range(12))])
def test_items_judged_ahead_are_taken_not_judged_again(ahead, forked, tmp_path):
    """Items handed ahead (in any order, some never needed) give the same verdicts, and this
    process judges none of those the helper answered before the caller asked."""
    parent, mine = os.getpid(), []

    def judge(i):
        if os.getpid() == parent:
            mine.append(i)
        return (i, i % 4 == 0)

    want = _serial(range(12), judge, 3, _passes)
    mine.clear()
    pool = checkpool.Pool(1, judge)
    pool.ahead([(f"k{i}", i) for i in ahead])
    deadline = time.monotonic() + 20.0
    while len(pool.judged) < len(ahead) and time.monotonic() < deadline:
        time.sleep(0.01)
        pool.pump()
    assert sorted(pool.judged) == sorted(f"k{i}" for i in ahead)
    got = _consume(pool.ordered(_pairs(12), 3, _passes), 3, _passes)
    assert got == want
    assert not set(mine) & set(ahead)
    assert _gone(forked)


def test_an_error_judged_ahead_is_judged_again_in_order(forked):
    """A helper's GripError on an item handed ahead is not kept (solve hands designs ahead under
    a placeholder id, which an error message would name): the item the caller gives under that
    key is judged again, and its error met where the serial loop meets it."""
    def judge(i):
        if abs(i) == 2:
            raise GripError(f"item {i} fails")
        return (i, False)

    pool = checkpool.Pool(1, judge)
    pool.ahead([("k2", -2)])
    time.sleep(0.3)
    pool.pump()
    with pytest.raises(GripError, match=r"^item 2 fails$"):
        _consume(pool.ordered(_pairs(5), 10, _passes), 10, _passes)
    assert _gone(forked)


def test_a_helper_that_dies_has_its_items_judged_here(forked):
    parent = os.getpid()

    def judge(i):
        if os.getpid() != parent:
            os._exit(3)  # every helper dies on its first item
        return (i, False)

    with checkpool.Pool(2, judge) as pool:
        got = _consume(pool.ordered(_pairs(6), 10, _passes), 10, _passes)
    assert got == [(i, False) for i in range(6)]
    assert _gone(forked)


def test_a_stalled_helper_is_killed_and_its_item_judged_here(forked, monkeypatch):
    """A helper asleep on its item (no CPU time gained, as one waiting on a lock forever) is
    killed after STALL_S; without the watchdog this call would never return."""
    monkeypatch.setattr(checkpool, "STALL_S", 0.5)
    parent = os.getpid()

    def judge(i):
        if os.getpid() != parent:
            time.sleep(3600)
        return (i, True)

    def hung(*_):
        raise AssertionError("the stalled helper was never given up on")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(30)
    try:
        with checkpool.Pool(1, judge) as pool:
            got = _consume(pool.ordered(_pairs(4), 4, _passes), 4, _passes)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert got == [(i, True) for i in range(4)]
    assert _gone(forked)


def test_a_helpers_grip_error_is_raised_where_the_serial_loop_meets_it(forked):
    def judge(i):
        if i == 3:
            raise GripError("design 4: a finger is 90 deg off its jaw", "/proj")
        return (i, False)

    with pytest.raises(GripError) as err:
        with checkpool.Pool(2, judge) as pool:
            _consume(pool.ordered(_pairs(6), 10, _passes), 10, _passes)
    assert str(err.value) == "/proj: design 4: a finger is 90 deg off its jaw" and err.value.path == "/proj"
    assert _gone(forked)
    # ... and not at all when the stopping rule comes first (two items pass before it)
    good = lambda i: (i, i < 2) if i != 3 else judge(i)  # noqa: E731
    with checkpool.Pool(2, good) as pool:
        assert _consume(pool.ordered(_pairs(6), 2, _passes), 2, _passes) == [(0, True), (1, True)]
    assert _gone(forked)


def test_a_helpers_bug_is_judged_here_with_its_traceback(forked):
    parent = os.getpid()

    def judge(i):
        if i == 2:
            raise ZeroDivisionError("a bug")
        if os.getpid() != parent and i == 0:
            raise KeyError("a bug only in the helper")
        return (i, False)

    pool = checkpool.Pool(1, judge)
    stream = pool.ordered(_pairs(5), 10, _passes)
    assert next(stream) == (0, False)  # the helper's KeyError: judged here again
    assert next(stream) == (1, False)
    with pytest.raises(ZeroDivisionError):
        next(stream)
    stream.close()
    assert _gone(forked)


def test_start_runs_once_in_each_helper_and_start_here_before_this_process_judges(forked, tmp_path):
    log = tmp_path / "starts"

    def note(what):
        def start():
            with open(log, "a", encoding="utf-8") as fh:
                fh.write(f"{what}:{os.getpid()}\n")
        return start

    parent = os.getpid()

    def judge(i):
        if os.getpid() != parent:
            os._exit(3)  # the helper dies on its first item: this process judges them all
        return (i, False)

    with checkpool.Pool(1, judge, note("helper"), start_here=note("here")) as pool:
        assert _consume(pool.ordered(_pairs(6), 10, _passes), 10, _passes) == [(i, False) for i in range(6)]
    lines = sorted(log.read_text(encoding="utf-8").split())
    assert lines == sorted([f"helper:{forked[0]}", f"here:{parent}"])


@pytest.mark.parametrize("value", ["x", "-1", "1.5"])
def test_a_bad_helper_count_is_one_clear_error(value, monkeypatch):
    monkeypatch.setenv(checkpool.HELPERS_ENV, value)
    with pytest.raises(GripError, match=checkpool.HELPERS_ENV):
        checkpool.helpers_wanted()


def test_no_helper_where_a_pool_a_fork_cannot_carry_is_loaded(monkeypatch):
    """This test process has used manifold3d (oneTBB): no fork, whatever the setting."""
    import manifold3d  # noqa: F401

    monkeypatch.setenv(checkpool.HELPERS_ENV, "2")
    assert not checkpool.fork_safe() and checkpool.helpers_wanted() == 0


def _python(code: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, env={**os.environ, **(env or {})}, check=False)


@pytest.mark.parametrize("pinned", [True, False])
def test_single_thread_pool_starts_manifold3d_without_a_worker(pinned):
    """After single_thread_pool, booleans run on this thread alone (the process gains no thread);
    without it, oneTBB starts a worker per further core (the test needs two cores to fail)."""
    if len(os.sched_getaffinity(0)) < 2:
        pytest.fail("this test needs two usable cores")
    res = _python(f"""
        import os
        from gripdesign.engine.fingers import manifold_module, single_thread_pool
        allowed = os.sched_getaffinity(0)
        before = len(os.listdir("/proc/self/task"))
        if {pinned}:
            single_thread_pool()
        m3 = manifold_module()
        s = m3.Manifold.sphere(10.0, 200)
        for i in range(5):
            (s - s.translate([1.0 + i, 0.0, 0.0])).volume()
        print(before, len(os.listdir("/proc/self/task")), os.sched_getaffinity(0) == allowed)
    """)
    assert res.returncode == 0, res.stderr
    before, after, restored = res.stdout.split()
    assert (int(after) == int(before)) == pinned, res.stdout
    assert restored == "True"  # the pin is lifted: this thread may run on every core again


_COUNTED = """
    import json, os, sys
    from gripdesign.workflows import checkpool
    here = []
    original = checkpool.Pool._here
    def counted(self, item, raise_now):
        here.append(item.id)
        return original(self, item, raise_now)
    checkpool.Pool._here = counted
    forks = []
    fork = os.fork
    def recording():
        pid = fork()
        if pid:
            forks.append(pid)
        return pid
    os.fork = recording
    from gripdesign.plugin.cli import main
    sys.argv = ["gripdesign", "solve", "-p", {proj!r}, "--json"]
    try:
        main()
    finally:
        sys.stderr.write("COUNTS " + json.dumps({{"forks": len(forks), "here": here}}) + "\\n")
"""


def _solve_json(proj, env=None) -> tuple[dict, dict]:
    res = _python(_COUNTED.format(proj=str(proj)), env)
    assert res.returncode == 0, res.stderr[-2000:]
    counts = json.loads(res.stderr.rsplit("COUNTS ", 1)[1])
    return json.loads(res.stdout), counts


def _without_timings(doc):
    if isinstance(doc, dict):
        return {k: _without_timings(v) for k, v in doc.items() if not k.endswith("seconds")}
    if isinstance(doc, list):
        return [_without_timings(v) for v in doc]
    return doc


@pytest.fixture(scope="module")
def family(tmp_path_factory):
    root = tmp_path_factory.mktemp("pool")
    return project_with(root, write_family(root / "parts"), CONTACTS)


def test_a_fresh_solve_checks_on_a_helper_and_prints_the_same(family):
    """`gripdesign solve --json` in a fresh process forks one helper on two cores, which judges
    designs (this process judges fewer than were checked), and prints exactly what a solve with
    GRIPDESIGN_CHECK_HELPERS=0 prints, timings aside; the helper is gone afterwards."""
    if len(os.sched_getaffinity(0)) < 2:
        pytest.fail("this test needs two usable cores")
    with_helper, counts = _solve_json(family)
    serial, none = _solve_json(family, {checkpool.HELPERS_ENV: "0"})
    assert counts["forks"] == 1 and none["forks"] == 0
    assert with_helper["buildable_checked"] >= 3
    assert len(counts["here"]) < with_helper["buildable_checked"]
    assert _without_timings(with_helper) == _without_timings(serial)


def _alive(pid: int) -> bool:
    """Whether pid runs (a zombie waiting for its reaper counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] not in (b"Z", b"X")
    except FileNotFoundError:
        return False


@pytest.mark.parametrize("busy", [False, True])
def test_a_helper_leaves_when_its_solve_is_killed(busy, tmp_path):
    """A solve killed with SIGKILL (no cleanup runs) leaves no helper behind: an idle helper
    reads EOF, a busy one fails to send its answer, and both leave."""
    where = tmp_path / "pid"
    code = textwrap.dedent(f"""
        import os, signal, sys, time
        from gripdesign.workflows import checkpool
        pool = checkpool.Pool(1, lambda i: time.sleep(1.0) or (i, True))
        if {busy}:
            pool.ahead([("k0", 0)])
            time.sleep(0.2)
        open({str(where)!r}, "w").write(str(pool.helpers[0].pid))
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    res = subprocess.run([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         timeout=120, check=False)
    assert res.returncode == -signal.SIGKILL
    pid = int(where.read_text())
    deadline = time.monotonic() + 20.0
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    try:
        assert not _alive(pid)
    finally:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)
