"""The paper's demo end to end on a reduced setting (300 contacts instead of 400)."""
from __future__ import annotations

import json

import duckdb
import pytest
import trimesh

CONTACTS = 300  # the smallest count at which the three paper parts share verified designs


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    from typer.testing import CliRunner

    from gripdesign.plugin.cli import app

    out = tmp_path_factory.mktemp("demo")
    res = CliRunner().invoke(app, ["demo", "--out", str(out), "--contacts", str(CONTACTS), "--json"],
                             env={"GRIPDESIGN_PROGRESS": "0"})
    assert res.exit_code == 0, res.output
    return out, json.loads(res.stdout)


def test_demo_finds_designs_covering_all_three_parts(demo):
    _, rep = demo
    assert [p["name"] for p in rep["parts"]] == ["phone_handset", "bottle", "banana"]
    assert rep["designs"] >= 1
    assert rep["best_worst_q"] > 0.1
    assert rep["paper"] == {"solutions": 16, "best_q": 0.55, "hours": 8.0, "contacts": 400}


def test_demo_report_matches_the_store(demo):
    out, rep = demo
    con = duckdb.connect(str(out / "project" / "gripdesign.duckdb"), read_only=True)
    rows = {r[0]: r[1:] for r in con.execute(
        "SELECT name, n_contacts, n_triplets, n_fc, n_grasps, best_q FROM parts").fetchall()}
    for p in rep["parts"]:
        assert rows[p["name"]] == (p["n_contacts"], p["n_triplets"], p["n_fc"], p["n_grasps"], p["best_q"])
        assert p["n_triplets"] == CONTACTS * (CONTACTS - 1) * (CONTACTS - 2) // 6
        got = con.execute("SELECT count(*) FROM fcgs f JOIN parts p USING (part_id) WHERE p.name = ?",
                          [p["name"]]).fetchone()[0]
        assert got == p["n_grasps"]
    n_complete = con.execute("SELECT count(*) FROM designs WHERE complete").fetchone()[0]
    assert n_complete == rep["designs"]


def test_demo_export_files_exist_and_reload(demo):
    from pxr import Usd, UsdGeom

    out, rep = demo
    ex = rep["export"]
    folder = out / "export"
    assert ex is not None and ex["folder"] == str(folder)
    doc = json.loads((folder / "design.json").read_text())
    assert doc["fingers"] == ["finger_1.stl", "finger_2.stl", "finger_3.stl"]
    assert {p["part"] for p in doc["parts"]} == {"phone_handset", "bottle", "banana"}
    for name in doc["fingers"]:
        mesh = trimesh.load(folder / name)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    stage = Usd.Stage.Open(str(folder / "gripper.usda"))
    assert stage is not None and stage.GetDefaultPrim()
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.001)
    for part in ("phone_handset", "bottle", "banana"):
        assert (folder / f"part_{part}.png").stat().st_size > 1000


def test_demo_reports_buildability_and_exports_the_best_buildable_design(demo):
    out, rep = demo
    b = rep["buildable"]
    assert set(b["counts"]) == {"centric3", "palm3"} and b["checked"] >= 1 and sum(b["counts"].values()) >= 1
    ex = rep["export"]
    assert ex["failed_checks"] == [] and ex["refused"] == [] and b["counts"][ex["template"]] >= 1
    doc = json.loads((out / "export" / "design.json").read_text())
    assert doc["passed"] and doc["buildable"]["passed"] and doc["template"]["size"] == ex["size"]


def test_export_1_with_the_default_settings_succeeds_on_the_demo(demo, tmp_path):
    from buildable_checks import cli
    from cli_checks import ok

    out, _ = demo
    res = ok(cli("export", "1", "-p", out / "project", "--out", tmp_path / "jaws", "--json"))
    doc = json.loads(res.stdout)
    assert doc["design_id"] == 1 and doc["passed"] and doc["failed"] == []


def test_solve_and_export_agree_on_every_design_of_the_demo(demo, tmp_path):
    from buildable_checks import assert_solve_and_export_agree, fully_checked_copy

    out, _ = demo
    copy, summary = fully_checked_copy(out / "project", tmp_path / "all")
    assert summary["designs"] and all(d["buildable"] is not None for d in summary["designs"])
    assert_solve_and_export_agree(copy, tmp_path)


