"""A solve reads a snapshot and never damages the stored designs (issue 14), with real processes.

- While a `gripdesign solve` is paused in its search (test-only hook
  TEST_PAUSE=search; the catalog is closed there), `add-part --replace` of a
  part being solved commits at once (GRIPDESIGN_LOCK_WAIT=2 would refuse a wait) and
  deletes that part's old shard files; the solve still reads them (hard links in its
  search folder), finishes its search and, since a solved part changed, refuses to store
  with one line ("solve again"), exit 2, leaving the previous designs as they were.
- A solve killed with SIGKILL in its search, in its verification, inside the transaction
  that stores its designs (just before COMMIT), or at timed moments from its start,
  leaves the previous solve's designs readable and identical (`gripdesign designs
  --json`), the project sound (`check`), and the next solve removes the killed one's
  search folder and stores normally.
"""
from __future__ import annotations

import json
import signal
import time

import pytest
from bad_inputs import procs

from store_checks import project_with
from gripdesign.store.catalog import Project
from gripdesign.workflows.check import check_project
from gripdesign.store.search import TMP_DIR

N = 40  # contacts per part


@pytest.fixture
def solved(tmp_path, cube_parts):
    """A project holding cube and cube2 (added in-process), solved once by a real process; returns
    (project, that solve's designs JSON)."""
    proj = project_with(tmp_path, [cube_parts["cube"], cube_parts["cube2"]], N)
    r = procs.run("solve", "-p", proj, "--json")
    assert r.returncode == 0, r.stderr
    return proj, _designs(proj)


def _designs(project) -> dict:
    r = procs.run("designs", "-p", project, "--json")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    return json.loads(r.stdout)


def test_replacing_a_solved_part_mid_search_neither_blocks_nor_breaks_the_solve(solved, cube_parts, tmp_path):
    project, before = solved
    with Project.open(project, read_only=True) as pr:
        old = pr.part("cube2")
    paused, resume = tmp_path / "paused", tmp_path / "resume"
    solver = procs.start("solve", "-p", project, "--json", TEST_PAUSE="search",
                         TEST_PAUSE_FILE=paused, TEST_RESUME_FILE=resume)
    procs.wait_for(paused, solver)
    r = procs.run("add-part", cube_parts["brick"], "-p", project, "--contacts", N, "--name", "cube2", "--replace",
                  GRIPDESIGN_LOCK_WAIT="2")
    assert r.returncode == 0 and "waiting for" not in r.stderr, r.stderr
    assert not (project / old["labels_file"]).exists()  # the replaced shard is gone from the project
    links = list((project / TMP_DIR).glob("*/part_id=*"))
    assert len(links) == 2  # ... but the paused solve holds its snapshot of both solved parts
    resume.write_text("go")
    rc, out, err = procs.finish(solver)
    lines = err.strip().splitlines()
    assert rc == 2 and out == "" and "Traceback" not in err, err
    assert lines[-1].startswith("error: ") and "the parts changed while solving" in lines[-1], err
    assert _designs(project) == before  # the previous designs, untouched
    assert not (project / TMP_DIR).exists()
    assert check_project(project)["ok"]


@pytest.mark.parametrize("phase", ["search", "verify", "store"])
def test_a_solve_killed_in_any_phase_keeps_the_previous_designs(phase, solved, tmp_path):
    project, before = solved
    marker = tmp_path / f"paused-{phase}"
    proc = procs.start("solve", "-p", project, "--json", "--eps-d", "3", TEST_PAUSE=phase,
                       TEST_PAUSE_FILE=marker)
    procs.wait_for(marker, proc)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=30) == -signal.SIGKILL
    assert _designs(project) == before
    assert check_project(project)["ok"]
    assert (project / TMP_DIR).exists() == (phase != "store")  # the killed search's folder is left ...
    r = procs.run("solve", "-p", project, "--json")
    assert r.returncode == 0, r.stderr
    assert not (project / TMP_DIR).exists()  # ... and the next solve sweeps it
    assert _designs(project)["designs"] == before["designs"]  # same inputs, same designs


@pytest.mark.parametrize("delay", [0.3, 0.8, 1.5, 2.5])
def test_a_solve_killed_at_a_timed_moment_keeps_the_previous_designs(delay, solved):
    project, before = solved
    proc = procs.start("solve", "-p", project, "--json", "--eps-d", "3")
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    got = _designs(project)
    if proc.returncode == 0:  # it finished first: its own designs, complete
        assert got["tolerances"]["eps_d"] == pytest.approx(0.03)
    elif got["tolerances"]["eps_d"] == pytest.approx(0.03):  # killed after its COMMIT, before it exited
        assert got["designs"] and got != before
    else:  # killed before its COMMIT: the previous designs, untouched
        assert got == before
    assert check_project(project)["ok"]
