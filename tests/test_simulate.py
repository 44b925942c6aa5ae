"""`gripdesign simulate` (workflows/simulate.py, plugin/cli_simulate.py) on exported designs read back.

Projects with planted solves of the export test families (tests/export_cases.py): the design's
fingers are exported, read back from the files and simulated in MuJoCo; results go to the
simulations tables, design.json and `designs`. docs/simulate.md explains the figures.
"""
from __future__ import annotations

import json
import sys

import duckdb
import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the sim extra (pip install 'gripdesign[sim]') is not installed")

from cli_checks import error_line, ok  # noqa: E402
from export_cases import cylinder, design_of, moved, prism, sphere  # noqa: E402
from gripdesign.engine.errors import GripError  # noqa: E402
from gripdesign.workflows.simulate import read_export, simulate_folder, simulate_top  # noqa: E402
from sim_cases import planted_project  # noqa: E402

TWINS = [cylinder("can_a"), moved(cylinder("can-b", radius=20.6, height=50), 11)]
EXTRA = {"can_a": {"mass": 0.2, "accel": 5.0}}


@pytest.fixture(scope="module")
def twins(tmp_path_factory):
    """A project with the two cylinders (can_a with --mass 0.2 --accel 5) and design 1 holding both."""
    return planted_project(tmp_path_factory.mktemp("twins"), TWINS, EXTRA)


@pytest.fixture(scope="module")
def simulated(twins, tmp_path_factory):
    """(folder, block) of `gripdesign simulate 1 --json` on the twins (centric3)."""
    from typer.testing import CliRunner

    from gripdesign.plugin.cli import app

    out = tmp_path_factory.mktemp("sim") / "jaws"
    res = CliRunner().invoke(app, ["simulate", "1", "-p", str(twins), "--out", str(out), "--json"],
                             env={"GRIPDESIGN_PROGRESS": "0"})
    ok(res)
    return out, json.loads(res.stdout)


def _rows(project, sql):
    con = duckdb.connect(str(project / "gripdesign.duckdb"), read_only=True)
    try:
        return con.execute(sql).fetchall()
    finally:
        con.close()


def test_the_cylinders_hold_through_every_phase(simulated):
    out, block = simulated
    assert block["holds"] and block["template"] == "centric3" and block["design_id"] == 1
    assert block["actuator"]["kind"] == "electric" and block["actuator"]["synchronized"]
    assert [p["part"] for p in block["parts"]] == ["can_a", "can-b"]
    names = [ph["name"] for ph in block["parts"][0]["phases"]]
    assert names == ["down", "side +x", "side +y", "up", "side -x", "side -y", "shake x", "shake y", "shake z"]
    for p in block["parts"]:
        assert p["holds"] and p["held"] and p["failed_phase"] is None and p["reason"] == ""
        assert p["slip_mm"] < block["thresholds"]["slip_mm"] and p["slip_deg"] < block["thresholds"]["slip_deg"]
        assert all(ph["simulated"] and ph["held"] for ph in p["phases"])
        assert p["slip_mm"] == max(ph["slip_mm"] for ph in p["phases"])
        assert (out / p["image"]).stat().st_size > 5000 and (out / p["model"]).is_file()
    assert sorted(x.name for x in out.iterdir() if x.name.startswith("sim_")) == [
        "sim_can-b.png", "sim_can-b.xml", "sim_can_a.png", "sim_can_a.xml"]


def test_mass_and_shake_come_from_the_part_or_the_settings(simulated):
    _, block = simulated
    a, b = block["parts"]
    assert a["mass_kg"] == 0.2 and a["mass_from"] == "--mass" and a["shake_accel"] == 5.0
    volume = np.pi * 20.6 ** 2 * 50.0  # mm^3, 64 sections: slightly less
    assert b["mass_from"] == "density 1000 kg/m^3" and b["mass_kg"] == pytest.approx(1000 * volume * 1e-9, rel=0.01)
    assert b["shake_accel"] == 9.81


