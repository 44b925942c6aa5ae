"""Concurrent writers and readers (issue 7), with real `gripdesign` processes.

Writers compute without any lock, then take the project lock (an flock on
<project>/.gripdesign.lock) to write their files, and hold the catalog open for
writing only for the commit itself. So: several add-part processes at once all
end well (stored, reused when an identical one won the race, or refused with a
clear line when another file took the name), nothing is lost; a writer that
finds the lock held says "waiting for ..." and goes on when it is free, or
after GRIPDESIGN_LOCK_WAIT seconds says "project busy"; a reader during a write
sees the state before it (files staged, not committed, are invisible), and a
reader that arrives during the commit waits for it and then sees the state after.
A pause point injected by tests/bad_inputs/paused_cli.py (TEST_PAUSE / TEST_RESUME_FILE) holds a writer
in a phase so that the overlaps are certain, not left to timing.
"""
from __future__ import annotations

import json

import pytest
from bad_inputs import procs

from store_checks import project_with
from gripdesign.store.catalog import Project
from gripdesign.workflows.check import check_project

N = 40  # contacts per part: each process runs for a second or two


@pytest.fixture
def stocked(tmp_path, cube_parts):
    """A project holding 'cube' (added in-process)."""
    return project_with(tmp_path, [cube_parts["cube"]], N)


def _snapshot(project) -> tuple:
    with Project.open(project, read_only=True) as pr:
        names = [p["name"] for p in pr.parts()]
        counts = pr.con.execute("SELECT part_id, count(*) FROM fcgs GROUP BY ALL ORDER BY ALL").fetchall()
        want = [(p["part_id"], p["n_grasps"]) for p in pr.parts() if p["n_grasps"]]
        labels = pr.con.execute("SELECT count(*) FROM labelings").fetchone()[0]
        assert counts == want and labels == sum(p["n_labelings"] for p in pr.parts())  # rows match the catalog
    return names, counts


def test_simultaneous_add_parts_all_end_well(stocked, cube_parts):
    runs = {  # started together; "brick" is claimed by two files
        "brick": ("add-part", cube_parts["brick"], "--name", "brick"),
        "brick-again": ("add-part", cube_parts["brick"], "--name", "brick"),  # identical: stored or reused
        "big": ("add-part", cube_parts["big"], "--name", "big"),
        "big-as-brick": ("add-part", cube_parts["big"], "--name", "brick"),  # the name may be taken: refused
    }
    started = {k: procs.start(*a, "-p", stocked, "--contacts", N, "--json") for k, a in runs.items()}
    done = {k: procs.finish(p) for k, p in started.items()}
    for key, (rc, out, err) in done.items():
        assert "Traceback" not in err, (key, err)
        lines = err.splitlines()
        notes = lines[:-1] if rc == 2 else lines
        assert all(ln.startswith("waiting for") for ln in notes), (key, err)  # the lock's one-line notes
        if rc == 2:  # one clear error line
            assert lines[-1].startswith("error: ") and "already exists" in lines[-1], (key, err)
        else:
            assert rc == 0, (key, rc, err)
    assert done["big"][0] == 0  # a distinct part
    with Project.open(stocked, read_only=True) as pr:
        brick = pr.part("brick")
    if brick["source"] == str(cube_parts["brick"]):  # one of the identical pair won: the other reused it
        assert done["brick"][0] == done["brick-again"][0] == 0 and done["big-as-brick"][0] == 2
        assert sorted(json.loads(done[k][1])["reused"] for k in ("brick", "brick-again")) == [False, True]
    else:  # the other file took the name first: both brick.stl runs are refused, nothing replaced silently
        assert done["big-as-brick"][0] == 0 and done["brick"][0] == done["brick-again"][0] == 2
    names, _ = _snapshot(stocked)
    assert sorted(names) == ["big", "brick", "cube"]  # nothing lost
    assert check_project(stocked)["ok"]


def test_lock_wait_busy_and_consistent_readers(stocked, cube_parts, tmp_path):
    before = _snapshot(stocked)
    # 1. a writer pauses under the lock after staging its first file
    paused, resume = tmp_path / "paused", tmp_path / "resume"
    w1 = procs.start("add-part", cube_parts["brick"], "-p", stocked, "--contacts", N,
                     TEST_PAUSE="shards", TEST_PAUSE_FILE=paused,
                     TEST_RESUME_FILE=resume)
    procs.wait_for(paused, w1)
    # 2. readers meanwhile see the state before it: the staged shard is invisible
    assert _snapshot(stocked) == before
    r = procs.run("parts", "-p", stocked, "--json")
    assert r.returncode == 0 and [p["name"] for p in json.loads(r.stdout)["parts"]] == ["cube"]
    # 3. a writer that may wait only a second is refused: project busy
    r = procs.run("add-part", cube_parts["big"], "-p", stocked, "--contacts", N, GRIPDESIGN_LOCK_WAIT="1")
    lines = r.stderr.splitlines()
    assert r.returncode == 2 and lines[-1].startswith("error: ") and "project busy" in lines[-1], r.stderr
    assert all(ln.startswith("waiting for") for ln in lines[:-1]) and "Traceback" not in r.stderr
    # 4. a patient writer says it waits, and goes on once the first one is done
    err2 = tmp_path / "w2.err"
    w2 = procs.start("add-part", cube_parts["big"], "-p", stocked, "--contacts", N, stderr=err2)
    procs.wait_for_text(err2, "waiting for another gripdesign process to finish writing", w2)
    resume.write_text("go")
    assert procs.finish(w1)[0] == 0
    rc, out, _ = procs.finish(w2)
    assert rc == 0 and "stored: part 'big'" in out
    assert _snapshot(stocked)[0] == ["cube", "brick", "big"]
    # 5. a reader arriving while a writer holds the catalog in its commit waits, then sees the new state
    paused2, resume2 = tmp_path / "paused2", tmp_path / "resume2"
    w3 = procs.start("add-part", cube_parts["brick"], "-p", stocked, "--contacts", N + 5, "--name", "late",
                     TEST_PAUSE="commit", TEST_PAUSE_FILE=paused2,
                     TEST_RESUME_FILE=resume2)
    procs.wait_for(paused2, w3)
    err4 = tmp_path / "reader.err"
    reader = procs.start("parts", "-p", stocked, "--json", stderr=err4)
    procs.wait_for_text(err4, "to release the catalog", reader)
    resume2.write_text("go")
    assert procs.finish(w3)[0] == 0
    rc, out, _ = procs.finish(reader)
    assert rc == 0 and [p["name"] for p in json.loads(out)["parts"]] == ["cube", "brick", "big", "late"]
    assert check_project(stocked)["ok"]
