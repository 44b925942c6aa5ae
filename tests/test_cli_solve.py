"""`gripdesign solve` / `gripdesign designs` through typer's CliRunner, on real small projects.

A solve prints ranked designs (or one JSON object); a user mistake exits 2 with
one "error:" line and leaves the project byte-for-byte unchanged; a solve that
finds nothing exits 0 with the partial designs and the cover.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh

from gripdesign.engine.contacts import closest_surface
from cli_checks import error_line as _error_line, ok as _ok

N = 30  # --contacts
FEATURES = ["gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3"]


@pytest.fixture(scope="module")
def sphere2_file(tmp_path_factory):
    """An icosphere 2 % larger than the sphere part: a near twin."""
    s = trimesh.creation.icosphere(subdivisions=2, radius=10.2)
    path = tmp_path_factory.mktemp("twin") / "sphere2.stl"
    s.export(str(path))
    return path


@pytest.fixture
def twins(project, part_files, sphere2_file, run_cli):
    """A project with the sphere, its 2 % larger twin, and the box."""
    for f in (part_files["sphere"], sphere2_file, part_files["box"]):
        _ok(run_cli("add-part", f, "-p", project, "--contacts", N))
    return project


def _solve_json(run_cli, project, *args) -> dict:
    return json.loads(_ok(run_cli("solve", "-p", project, "--json", *args)).stdout)


def test_solve_json_has_the_named_fields_and_a_ranking(twins, run_cli):
    res = _solve_json(run_cli, twins, "--parts", "sphere,sphere2")
    assert set(res) >= {"designs", "partial", "cover"}
    assert res["designs"], "the twins must share a design"
    ids = [d["id"] for d in res["designs"]]
    assert ids == list(range(1, len(ids) + 1))
    worst = [d["worst_q"] for d in res["designs"]]
    assert worst == sorted(worst, reverse=True)
    for d in res["designs"]:
        assert set(d) >= {"id", "worst_q", "features", "parts"}
        assert list(d["features"]) == FEATURES
        assert [p["part"] for p in d["parts"]] == ["sphere", "sphere2"]
        for p in d["parts"]:
            assert set(p) >= {"part", "grasp_id", "contacts", "q", "verified_q"}
            assert len(p["contacts"]) == 3 and p["verified_q"] > 0.1
        assert d["worst_q"] == min(p["verified_q"] for p in d["parts"])
    assert res["cover"] == [1] and res["partial"] == []


def test_designs_lists_the_last_solve(twins, run_cli):
    solved = _solve_json(run_cli, twins, "--parts", "sphere,sphere2", "--top", "1000")
    listed = json.loads(_ok(run_cli("designs", "-p", twins, "--json")).stdout)
    assert listed == solved
    table = _ok(run_cli("designs", "-p", twins)).stdout
    assert "designs common to all 2 parts" in table


def test_solve_prints_a_table(twins, run_cli):
    out = _ok(run_cli("solve", "-p", twins, "--parts", "sphere,sphere2", "--top", "2")).stdout
    assert "designs common to all 2 parts" in out and "worst Q" in out and "sphere2" in out


def test_stored_design_matches_the_json(twins, run_cli):
    from gripdesign.store.catalog import Project
    from gripdesign.store.designs import load_design

    res = _solve_json(run_cli, twins, "--parts", "sphere,sphere2")
    best = res["designs"][0]
    with Project.open(twins, read_only=True) as pr:
        rec = load_design(pr, best["id"])
        meshes = {p["part_id"]: pr.mesh(p["part_id"]) for p in pr.parts()}
        contacts = {p["part_id"]: pr.contacts(p["part_id"]) for p in pr.parts()}
    assert rec.id == best["id"] and rec.worst_q == best["worst_q"]
    assert rec.features == best["features"]
    assert [p.part for p in rec.parts] == ["sphere", "sphere2"]
    for pg, pj in zip(rec.parts, best["parts"]):
        assert pg.grasp_id == pj["grasp_id"] and pg.contacts.tolist() == pj["contacts"]
        assert pg.verified_q == pj["verified_q"]
        on = closest_surface(meshes[pg.part_id], pg.points)
        np.testing.assert_allclose(on.points, pg.points, atol=1e-9)  # verified points lie on the surface
        np.testing.assert_allclose(np.linalg.norm(pg.normals, axis=1), 1.0)
        # the verified fingertips sit near the matched contacts (the fit of a design within tolerance)
        near = np.linalg.norm(pg.points - contacts[pg.part_id].points[pg.contacts], axis=1)
        assert near.max() < 0.1 * rec.features["d"]


def test_no_common_design_reports_partial_designs_and_a_cover(twins, run_cli):
    res = _solve_json(run_cli, twins, "--parts", "sphere,box")
    assert res["designs"] == []
    covered = set()
    by_id = {d["id"]: d for d in res["partial"]}
    for i in res["cover"]:
        covered |= {p["part"] for p in by_id[i]["parts"]}
    assert covered == {"sphere", "box"}
    assert res["cover_exact"] is True and len(res["cover"]) == 2
    out = _ok(run_cli("solve", "-p", twins, "--parts", "sphere,box")).stdout
    assert "no design covers all 2 parts" in out and "smallest set of designs" in out and "exact" in out


def test_three_parts_without_a_common_design_get_a_right_cover(twins, run_cli):
    """sphere, its twin and the box: the twins share designs, the box shares none with them."""
    res = _solve_json(run_cli, twins)
    assert res["designs"] == [] and res["parts"] == ["sphere", "sphere2", "box"]
    by_id = {d["id"]: d for d in res["partial"]}
    best = res["partial"][0]
    assert set(best["covers"]) == {"sphere", "sphere2"}
    assert all(p["verified_q"] > 0.1 for p in best["parts"])
    assert res["cover"][0] == best["id"] and len(res["cover"]) == 2 and res["cover_exact"] is True
    covered = [set(by_id[i]["covers"]) for i in res["cover"]]
    assert set().union(*covered) == {"sphere", "sphere2", "box"}
    assert not any({"sphere", "box"} <= set(d["covers"]) or {"sphere2", "box"} <= set(d["covers"])
                   for d in res["partial"])  # so no single design covers all: 2 is the fewest


def test_a_solve_replaces_the_previous_one(twins, run_cli):
    first = _solve_json(run_cli, twins, "--parts", "sphere,sphere2")
    second = _solve_json(run_cli, twins, "--parts", "sphere,box")
    from gripdesign.store.catalog import Project

    with Project.open(twins, read_only=True) as pr:
        n = pr.con.execute("SELECT count(*) FROM designs").fetchone()[0]
        parts = pr.con.execute("SELECT DISTINCT part FROM design_parts ORDER BY part").fetchall()
    assert n == len(second["partial"]) and first["designs"]
    assert [p[0] for p in parts] == ["box", "sphere"]


def test_tolerance_overrides_change_the_result(twins, run_cli):
    loose = _solve_json(run_cli, twins, "--parts", "sphere,sphere2")
    tight = _solve_json(run_cli, twins, "--parts", "sphere,sphere2", "--eps-d", "0.5", "--eps-gamma", "0.5",
                        "--eps-phi", "1", "--eps-theta", "1")
    assert tight["tolerances"]["eps_d"] == pytest.approx(0.005)
    assert tight["tolerances"]["eps_theta"] == pytest.approx(math.radians(1.0))
    assert tight["n_taking"] < loose["n_taking"]


@pytest.mark.parametrize("args, words", [
    (("--parts", "sphere"), ("at least 2 parts",)),
    (("--parts", "sphere,nosuch"), ("nosuch", "sphere2")),
    (("--eps-d", "-1"), ("--eps-d",)),
    (("--eps-gamma", "0"), ("--eps-gamma",)),
    (("--eps-theta", "95"), ("--eps-theta",)),
    (("--eps-d", "20"), ("label_margin_pct",)),
    (("--top", "0"), ("--top",)),
])
def test_bad_solve_input_is_refused(twins, run_cli, tree_digest, args, words):
    _ok(run_cli("solve", "-p", twins, "--parts", "sphere,sphere2"))
    before = tree_digest(twins)
    _error_line(run_cli("solve", "-p", twins, *args), *words)
    assert tree_digest(twins) == before


def test_solve_refuses_an_empty_fcgs_and_a_single_part(project, part_files, run_cli, tree_digest):
    _ok(run_cli("add-part", part_files["box"], "-p", project, "--contacts", N))
    before = tree_digest(project)
    _error_line(run_cli("solve", "-p", project), "at least 2 parts")
    _ok(run_cli("add-part", part_files["box"], "-p", project, "--contacts", N, "--name", "heavy", "--mass", "5000"))
    before = tree_digest(project)
    _error_line(run_cli("solve", "-p", project), "heavy", "empty FCGS")
    assert tree_digest(project) == before


def test_designs_before_any_solve_is_refused(project, run_cli):
    _error_line(run_cli("designs", "-p", project), "solve")


def test_help_shows_an_example(run_cli):
    for cmd in ("solve", "designs"):
        out = _ok(run_cli(cmd, "--help")).stdout
        assert "Example:" in out and f"gripdesign {cmd}" in out


@pytest.mark.parametrize("where, error", [
    ("load", "duckdb"),  # DuckDB runs out while reading a part's labelings
    ("search", "numpy"),  # numpy cannot allocate an index or a batch of states
])
def test_out_of_memory_is_one_line_and_keeps_the_designs(twins, run_cli, tree_digest, monkeypatch, where, error):
    """Whatever runs out: one line naming it and what to change, exit 2, the previous designs kept."""
    import duckdb

    from gripdesign.engine import solutions
    from gripdesign.store import search

    solved = _solve_json(run_cli, twins, "--parts", "sphere,sphere2")
    before = tree_digest(twins)

    def out_of_memory(*_a, **_k):
        if error == "duckdb":
            raise duckdb.OutOfMemoryException("Out of Memory Error: could not allocate block of size 256.0 KiB")
        raise MemoryError("Unable to allocate 3.2 GiB for an array with shape (400000000,) and data type int64")

    monkeypatch.setattr(search if where == "load" else solutions, "load_part" if where == "load" else "search",
                        out_of_memory)
    line = _error_line(run_cli("solve", "-p", twins, "--parts", "sphere,sphere2"), "ran out of memory", "--parts",
                       "GRIPDESIGN_SOLVE_MEMORY", "the previous designs are kept")
    assert ("Out of Memory Error" in line) if error == "duckdb" else ("Unable to allocate 3.2 GiB" in line)
    assert tree_digest(twins) == before
    assert json.loads(_ok(run_cli("designs", "-p", twins, "--json", "--top", "10")).stdout) == solved
