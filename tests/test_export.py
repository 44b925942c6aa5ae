"""Export: files, round trips, collision checks on planted designs, atomic output (workflows/writers.py)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image
from pxr import Usd, UsdGeom, UsdPhysics
from typer.testing import CliRunner

from export_cases import cylinder, design_of, moved, mushroom, prism, radial, spool
from gripdesign.engine.errors import GripError
from gripdesign.workflows.writers import (build_gripper, export_design, read_usd_mesh, read_usd_part,
                                       usd_variant_names)
from gripdesign.store.templates import load_template

MU = 0.6


@pytest.fixture(scope="module")
def two_parts():
    """Two similar cylinders (the second 3 % larger, shorter, in another frame)."""
    return design_of([cylinder("can a"), moved(cylinder("can-b", radius=20.6, height=50), 11)], design_id=4)


@pytest.fixture(scope="module")
def exported(tmp_path_factory, two_parts):
    design, meshes = two_parts
    out = tmp_path_factory.mktemp("export") / "jaws"
    doc = export_design(design, meshes, load_template("centric3"), out, mu=MU)
    return out, doc, design, meshes


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_export_writes_every_file(exported):
    out, doc, _, _ = exported
    carve = sorted(e["mesh"] for tree in doc["cad"]["fingers"] for e in tree["fuse"][1].get("parts", []) if e["mesh"])
    assert carve and all(n.startswith(("carve_1_", "carve_2_", "carve_3_")) for n in carve)
    assert _files(out) == sorted(["design.json", "finger_1.stl", "finger_2.stl", "finger_3.stl", "gripper.stl",
                                  "gripper.usda", "part_can-b.png", "part_can_a.png"] + carve)
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no stage folder left
    assert json.loads((out / "design.json").read_text()) == json.loads(json.dumps(doc))
    assert doc["passed"] and doc["failed"] == [] and all(c["ok"] for c in doc["checks"].values())


def test_design_json_names_and_transforms(exported):
    _, doc, design, _ = exported
    assert doc["fingers"] == ["finger_1.stl", "finger_2.stl", "finger_3.stl"]
    assert [p["part"] for p in doc["parts"]] == ["can a", "can-b"]
    for entry, pg in zip(doc["parts"], design.parts):
        t = np.array(entry["transform"])
        assert t.shape == (4, 4) and np.allclose(t[3], [0, 0, 0, 1])
        assert np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-12)
        assert entry["verified_q"] == pg.verified_q
        # row-major, part mm -> gripper mm: the part's contacts land on the posed contacts,
        # which sit on the pads once each part's jaws have closed by its closure
        posed = pg.points @ t[:3, :3].T + t[:3, 3]
        assert np.allclose(posed, entry["points_gripper"], atol=1e-9)
        for k, jaw in enumerate(doc["jaws"]):
            pad = np.array(jaw["pad_centre"]) - entry["jaw_closure_mm"] * np.array(jaw["opening_direction"])
            assert np.linalg.norm(posed[k] - pad) < load_template("centric3").spec.pad_radius
            assert (posed[k] - pad) @ np.array(jaw["pad_normal"]) == pytest.approx(0.0, abs=1e-9)
    assert sorted(doc["jaw_assignment"]) == [1, 2, 3]
    assert doc["closing_margin"]["worst_margin_deg"] == pytest.approx(math.degrees(math.atan(MU)), abs=1e-3)
    assert doc["template"]["name"] == "centric3" and doc["template"]["params"]["stroke_mm"] == 6.0
    assert doc["clearance"]["closed_body_min_gap_mm"] >= load_template("centric3").spec.clearance - 1e-9
    assert set(doc["features"]) == {"gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3"}


def test_cad_trees_and_carve_pieces_are_written(exported):
    from gripdesign.engine import cad
    from gripdesign.engine.fingers import to_manifold

    out, doc, design, meshes = exported
    tree = doc["cad"]
    assert tree["frame"] == "gripper" and tree["units"] == "mm" and len(tree["fingers"]) == 3
    assert [b["kind"] for b in tree["body"]] == ["base jaw", "base jaw", "base jaw", "housing"]
    parts = {n: to_manifold(np.asarray(m.vertices), np.asarray(m.faces), n) for n, m in meshes.items()}
    carving = [f["fuse"][1] for f in tree["fingers"] if "carve" in f["fuse"][1]]
    assert carving
    for node in carving:  # the pad minus the pieces is the pad minus the whole parts
        pad = cad.evaluate(node["carve"], {})
        by_parts, by_pieces = pad, pad
        for e in node["parts"]:
            assert e["part"] in meshes
            by_parts = by_parts - parts[e["part"]].transform(np.asarray(e["transform"])[:3, :4])
            if e["mesh"]:
                tm = trimesh.load(out / e["mesh"], force="mesh")
                assert tm.is_watertight and len(tm.faces) < len(meshes[e["part"]].faces)
                by_pieces = by_pieces - to_manifold(np.asarray(tm.vertices), np.asarray(tm.faces), e["mesh"])
        assert by_pieces.volume() == pytest.approx(by_parts.volume(), rel=1e-5)  # float32 STL pieces


def test_stl_files_are_fabrication_ready(exported):
    out, doc, _, _ = exported
    total = 0.0
    for name, jaw in zip(doc["fingers"], doc["jaws"]):
        tm = trimesh.load(out / name, force="mesh")
        assert tm.is_watertight and tm.is_winding_consistent and tm.is_volume
        assert tm.volume > 0 and tm.volume == pytest.approx(jaw["volume_mm3"], rel=1e-5)
        assert tm.area_faces.min() > 1e-9  # no degenerate triangle
        assert len(tm.split(only_watertight=True)) == 1
        total += tm.volume
    grip = trimesh.load(out / "gripper.stl", force="mesh")
    assert grip.is_watertight and grip.is_volume
    assert grip.volume == pytest.approx(total, rel=1e-5)  # the fingers do not overlap


def test_usd_stage_reloads_and_round_trips(exported):
    out, doc, design, meshes = exported
    path = out / "gripper.usda"
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.001
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    root = stage.GetDefaultPrim()
    assert root.GetPath() == "/Gripper"
    assert root.GetAttribute("gripdesign:design_id").Get() == 4
    assert root.GetAttribute("gripdesign:worst_q").Get() == pytest.approx(design.worst_q)
    assert list(root.GetAttribute("gripdesign:features").Get()) == pytest.approx(list(doc["features"].values()))
    for k, name in enumerate(doc["fingers"], 1):
        prim = stage.GetPrimAtPath(f"/Gripper/Fingers/finger_{k}")
        assert prim.HasAPI(UsdPhysics.RigidBodyAPI) and prim.HasAPI(UsdPhysics.CollisionAPI)
        mesh = UsdGeom.Mesh(prim)
        assert len(mesh.GetNormalsAttr().Get()) == len(mesh.GetFaceVertexCountsAttr().Get())
        v, f = read_usd_mesh(path, f"/Gripper/Fingers/finger_{k}")
        stl = trimesh.load(out / name, force="mesh", process=False)
        assert np.allclose(v[f], np.asarray(stl.vertices)[np.asarray(stl.faces)], atol=1e-4)
    vset = stage.GetPrimAtPath("/Gripper/Part").GetVariantSets().GetVariantSet("part")
    idents = usd_variant_names([p.part for p in design.parts])
    assert vset.GetVariantNames() == sorted(idents) and vset.GetVariantSelection() == idents[0]
    for ident, entry, pg in zip(idents, doc["parts"], design.parts):
        v, f, t = read_usd_part(path, ident)
        assert np.allclose(v, meshes[pg.part].vertices, atol=1e-4) and np.array_equal(f, meshes[pg.part].faces)
        assert np.allclose(t, entry["transform"], atol=1e-12)
    stage = Usd.Stage.Open(str(path))
    part = stage.GetPrimAtPath("/Gripper/Part/mesh")
    assert part.HasAPI(UsdPhysics.RigidBodyAPI) and part.HasAPI(UsdPhysics.CollisionAPI)
    assert part.GetAttribute("gripdesign:partName").Get() == "can a"


def test_pictures_show_the_part_and_fingers(exported):
    out, doc, _, _ = exported
    for entry in doc["parts"]:
        img = np.asarray(Image.open(out / entry["image"]).convert("RGB"))
        assert img.shape == (600, 800, 3)
        colours = {tuple(c) for c in img.reshape(-1, 3)[::7]}
        assert len(colours) > 20  # shaded, not blank
        blueish = (img[..., 2].astype(int) - img[..., 0] > 40).mean()
        orange = ((img[..., 0].astype(int) - img[..., 2] > 80) & (img[..., 1] > 60)).mean()
        assert blueish > 0.05 and orange > 0.002


def test_export_is_deterministic(tmp_path, two_parts, exported):
    out, doc, _, _ = exported
    design, meshes = two_parts
    again = export_design(design, meshes, load_template("centric3"), tmp_path / "again", mu=MU)
    assert again == doc
    for name in _files(out):
        assert (tmp_path / "again" / name).read_bytes() == (out / name).read_bytes(), name


def test_palm_template_exports_a_palm(tmp_path, two_parts):
    design, meshes = two_parts
    doc = export_design(design, meshes, load_template("palm3"), tmp_path / "palm", mu=MU)
    assert doc["palm"] == "palm.stl" and doc["passed"]
    palm = trimesh.load(tmp_path / "palm" / "palm.stl", force="mesh")
    assert palm.is_watertight and palm.is_volume and palm.volume > 0
    assert doc["closing_margin"]["worst_margin_deg"] == pytest.approx(math.degrees(math.atan(MU)), abs=1e-3)
    stage = Usd.Stage.Open(str(tmp_path / "palm" / "gripper.usda"))
    assert stage.GetPrimAtPath("/Gripper/Palm").HasAPI(UsdPhysics.CollisionAPI)
    for k in (1, 2, 3):
        slide = stage.GetPrimAtPath(f"/Gripper/Slides/slide_{k}")
        assert slide.HasAPI(UsdPhysics.CollisionAPI) and slide.HasAPI(UsdPhysics.RigidBodyAPI)
        assert slide.GetAttribute("gripdesign:finger").Get() == k
    # each finger closes on its own: the per-part strokes take up the 0.6 mm radius spread
    strokes = np.array([p["finger_stroke_mm"] for p in doc["parts"]])
    assert np.allclose(np.sort(strokes[:, 0]), [0.0, 0.6], atol=1e-6) and np.allclose(strokes, strokes[:, :1])
    assert all("slide" in j and len(j["slide"]["footprint"]) == 4 for j in doc["jaws"])
    assert set(doc["check_rules"]) == set(doc["checks"])
    assert doc["approach"]["search"]["passed"] and doc["approach"]["search"]["tried"] >= 1


def test_palm_slide_travel_is_checked(two_parts):
    design, meshes = two_parts
    # stroke 6 + closing 0.6 + reserve 1 = 7.6 mm of travel, the slides give 7
    checks = build_gripper(design, meshes, load_template("palm3", {"slide_stroke_mm": 7.0}), MU, max_tries=1).checks
    travel = checks["jaw_travel"]
    assert not travel["ok"] and travel["travel_needed_mm"] == pytest.approx(7.6, abs=1e-6)
    assert travel["travel_mm"] == 7.0
    assert build_gripper(design, meshes, load_template("palm3", {"slide_stroke_mm": 7.6}), MU,
                         max_tries=1).checks["jaw_travel"]["ok"]


def _frustum(name="cone", r_mid=20.0, half_deg=15.0, height=40.0):
    """A cone frustum about z grasped on its mid circle: normals tilted half_deg up."""
    from gripdesign.engine.fingers import cylinder
    from gripdesign.engine.mesh import mesh_from_arrays

    t = math.tan(math.radians(half_deg))
    body = cylinder(height, r_mid + t * height / 2, 96, r_mid - t * height / 2)
    mesh = body.translate([0.0, 0.0, -height / 2]).to_mesh64()
    pts, nrm = radial(r_mid, 0.0, math.radians(half_deg))
    part = mesh_from_arrays(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts, dtype=np.int64))
    return name, part, pts, nrm


def test_an_uncarved_flat_pad_must_seat_every_part():
    # a cylinder and a cone: the pads face the mean normal, 7.5 deg off each part's
    design, meshes = design_of([cylinder("can"), moved(_frustum(), 5)])
    rigid = build_gripper(design, meshes, load_template("palm3", {"carve": False}), MU, max_tries=1).checks
    depth = np.array(rigid["closed_contact_only_at_pads"]["pad_depth_mm"])
    assert depth.min() > 0.5  # 5 mm pad radius x tan(7.5 deg) = 0.66 mm
    pads = rigid["pads_on_contacts"]
    assert not pads["ok"] and pads["worst_landing_mm"] == pytest.approx(depth.max(), abs=1e-9)
    carved = build_gripper(design, meshes, load_template("palm3"), MU, max_tries=1).checks
    assert carved["pads_on_contacts"]["ok"] and carved["pads_on_contacts"]["worst_landing_mm"] < 0.05
    assert all(c["ok"] for c in carved.values())


@pytest.mark.parametrize("case, check", [(spool, "open_approach_clear"),
                                         (mushroom, "closed_contact_only_at_pads")])
def test_palm_planted_collisions_are_caught_on_every_pose_tried(case, check):
    design, meshes = design_of([case()])
    build = build_gripper(design, meshes, load_template("palm3"), MU, max_tries=3)
    assert not build.checks[check]["ok"] and not build.search["passed"]
    assert build.search["tried"] == 3 and all(check in r["failed"] for r in build.search["rows"])


def test_palm_slides_that_meet_are_caught():
    # three 20 mm wide slides around a 24 mm prism reach into each other near the axis
    design, meshes = design_of([prism(), cylinder("c", radius=12.4)])
    apart = build_gripper(design, meshes, load_template("palm3"), MU, max_tries=2).checks["fingers_apart"]
    assert not apart["ok"] and max(p["slide_overlap_mm3"] for p in apart["pairs"]) > 1.0


@pytest.mark.parametrize("case, check", [(spool, "open_approach_clear"),
                                         (mushroom, "closed_contact_only_at_pads")])
def test_planted_collisions_are_caught_and_refused(tmp_path, case, check):
    design, meshes = design_of([case()])
    build = build_gripper(design, meshes, load_template("centric3"), MU)
    assert not build.checks[check]["ok"]
    with pytest.raises(GripError, match=f"export refused, .*{check}"):
        export_design(design, meshes, load_template("centric3"), tmp_path / "out", mu=MU)
    assert list(tmp_path.iterdir()) == []
    doc = export_design(design, meshes, load_template("centric3"), tmp_path / "out", force=True, mu=MU)
    assert not doc["passed"] and doc["forced"] and any(f.startswith(check) for f in doc["failed"])
    assert json.loads((tmp_path / "out" / "design.json").read_text())["passed"] is False


def test_jaws_outside_the_friction_cone_are_refused_but_a_palm_fits(tmp_path):
    name, mesh, _, _ = cylinder()
    pts, nrm = radial(20.0, angles=np.radians([0.0, 90.0, 180.0]))
    design, meshes = design_of([(name, mesh, pts, nrm)])
    with pytest.raises(GripError, match=r"closing_in_cone: a jaw closes 3\.4 deg outside its friction cone "
                                        r"\(centric3's jaws close along fixed directions 120 deg apart, while this "
                                        r"design's contacts push along azimuths"):
        export_design(design, meshes, load_template("centric3"), tmp_path / "c", mu=0.5)
    doc = export_design(design, meshes, load_template("palm3"), tmp_path / "p", mu=0.5)
    assert doc["passed"] and doc["closing_margin"]["worst_margin_deg"] == pytest.approx(math.degrees(math.atan(0.5)),
                                                                                         abs=1e-3)
    assert _files(tmp_path) == ["p"]


def test_the_spool_collides_only_on_the_approach():
    design, meshes = design_of([spool()])
    checks = build_gripper(design, meshes, load_template("centric3"), MU).checks
    assert checks["closed_contact_only_at_pads"]["ok"] and checks["pads_on_contacts"]["ok"]
    worst = np.array(checks["open_approach_clear"]["overlap_mm3"])
    assert (worst > 1.0).all()  # every open finger meets the near flange
    design, meshes = design_of([cylinder(height=60)])
    assert build_gripper(design, meshes, load_template("centric3"), MU).checks["open_approach_clear"]["ok"]


def test_fingers_that_hit_each_other_are_caught():
    design, meshes = design_of([cylinder("rod", radius=3.0, height=30, sections=32)])
    checks = build_gripper(design, meshes, load_template("centric3", {"pad_radius_mm": 8.0}), MU).checks
    assert not checks["fingers_apart"]["ok"]
    assert max(p["closed_overlap_mm3"] for p in checks["fingers_apart"]["pairs"]) > 1.0


def test_bad_output_folders_are_refused_untouched(tmp_path, two_parts):
    design, meshes = two_parts
    tmpl = load_template("centric3")
    a_file = tmp_path / "file.txt"
    a_file.write_text("keep")
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    cases = [(a_file, "output folder is a file"), (foreign, "not a gripdesign export"),
             (a_file / "sub", "parent is not a folder"), (tmp_path / "no" / "such" / "dir", "parent does not exist")]
    for target, words in cases:
        with pytest.raises(GripError, match=words):
            export_design(design, meshes, tmpl, target, mu=MU)
    assert _files(tmp_path) == ["file.txt", "mine"] and _files(foreign) == ["notes.txt"]
    assert a_file.read_text() == "keep"


def test_a_previous_export_is_replaced_and_parents_can_be_made(tmp_path, two_parts):
    design, meshes = two_parts
    out = tmp_path / "a" / "b" / "jaws"
    export_design(design, meshes, load_template("centric3"), out, mu=MU, parents=True)
    (out / "stale.txt").write_text("old")
    doc = export_design(design, meshes, load_template("palm3"), out, mu=MU)
    assert doc["template"]["name"] == "palm3" and "stale.txt" not in _files(out) and "palm.stl" in _files(out)
    assert _files(out.parent) == ["jaws"]


def test_a_contact_no_jaw_can_reach_is_a_clear_error(tmp_path):
    name, mesh, pts, _ = cylinder()
    same = np.tile([1.0, 0.0, 0.0], (3, 1))  # every normal along +x: two jaws would push from behind
    design, meshes = design_of([(name, mesh, pts, same)])
    with pytest.raises(GripError, match=r"finger \d: its contact normal is \d+ deg off its jaw's direction"):
        export_design(design, meshes, load_template("centric3"), tmp_path / "x", force=True, mu=MU)
    assert list(tmp_path.iterdir()) == []


def test_missing_mesh_is_a_clear_error(tmp_path, two_parts):
    design, meshes = two_parts
    with pytest.raises(GripError, match="no mesh for part 'can-b'"):
        export_design(design, {"can a": meshes["can a"]}, load_template("centric3"), tmp_path / "x", mu=MU)
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- CLI

@pytest.fixture()
def cli():
    from gripdesign.plugin.cli import app

    return lambda *args: CliRunner().invoke(app, list(args))


def test_cli_templates_lists_both_with_json(cli, tmp_path):
    res = cli("templates", "--json")
    assert res.exit_code == 0
    data = json.loads(res.stdout)
    assert [t["name"] for t in data["templates"]] == ["centric3", "palm3"]
    rows = {r["name"]: r for r in data["templates"][0]["params"]}
    assert rows["stroke_mm"]["value"] == 6.0 and rows["stroke_mm"]["unit"] == "mm"
    res = cli("templates")
    assert res.exit_code == 0 and "centric3" in res.stdout and "pad_radius_mm" in res.stdout


def test_cli_templates_show_project_overrides(cli, tmp_path):
    from gripdesign.store.catalog import Project

    Project.init(tmp_path / "p").close()
    toml = tmp_path / "p" / "gripdesign.toml"
    toml.write_text(toml.read_text() + "\n[template.centric3]\nstroke_mm = 4.0\n")
    data = json.loads(cli("templates", "-p", str(tmp_path / "p"), "--json").stdout)
    assert data["templates"][0]["overridden"] == ["stroke_mm"]
    toml.write_text(toml.read_text().replace("stroke_mm = 4.0", "stroke_mm = -4.0"))
    res = cli("templates", "-p", str(tmp_path / "p"))
    assert res.exit_code == 2 and res.stderr.strip().count("\n") == 0
    assert res.stderr.startswith("error: ") and "stroke_mm = -4.0 is out of range" in res.stderr


def test_cli_export_bad_input_is_one_line_exit_2(cli, tmp_path):
    from gripdesign.store.catalog import Project

    Project.init(tmp_path / "p").close()
    (tmp_path / "f").write_text("x")
    for args, words in [(["--template", "jaws9"], "unknown template 'jaws9'"),
                        (["--out", str(tmp_path / "f")], "output folder is a file")]:
        res = cli("export", "1", "-p", str(tmp_path / "p"), *args)
        assert res.exit_code == 2, res.output
        assert res.stderr.startswith("error: ") and words in res.stderr and res.stderr.strip().count("\n") == 0
    toml = tmp_path / "p" / "gripdesign.toml"
    toml.write_text(toml.read_text() + "\n[template.centric3]\nstroke_mm = 12.0\n")
    res = cli("export", "1", "-p", str(tmp_path / "p"), "--out", str(tmp_path / "new"))
    assert res.exit_code == 2 and "exceeds what the gripper allows" in res.stderr
    assert _files(tmp_path) == ["f", "p"]
    res = cli("export", "--help")
    assert res.exit_code == 0 and "Example:" in res.stdout and "gripdesign export 1" in res.stdout


@pytest.fixture()
def solved_project(tmp_path, cli):
    """A project with one part (a cylinder) and a stored solve whose design 1 grasps it radially."""
    from gripdesign.store.catalog import Project
    from gripdesign.engine.features import FEATURE_NAMES as FEATURES
    from gripdesign.store.designs import DESIGN_COLUMNS, PART_COLUMNS, SOLVE_COLUMNS, write_solve

    proj = tmp_path / "p"
    assert cli("init", str(proj)).exit_code == 0
    stl = tmp_path / "can.stl"
    trimesh.creation.cylinder(radius=20.0, height=60.0, sections=64).export(stl)
    res = cli("add-part", str(stl), "-p", str(proj), "--contacts", "12", "--json")
    assert res.exit_code == 0, res.output
    pts, nrm = cylinder()[2:]
    with Project.open(proj) as pr:
        part = pr.part("can")
        solve = {c: None for c, _ in SOLVE_COLUMNS}
        solve.update(parts=["can"], part_ids=[part["part_id"]], cover=[1], n_designs=1, n_complete=1)
        design = {c: 0.0 for c, _ in DESIGN_COLUMNS}
        design.update(design_id=1, complete=True, n_covered=1, worst_q=0.25, searched=[part["part_id"]],
                      **{f: 0.1 for f in FEATURES})
        row = {c: 0 for c, _ in PART_COLUMNS}
        row.update(design_id=1, part_id=part["part_id"], part="can", q=0.3, verified_q=0.25, covered=True,
                   **{f"{a}{k + 1}": pts[k, i] for k in range(3) for i, a in enumerate("xyz")},
                   **{f"n{a}{k + 1}": nrm[k, i] for k in range(3) for i, a in enumerate("xyz")})
        write_solve(pr.con, solve, [design], [row])
    return proj


def test_cli_export_writes_and_reports(cli, solved_project, tmp_path):
    out = tmp_path / "jaws"
    res = cli("export", "1", "-p", str(solved_project), "--out", str(out), "--json")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["design_id"] == 1 and doc["passed"] and [p["part"] for p in doc["parts"]] == ["can"]
    assert (out / "design.json").is_file() and all((out / f).is_file() for f in doc["fingers"])
    res = cli("export", "1", "-p", str(solved_project), "--template", "palm3")
    assert res.exit_code == 0, res.output
    assert "template palm3" in res.stdout and "ok   open_approach_clear" in res.stdout
    assert (solved_project / "exports" / "design_1" / "palm.stl").is_file()


def test_cli_export_unknown_design_is_one_line_exit_2(cli, solved_project, tmp_path):
    res = cli("export", "7", "-p", str(solved_project), "--out", str(tmp_path / "x"))
    assert res.exit_code == 2 and res.stderr.startswith("error: ") and res.stderr.strip().count("\n") == 0
    assert "no design 7" in res.stderr
    assert not (tmp_path / "x").exists() and not (solved_project / "exports").exists()
