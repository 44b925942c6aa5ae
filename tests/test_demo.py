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
