"""Determinism (issue 7): the same inputs give byte-identical stored files and identical catalog rows.

Three real `gripdesign add-part` processes store the same part file into three
projects: --workers 1 vs 2 and different PYTHONHASHSEED values. The FCGS and
labelings shards and the mesh file must be byte-identical, and the parts rows
(except the timings `seconds`, `added_at`), the contacts and the grid tables
equal. The part is asymmetric and has enough contacts for several triplet
blocks, so that the worker count really changes the schedule.
"""
from __future__ import annotations

import math

import pytest
from bad_inputs import procs

from gripdesign.engine.quality import triplet_blocks
from gripdesign.store.catalog import Project
from gripdesign.store.files import sha256_file
from gripdesign.workflows.parts import AddRequest, add_part, remove_part
from store_checks import FILES, TIMINGS, stored

N = 120  # C(120, 3) = 280,840 triplets


@pytest.fixture(scope="module")
def part_file(tmp_path_factory, lumpy_mesh, write_part):
    return write_part(lumpy_mesh, tmp_path_factory.mktemp("det") / "lumpy.stl")


def test_same_input_same_bytes_across_workers_and_hash_seeds(tmp_path, part_file):
    assert len(triplet_blocks(N)) >= 2  # more than one block: two workers run in a different order
    runs = {"w1-seed0": ("1", "0"), "w2-seed4242": ("2", "4242"), "w2-seed7": ("2", "7")}
    started = {}
    for key, (workers, seed) in runs.items():
        proj = tmp_path / key
        assert procs.run("init", proj).returncode == 0
        started[key] = (proj, procs.start("add-part", part_file, "-p", proj, "--contacts", N, "--workers", workers,
                                          PYTHONHASHSEED=seed))
    got_by_run = {}
    for key, (proj, proc) in started.items():
        rc, out, err = procs.finish(proc, timeout=300)
        assert rc == 0 and err == "", (key, rc, out, err)
        got_by_run[key] = stored(proj)
    first = got_by_run["w1-seed0"]
    assert first["row"]["n_triplets"] == math.comb(N, 3) and first["row"]["n_grasps"] > 100
    for key, got in got_by_run.items():
        for k in FILES:
            assert got["bytes"][k] == first["bytes"][k], (key, k)
        assert got["row"] == first["row"], key
        assert got["contacts"] == first["contacts"] and got["grid"] == first["grid"], key


def test_removing_and_adding_again_stores_the_same_bytes(project, part_file):
    """In one project: the second add is a new generation (new file names) with the same bytes and checksums."""
    first = add_part(project, AddRequest(file=part_file, contacts=40))
    with Project.open(project, read_only=True) as pr:
        a = pr.part(first["name"])
    sums = [sha256_file(project / a[k]) for k in FILES]
    remove_part(project, first["name"])
    again = add_part(project, AddRequest(file=part_file, contacts=40, workers=1))
    with Project.open(project, read_only=True) as pr:
        b = pr.part(again["name"])
    assert b["generation"] > a["generation"] and all(b[k] != a[k] for k in FILES)
    assert [sha256_file(project / b[k]) for k in FILES] == sums
    assert [b[k.replace("_file", "_sha256")] for k in FILES] == sums
    keep = set(a) - set(TIMINGS) - set(FILES) - {"generation"}
    assert {k: b[k] for k in keep} == {k: a[k] for k in keep}