def test_results_go_to_design_json_the_tables_and_designs(simulated, twins, run_cli):
    out, block = simulated
    doc = json.loads((out / "design.json").read_text())
    assert doc["simulation"] == block and doc["generator"].startswith("gripdesign export")
    rows = _rows(twins, "SELECT part, holds, slip_mm, template FROM simulations ORDER BY part_id")
    assert rows == [(p["part"], True, p["slip_mm"], "centric3") for p in block["parts"]]
    phases = _rows(twins, "SELECT part, phase, slip_mm FROM simulation_phases ORDER BY part_id, phase_index")
    assert phases == [(p["part"], ph["name"], ph["slip_mm"]) for p in block["parts"] for ph in p["phases"]]
    listed = json.loads(ok(run_cli("designs", "-p", twins, "--json")).stdout)
    sims = listed["designs"][0]["simulations"]
    assert [s["template"] for s in sims] == ["centric3"] and sims[0]["holds"]
    assert "centric3: holds" in ok(run_cli("designs", "-p", twins)).stdout


def test_the_simulated_geometry_is_the_exported_geometry(simulated, twins, tmp_path):
    import shutil

    import trimesh

    from gripdesign.engine.mesh import load_part

    out, block = simulated
    exp = read_export(out)
    for k, mesh in enumerate(exp["fingers"]):
        stl = load_part(out / f"finger_{k + 1}.stl")
        assert np.array_equal(mesh.vertices, stl.vertices) and np.array_equal(mesh.faces, stl.faces)
    # an export bug shows up: finger 2 exported 12 mm too far out never reaches the part
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    tm = trimesh.load(bad / "finger_2.stl", force="mesh")
    doc = json.loads((bad / "design.json").read_text())
    tm.apply_translation(12.0 * np.asarray(doc["jaws"][1]["opening_direction"]))
    tm.export(bad / "finger_2.stl")
    wrong = simulate_folder(twins, bad)
    assert not wrong["holds"]
    # a grasp pose that the USD stage and design.json disagree on is refused
    doc["parts"][0]["transform"][0][3] += 1.0
    (bad / "design.json").write_text(json.dumps(doc))
    with pytest.raises(GripError, match="disagree on its grasp pose"):
        simulate_folder(twins, bad)


def test_the_pieces_do_not_depend_on_the_workers_or_the_cache(simulated, tmp_path):
    """Every exported mesh's pieces: computed by 1 worker, by 2 spawned processes, read back from
    the cache, and the exhaustive loop's (tests/convex_reference.py) are the same; a mesh given
    twice is computed once. The exported fingers' pieces keep within the bound."""
    from convex_reference import exhaustive_cut_pieces, same_pieces

    from gripdesign.engine.convex import surface_depth
    from gripdesign.workflows.simulate import CACHE_DIR, pieces_for

    out, block = simulated
    exp = read_export(out)
    jobs = [(m, 0.25) for m in exp["fingers"]] + [(m, 0.25) for _, m, _ in exp["parts"]] + [(exp["fingers"][0], 0.25)]
    one = pieces_for(tmp_path / "a", jobs, 64, "cuts", workers=1)
    two = pieces_for(tmp_path / "b", jobs, 64, "cuts", workers=2)
    cached = pieces_for(tmp_path / "b", jobs, 64, "cuts", workers=2)
    assert len(list((tmp_path / "b" / CACHE_DIR).glob("*.npz"))) == len(jobs) - 1
    for (mesh, tol), a, b, c in zip(jobs, one, two, cached):
        assert same_pieces(a, b) and same_pieces(a, c)
        assert a.concavity <= tol and surface_depth(mesh.vertices, mesh.faces, list(a.hulls)) <= tol
    finger = exp["fingers"][0]
    assert same_pieces(one[0], exhaustive_cut_pieces(finger.vertices, finger.faces, 0.25, 64))


def test_the_pieces_are_computed_here_when_no_worker_can_start(simulated, tmp_path, monkeypatch):
    """A pool that breaks after its first mesh (an interpreter that cannot spawn workers): the rest
    are computed in this process, the same pieces."""
    import concurrent.futures
    from concurrent.futures.process import BrokenProcessPool

    from convex_reference import same_pieces

    from gripdesign.workflows.simulate import pieces_for

    class Breaks(concurrent.futures.ThreadPoolExecutor):
        def __init__(self, workers, mp_context=None):
            super().__init__(workers)

        def map(self, fn, *iterables):
            yield next(iter(super().map(fn, *iterables)))
            raise BrokenProcessPool("no workers")

    exp = read_export(simulated[0])
    jobs = [(m, 0.25) for m in exp["fingers"]]
    want = pieces_for(tmp_path / "a", jobs, 64, "cuts", workers=1)
    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", Breaks)
    got = pieces_for(tmp_path / "b", jobs, 64, "cuts", workers=2)
    assert all(same_pieces(a, b) for a, b in zip(want, got))


