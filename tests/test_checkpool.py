"""The checks on several cores (workflows.checkpool): the verdicts are the serial ones whatever
the number of helper processes, their speed, their deaths and their errors; no helper outlives
the call; manifold3d works in a helper forked from a process that used it."""
from __future__ import annotations

import os
import time

import manifold3d as m3
import pytest

from gripdesign.engine.errors import GripError
from gripdesign.workflows import buildable, checkpool
from buildable_checks import check_call
from small_family import CONTACTS, write_family
from store_checks import project_with


def _serial(count, judge, wanted, passes):
    """The caller's loop without helpers: judge in order until `wanted` pass."""
    out, found = [], 0
    for i in range(count):
        if found >= wanted:
            break
        out.append(judge(i))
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
    """Designs that pass or not, judged at different speeds (the later ones faster, so helpers
    finish out of order): the same verdicts as the serial loop, for every stopping rule."""
    parent = os.getpid()

    def judge(i):
        time.sleep(0.002 * ((7 * i) % 5) if os.getpid() != parent else 0.001)
        return (i, i % 3 == 1)

    count = 12
    want = _serial(count, judge, wanted, _passes)
    got = _consume(checkpool.ordered(count, judge, wanted, _passes, helpers), wanted, _passes)
    assert got == want
    assert _gone(forked)


def test_a_helper_that_dies_has_its_design_judged_here(forked):
    parent = os.getpid()

    def judge(i):
        if os.getpid() != parent:
            os._exit(3)  # every helper dies on its first design
        return (i, False)

    got = _consume(checkpool.ordered(6, judge, 10, _passes, 2), 10, _passes)
    assert got == [(i, False) for i in range(6)]
    assert _gone(forked)


def test_a_helpers_grip_error_is_raised_where_the_serial_loop_meets_it(forked):
    def judge(i):
        if i == 3:
            raise GripError("design 4: a finger is 90 deg off its jaw", "/proj")
        return (i, False)

    with pytest.raises(GripError) as err:
        _consume(checkpool.ordered(6, judge, 10, _passes, 2), 10, _passes)
    assert str(err.value) == "/proj: design 4: a finger is 90 deg off its jaw" and err.value.path == "/proj"
    assert _gone(forked)
    # ... and not at all when the stopping rule comes first (two designs pass before it)
    good = lambda i: (i, i < 2) if i != 3 else judge(i)  # noqa: E731
    assert _consume(checkpool.ordered(6, good, 2, _passes, 2), 2, _passes) == [(0, True), (1, True)]
    assert _gone(forked)


def test_a_helpers_bug_is_judged_here_with_its_traceback(forked):
    parent = os.getpid()

    def judge(i):
        if i == 2:
            raise ZeroDivisionError("a bug")
        if os.getpid() != parent and i == 1:
            raise KeyError("a bug only in the helper")
        return (i, False)

    stream = checkpool.ordered(5, judge, 10, _passes, 1)
    assert next(stream) == (0, False)  # this process judged index 2 meanwhile: its error waits
    assert next(stream) == (1, False)  # the helper's KeyError: judged here again
    with pytest.raises(ZeroDivisionError):
        next(stream)
    stream.close()
    # a stop before the bug: never raised, as in the serial loop
    early = lambda i: (i, True) if i < 2 else judge(i)  # noqa: E731
    assert _consume(checkpool.ordered(5, early, 2, _passes, 1), 2, _passes) == [(0, True), (1, True)]
    assert _gone(forked) and len(forked) == 2


def test_manifold3d_in_helpers_forked_from_a_process_that_used_it():
    sphere = m3.Manifold.sphere(10.0, 64)

    def judge(i):
        cube = m3.Manifold.cube([6.0, 6.0, 6.0]).translate([4.0 + 0.5 * i, 1.0, -2.0])
        return ((sphere - cube).volume(), len((sphere ^ cube).decompose()))

    judge(0)  # the thread pool is running in this process before any fork
    want = [judge(i) for i in range(8)]
    assert _consume(checkpool.ordered(8, judge, 100, lambda v: False, 2), 100, lambda v: False) == want


@pytest.mark.parametrize("value", ["x", "-1", "1.5"])
def test_a_bad_helper_count_is_one_clear_error(value, monkeypatch):
    monkeypatch.setenv(checkpool.HELPERS_ENV, value)
    with pytest.raises(GripError, match=checkpool.HELPERS_ENV):
        checkpool.helpers_wanted()


@pytest.fixture(scope="module")
def captured(tmp_path_factory):
    """The check_designs call of a solve of the 45 mm family (its designs, meshes, settings)."""
    root = tmp_path_factory.mktemp("pool")
    return check_call(project_with(root, write_family(root / "parts"), CONTACTS))


@pytest.mark.parametrize("wanted", [3, 100])
def test_check_designs_on_helpers_gives_the_serial_verdicts(captured, wanted, forked):
    """Every complete design of the family (wanted 100: all checked) and solve's default stop:
    the same verdict dicts, in the same order, with 0, 1 and 2 helpers."""
    args, kwargs = captured
    runs = [buildable.check_designs(*args, **kwargs, top=8, wanted=wanted, helpers=h) for h in (0, 1, 2)]
    first = list(runs[0].items())
    assert len(first) >= 3
    for other in runs[1:]:
        assert list(other.items()) == first
    assert _gone(forked)