def test_the_best_design_comes_into_freecad_around_the_handset(demo, tmp_path):
    """Issue 18's "done when": in FreeCAD (headless and the GUI under Xvfb) the demo's best
    design, inserted around the handset, brings the gripper body (palm and slides, or housing
    and jaws) and three clean fingers, and its STEP export reads back as solids; the group
    carries the demo's physics check when it ran one (tests/freecad/fc_demo.py)."""
    from freecad_checks import FREECADCMD, demo_in_freecad

    if FREECADCMD is None:
        pytest.skip("FreeCAD not installed")
    out, rep = demo
    simulated = isinstance(rep.get("simulation"), dict) and "holds" in rep["simulation"]  # the [sim] extra
    assert len(demo_in_freecad(out / "project", tmp_path / "headless", gui=False, simulated=simulated)) == 1
    assert len(demo_in_freecad(out / "project", tmp_path / "gui", gui=True, simulated=simulated)) == 3  # + 3D view, panel


PAPER_CONTACTS = 120  # the suite's reduced run of `demo --scale paper` (the demo uses 400)


@pytest.fixture(scope="module")
def paper_demo(tmp_path_factory):
    from typer.testing import CliRunner

    from gripdesign.plugin.cli import app

    out = tmp_path_factory.mktemp("demo-paper")
    res = CliRunner().invoke(app, ["demo", "--scale", "paper", "--out", str(out), "--contacts", str(PAPER_CONTACTS),
                                   "--json"], env={"GRIPDESIGN_PROGRESS": "0"})
    assert res.exit_code == 0, res.output
    return out, json.loads(res.stdout)


def test_paper_demo_runs_on_the_papers_scale_with_real_size_parts(paper_demo):
    out, rep = paper_demo
    assert rep["torque_scale"] == "paper"
    assert [p["name"] for p in rep["parts"]] == ["handset_real", "bottle_real", "banana_real"]
    assert rep["designs"] >= rep["paper"]["solutions"] == 16
    # the witnesses (per pivot grasp the best of the chains taking the highest-Q labeling in each box)
    # reach 0.28 here; the first solution found reached 0.21, the SQL search's top-k rounds 0.31
    # (docs/search.md, "Witnesses")
    assert 0.25 < rep["best_worst_q"] < 0.6
    con = duckdb.connect(str(out / "project" / "gripdesign.duckdb"), read_only=True)
    assert {r[0] for r in con.execute("SELECT torque_scale FROM parts").fetchall()} == {"paper"}
    # every complete design is verified on every part: verified Q above the part's bound
    bad = con.execute("SELECT count(*) FROM design_parts p JOIN designs d USING (design_id) "
                      "WHERE d.complete AND NOT (p.covered AND p.verified_q > p.q_part)").fetchone()[0]
    assert bad == 0
    worst = con.execute("SELECT max(worst_q) FROM designs WHERE complete").fetchone()[0]
    assert worst == pytest.approx(rep["best_worst_q"])
    for p in rep["parts"]:
        assert 0.005 < p["n_grasps"] / p["n_triplets"] < 0.06 and p["best_q"] > 0.35
    assert rep["export"] is not None and (out / "export" / "design.json").is_file()


def test_demo_refuses_an_unknown_scale(tmp_path, run_cli):
    from cli_checks import error_line

    error_line(run_cli("demo", "--scale", "Paper", "--out", tmp_path / "d"), "scale", "rho", "paper")
    assert not (tmp_path / "d").exists()


def test_demo_checks_its_export_in_mujoco_and_prints_which_part_slips(demo, capsys):
    pytest.importorskip("mujoco", reason="the sim extra (pip install 'gripdesign[sim]') is not installed")
    from gripdesign.plugin.cli_demo import _report

    out, rep = demo
    sim = rep["simulation"]
    doc = json.loads((out / "export" / "design.json").read_text())
    assert doc["simulation"] == sim and sim["design_id"] == rep["export"]["design_id"]
    assert [p["part"] for p in sim["parts"]] == [p["part"] for p in doc["parts"]]
    for p in sim["parts"]:
        assert p["holds"] or (p["failed_phase"] and p["reason"])
        assert (out / "export" / p["image"]).stat().st_size > 5000
    assert sim["holds"] == all(p["holds"] for p in sim["parts"])
    _report(rep)
    text = " ".join(capsys.readouterr().out.split())  # rich wraps long lines
    assert ("HOLDS every part" if sim["holds"] else "does NOT hold every part") in text
    for p in sim["parts"]:
        assert p["part"] in text and (p["holds"] or f"{p['part']}: {' '.join(p['reason'].split())}" in text)