def test_worker_processes_only_inside_the_command(monkeypatch):
    """The gripdesign command's main module is safe to re-run in a spawned worker; a caller's is not known to be."""
    import os
    import types

    from gripdesign.workflows.simulate import default_workers

    monkeypatch.setitem(sys.modules, "__main__", types.SimpleNamespace(__file__="/home/u/script.py"))
    assert default_workers() == 1
    monkeypatch.setitem(sys.modules, "__main__", types.SimpleNamespace())
    assert default_workers() == 1
    monkeypatch.setitem(sys.modules, "__main__", types.SimpleNamespace(__file__="/venv/bin/gripdesign"))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert default_workers() == cores


def test_simulating_again_gives_the_same_result(simulated, twins):
    out, block = simulated
    again = simulate_folder(twins, out)
    for a, b in zip(block["parts"], again["parts"]):
        for key in ("holds", "slip_mm", "slip_deg", "min_force_ratio", "phases", "steps", "mass_kg"):
            assert a[key] == b[key], key
    rows = _rows(twins, "SELECT count(*) FROM simulations")
    assert rows == [(2,)]  # replaced, not added


def test_the_software_renderer_stands_in_without_opengl(simulated, twins, monkeypatch):
    out, block = simulated
    monkeypatch.setenv("MUJOCO_GL", "disable")
    soft = simulate_folder(twins, out)
    assert all("software renderer" in p["renderer"] for p in soft["parts"])
    assert (out / soft["parts"][0]["image"]).stat().st_size > 5000
    from PIL import Image

    px = np.asarray(Image.open(out / soft["parts"][0]["image"]))
    assert px.shape == (600, 800, 3) and (px.reshape(-1, 3) != 255).any(axis=1).mean() > 0.05


def test_mujoco_renders_offscreen_where_the_machine_has_opengl(simulated, twins, monkeypatch):
    from gripdesign.engine.simview import _context

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    ctx, how = _context(64, 64)
    if ctx is None:
        pytest.skip(f"no OpenGL context on this machine: {how}")
    ctx.free()
    _, block = simulated
    assert all(p["renderer"].startswith("renderer: MuJoCo") for p in block["parts"])


def test_export_simulate_adds_the_check(twins, run_cli, tmp_path):
    res = ok(run_cli("export", "1", "-p", twins, "--out", tmp_path / "e", "--simulate", "--json"))
    doc = json.loads(res.stdout)
    assert doc["simulation"]["holds"] and (tmp_path / "e" / "sim_can_a.png").is_file()
    text = ok(run_cli("export", "1", "-p", twins, "--out", tmp_path / "e", "--simulate")).stdout
    assert "HOLDS every part" in text and "shake z" in text


