"""Crash safety (issue 7): `gripdesign add-part` killed with SIGKILL in each phase.

A real console-script process is paused by the test-only hook
(TEST_PAUSE=enumerate|shards|commit|cleanup, injected by tests/bad_inputs/paused_cli.py)
and killed with SIGKILL there. Afterwards the store is consistent: the parts
rows and the fcgs / labelings views are exactly what they were before (or, for
a kill after COMMIT, exactly the new state); every catalogued part has all its
files with their checksums; a half-written part's files are invisible debris
that `check` lists and `check --repair` removes; and the same add-part run
again completes.
"""
from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
from bad_inputs import procs
from bad_inputs.make_corpus import cube_triangles, stl_binary

from gripdesign.store.catalog import Project
from gripdesign.workflows.check import check_project
from gripdesign.workflows.parts import AddRequest, add_part

N = 40  # contacts: C(40, 3) = 9,880 triplets; the run pauses after its first (only) block


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("crash-parts")
    out = {}
    for name, scale in (("cube", 1.0), ("brick", 1.7)):
        tris = cube_triangles(scale)
        tris[..., 2] *= 0.5 if name == "brick" else 1.0  # a 34 x 34 x 17 mm brick
        out[name] = d / f"{name}.stl"
        out[name].write_bytes(stl_binary(tris))
    return out


@pytest.fixture
def stocked(tmp_path, files) -> object:
    """A project holding 'cube' (added in-process)."""
    pr = Project.init(tmp_path / "proj")
    pr.close()
    add_part(pr.path, AddRequest(file=files["cube"], contacts=N))
    return pr.path


def _state(project) -> tuple:
    """Everything a reader sees: parts rows (less timings), the fcgs and labelings rows, the contacts."""
    with Project.open(project, read_only=True) as pr:
        rows = [{k: v for k, v in r.items() if k not in ("seconds", "added_at")} for r in pr.parts()]
        for r in pr.parts():
            assert pr.file_problems(r) == [], r["name"]  # no part row without complete, intact files
        views = tuple(pr.con.execute(f"SELECT * FROM {v} ORDER BY ALL").fetchall() for v in ("fcgs", "labelings"))
        contacts = pr.con.execute("SELECT * FROM contacts ORDER BY part_id, contact_id").fetchall()
    return rows, views, contacts


def _kill_in(phase: str, project, file, tmp_path, *args) -> None:
    marker = tmp_path / f"paused-{phase}"
    proc = procs.start("add-part", file, "-p", project, "--contacts", N, *args,
                       TEST_PAUSE=phase, TEST_PAUSE_FILE=marker)
    procs.wait_for(marker, proc)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=30) == -signal.SIGKILL


@pytest.mark.parametrize("phase", ["enumerate", "shards", "commit"])
def test_kill_before_commit_leaves_the_previous_state(phase, stocked, files, tmp_path):
    before = _state(stocked)
    _kill_in(phase, stocked, files["brick"], tmp_path)
    assert _state(stocked) == before  # not a row, shard row or contact of the brick is visible
    rep = check_project(stocked)
    assert rep["problems"] == []
    # its files are debris: while enumerating, the two spools (temporary shards, streamed into);
    # after the first file is staged, that file and the other spool; before COMMIT all three files
    assert not rep["ok"] and len(rep["debris"]) == (3 if phase == "commit" else 2)
    staged = [d for d in rep["debris"] if "part_id=2/" in d]
    spools = [d for d in rep["debris"] if Path(d).name.startswith(".tmp-")]
    assert (len(staged), len(spools)) == {"enumerate": (0, 2), "shards": (1, 1), "commit": (3, 0)}[phase], rep
    fixed = check_project(stocked, repair=True)
    assert fixed["ok"] and len(fixed["repaired"]) == len(rep["debris"])
    assert check_project(stocked) == {"ok": True, "problems": [], "debris": [], "repaired": []}
    assert _state(stocked) == before
    res = add_part(stocked, AddRequest(file=files["brick"], contacts=N))  # the same add-part completes
    assert res["reused"] is False and res["part_id"] == 2
    assert check_project(stocked)["ok"]
    rows, (fcgs, labels), _ = _state(stocked)
    assert [r["name"] for r in rows] == ["cube", "brick"]
    assert sum(1 for r in fcgs if r[0] == 2) == res["n_grasps"] > 0


def test_kill_before_commit_of_a_replace_keeps_the_old_part(stocked, files, tmp_path):
    before = _state(stocked)
    _kill_in("commit", stocked, files["brick"], tmp_path, "--name", "cube", "--replace")
    assert _state(stocked) == before  # the old cube, whole
    rep = check_project(stocked)
    assert not rep["ok"] and len(rep["debris"]) == 3 and all("part_id=1/" in d for d in rep["debris"])
    check_project(stocked, repair=True)
    assert _state(stocked) == before and check_project(stocked)["ok"]


def test_kill_after_commit_keeps_the_new_part(stocked, files, tmp_path):
    """Killed after COMMIT (catalog not checkpointed, the replaced files not yet removed): the new part is
    there, the old generation's files are debris, and a real `gripdesign` process reads it all."""
    with Project.open(stocked, read_only=True) as pr:
        old = pr.part("cube")
    _kill_in("cleanup", stocked, files["brick"], tmp_path, "--name", "cube", "--replace")
    rows, (fcgs, _), _ = _state(stocked)
    assert len(rows) == 1 and rows[0]["generation"] > old["generation"] and rows[0]["n_contacts"] == N
    assert rows[0]["sha256"] != old["sha256"] and sum(1 for r in fcgs if r[0] == 1) == rows[0]["n_grasps"]
    rep = check_project(stocked)
    assert not rep["ok"] and rep["problems"] == []
    assert sorted(rep["debris"]) == sorted(old[k] for k in ("fcgs_file", "labels_file", "mesh_file"))
    assert len(check_project(stocked, repair=True)["repaired"]) == 3 and check_project(stocked)["ok"]
    r = procs.run("parts", "-p", stocked, "--json")
    assert r.returncode == 0 and r.stderr == ""
    assert [(p["name"], p["n_grasps"]) for p in json.loads(r.stdout)["parts"]] == [("cube", rows[0]["n_grasps"])]
