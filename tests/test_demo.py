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
    and jaws) and three clean fingers, and its STEP export reads back as solids
    (tests/freecad/fc_demo.py)."""
    from freecad_checks import FREECADCMD, demo_in_freecad

    if FREECADCMD is None:
        pytest.skip("FreeCAD not installed")
    out, _ = demo
    assert len(demo_in_freecad(out / "project", tmp_path / "headless", gui=False)) == 1
    assert len(demo_in_freecad(out / "project", tmp_path / "gui", gui=True)) == 3  # + the 3D view, the panel