def test_without_the_sim_extra_simulate_says_how_to_install_it(twins, run_cli, tmp_path, tree_digest, monkeypatch):
    before = tree_digest(twins)
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` raises ImportError
    for args in (["simulate", "1", "--out", tmp_path / "x"], ["export", "1", "--simulate", "--out", tmp_path / "x"],
                 ["solve", "--simulate", "1"]):
        line = error_line(run_cli(*args, "-p", twins))
        assert "pip install 'gripdesign[sim]'" in line and "MuJoCo" in line
    assert not (tmp_path / "x").exists()
    assert tree_digest(twins) == before


def test_bad_input_is_one_line_exit_2(twins, run_cli, tmp_path, project):
    (tmp_path / "f").write_text("x")
    error_line(run_cli("simulate", "7", "-p", twins, "--out", tmp_path / "y"), "no design 7")
    error_line(run_cli("simulate", "1", "-p", twins, "--out", tmp_path / "f"), "output folder is a file")
    error_line(run_cli("simulate", "1", "-p", twins, "--template", "jaws9"), "unknown template 'jaws9'")
    error_line(run_cli("simulate", "1", "-p", project), "no designs yet")
    toml = project / "gripdesign.toml"
    toml.write_text(toml.read_text().replace('decomposer = "cuts"', 'decomposer = "vhacd"'))
    error_line(run_cli("simulate", "1", "-p", project), "simulate.decomposer must be one of cuts, coacd")
    with pytest.raises(GripError, match="not an export folder"):
        simulate_folder(twins, tmp_path)
    res = ok(run_cli("simulate", "--help"))
    assert "Example:" in res.stdout and "gripdesign simulate 1" in res.stdout


def test_simulate_top_ranks_the_simulated_designs(twins):
    res = simulate_top(twins, 3)
    assert res["ranking"] == [1] and res["not_buildable"] == []
    (only,) = res["simulated"]
    assert only["holds"] and 0 <= only["score"] <= 1 and only["template"] == "centric3"
    with pytest.raises(GripError, match="at least 1"):
        simulate_top(twins, 0)


def test_a_new_solve_clears_the_simulations(tmp_path):
    from gripdesign.store.catalog import Project
    from gripdesign.store.designs import SIM_COLUMNS, last_solve, write_simulation, write_solve

    proj = planted_project(tmp_path, [cylinder("can")])
    with Project.open(proj) as pr:
        row = dict({c: None for c, _ in SIM_COLUMNS}, solve_id=1, design_id=1, template="centric3", part="can")
        write_simulation(pr.con, 1, 1, "centric3", [row], [])
        assert pr.con.execute("SELECT count(*) FROM simulations").fetchone() == (1,)
        with pytest.raises(GripError, match="solved again"):
            write_simulation(pr.con, 2, 1, "centric3", [], [])
        assert pr.con.execute("SELECT count(*) FROM simulations").fetchone() == (1,)  # rolled back
        write_solve(pr.con, last_solve(pr.con), [], [])
        assert pr.con.execute("SELECT count(*) FROM simulations").fetchone() == (0,)


@pytest.mark.parametrize("cases, template", [
    (TWINS, "palm3"),
    ([prism("prism"), sphere("ball")], "centric3"),
])
def test_the_test_families_simulate(tmp_path, cases, template, run_cli):
    proj = planted_project(tmp_path, cases)
    res = ok(run_cli("simulate", "1", "-p", proj, "--template", template, "--json"))
    block = json.loads(res.stdout)
    assert [p["part"] for p in block["parts"]] == [c[0] for c in cases]
    for p in block["parts"]:
        within = p["slip_mm"] <= block["thresholds"]["slip_mm"] and p["slip_deg"] <= block["thresholds"]["slip_deg"]
        assert p["holds"] == (p["held"] and within)
        assert p["holds"] or p["reason"]
    assert block["holds"] == all(p["holds"] for p in block["parts"])
    text = ok(run_cli("designs", "-p", proj)).stdout
    assert f"{template}: " in text


def test_solve_simulate_ranks_its_buildable_designs(tmp_path, run_cli):
    proj = planted_project(tmp_path, TWINS)  # the planted solve is replaced by a real one
    res = json.loads(ok(run_cli("solve", "-p", proj, "--simulate", "2", "--json")).stdout)
    sim = res["simulated"]
    assert res["designs"], "the twins share designs at 12 contacts"
    ids = [d["id"] for d in res["designs"]]
    tried = [r["design_id"] for r in sim["simulated"]] + sim["not_buildable"]
    assert tried == ids[:len(tried)] and len(sim["simulated"]) == min(2, len(ids) - len(sim["not_buildable"]))
    assert sorted(sim["ranking"]) == sorted(r["design_id"] for r in sim["simulated"])
    by_id = {d["id"]: d for d in res["designs"]}
    for r in sim["simulated"]:
        assert [s["template"] for s in by_id[r["design_id"]]["simulations"]] == [r["template"]]
        assert r["holds"] == all(p["holds"] for p in r["parts"])
    keys = [(not r["holds"], np.inf if r["score"] is None else r["score"], r["solve_rank"]) for r in
            (next(x for x in sim["simulated"] if x["design_id"] == i) for i in sim["ranking"])]
    assert keys == sorted(keys)
    text = ok(run_cli("designs", "-p", proj)).stdout
    assert "physics (MuJoCo)" in text
