"""Buildable designs on a family of small parts: solve and export agree on what a gripper builds.

The family (tests/small_family.py): a 24 x 45 mm can, an 18 x 45 mm bottle and a 45 mm soap
bar, 250 contacts each, default settings. The blind search ranks two-against-one designs
first, which the old default gripper (centric3 at its one fixed size) mostly cannot build; solve
now checks its best designs against every allowed template and size, ranks the buildable
ones first, and export without --template writes the first template that builds.
"""
from __future__ import annotations

import json
import shutil
import subprocess

import manifold3d as m3
import numpy as np
import pytest
import trimesh

from buildable_checks import assert_solve_and_export_agree, cli, fully_checked_copy, set_gripper_keys
from cli_checks import error_line, ok
from small_family import CONTACTS, NAMES, write_family
from store_checks import project_with
from gripdesign.engine.buildable import judge
from gripdesign.store.catalog import Project
from gripdesign.store.settings import GripperLimits
from gripdesign.store.designs import load_design
from gripdesign.workflows.solve import SolveRequest, solve
from gripdesign.store.templates import load_template

SLICER = shutil.which("prusa-slicer")
CUT_TOL_MM3 = 0.05  # a finger may overlap a posed part by this much (float32 STL rounding of the carve)


@pytest.fixture(scope="module")
def family(tmp_path_factory):
    """(project path, solve summary) of the family at CONTACTS contacts, default settings."""
    root = tmp_path_factory.mktemp("family")
    proj = project_with(root, write_family(root / "parts"), CONTACTS)
    return proj, solve(proj, SolveRequest())


def _load(proj, design_id):
    with Project.open(proj, read_only=True) as pr:
        design = load_design(pr, design_id)
        return design, {pg.part: pr.mesh(pg.part_id) for pg in design.parts}, pr.settings


def test_the_old_fixed_size_centric_gripper_builds_few_of_the_familys_designs(family):
    """Most designs are two-against-one grasps the fixed-size centric3 cannot close inside the
    cones; designs by non-maximum suppression are distinct configurations, so a few others may
    suit it."""
    proj, summary = family
    assert [p for p in summary["parts"]] == list(NAMES) and len(summary["designs"]) >= 3
    built = 0
    for d in summary["designs"]:
        design, meshes, settings = _load(proj, d["id"])
        verdict = judge(design, meshes, [load_template("centric3")], settings.grasp.mu).verdict
        built += verdict.passed
        assert verdict.passed or verdict.failed[0] == "closing_in_cone"
    assert built * 2 < len(summary["designs"]), (built, len(summary["designs"]))


def test_solve_reports_three_buildable_designs_and_ranks_them_first(family):
    _, summary = family
    designs = summary["designs"]
    built = [d for d in designs if d["builds_with"]]
    assert len(built) >= 3
    assert [d["id"] for d in built] == [d["id"] for d in designs[:len(built)]]  # buildable first
    for group in (built, [d for d in designs if not d["builds_with"]]):
        qs = [d["worst_q"] for d in group]
        assert qs == sorted(qs, reverse=True)  # then by worst verified Q
    assert summary["best_buildable"] == built[0]["id"] == 1
    assert summary["templates"] == ["centric3", "palm3"]
    for d in designs:
        if d["buildable"] is None:
            continue
        assert [v["template"] for v in d["buildable"]] == ["centric3", "palm3"]
        for v in d["buildable"]:
            assert v["passed"] == (v["failed"] == []) and isinstance(v["margin_deg"], float)
            assert len(v["reasons"]) == len(v["failed"])
    counts = summary["buildable_counts"]
    assert sum(counts.values()) >= 3 and summary["buildable_checked"] <= GripperLimits.check_top


def test_check_top_and_buildable_wanted_bound_the_checks(family, tmp_path):
    """gripper.check_top and gripper.buildable_wanted (gripdesign.toml): at most check_top
    complete designs checked, best first; the checks stop at buildable_wanted buildable ones;
    0 checks none (every design then ranked by worst Q alone); a bad value is one clear line."""
    proj, default = family
    by_q = sorted(default["designs"], key=lambda d: -d["worst_q"])
    for top, wanted in ((2, 100), (8, 1), (0, 3)):
        copy = tmp_path / f"top{top}_wanted{wanted}"
        shutil.copytree(proj, copy)
        set_gripper_keys(copy, check_top=top, buildable_wanted=wanted)
        summary = solve(copy, SolveRequest())
        checked = [d for d in summary["designs"] if d["buildable"] is not None]
        assert summary["buildable_checked"] == len(checked) <= top
        built = [d for d in checked if d["builds_with"]]
        assert len(built) <= wanted
        if top == 2:
            assert len(checked) == 2  # the family has more complete designs than that
        if wanted == 1:
            assert len(built) == 1 and built[0]["id"] == 1
            first = next(i for i, d in enumerate(by_q) if d["builds_with"])  # by the default solve's verdicts
            assert len(checked) == first + 1
        if top == 0:
            assert checked == [] and [d["worst_q"] for d in summary["designs"]] == [d["worst_q"] for d in by_q]
    bad = tmp_path / "bad"
    shutil.copytree(proj, bad)
    set_gripper_keys(bad, check_top=-1)
    error_line(cli("solve", "-p", bad), "gripdesign.toml", "gripper.check_top")


def _manifold(path):
    tm = trimesh.load(path, force="mesh")
    tm.merge_vertices()
    return m3.Manifold(m3.Mesh(vert_properties=np.asarray(tm.vertices, dtype=np.float32),
                               tri_verts=np.asarray(tm.faces, dtype=np.uint32)))


def _check_grasp_geometry(folder, meshes, doc):
    """Each finger, closed onto each part by its stroke, touches that part at its contact
    (within the template's contact tolerance) and does not cut into it."""
    tol = doc["template"]["params"]["contact_tol_mm"]
    fingers = [_manifold(folder / name) for name in doc["fingers"]]
    for part in doc["parts"]:
        mesh = meshes[part["part"]]
        t = np.array(part["transform"])
        posed = m3.Manifold(m3.Mesh(vert_properties=np.asarray(mesh.vertices @ t[:3, :3].T + t[:3, 3], np.float32),
                                    tri_verts=np.asarray(mesh.faces, dtype=np.uint32)))
        for k, (finger, jaw) in enumerate(zip(fingers, doc["jaws"])):
            shift = part["finger_stroke_mm"][k] * np.array(jaw["closing_direction"])
            closed = finger.translate(shift.tolist())
            assert (closed ^ posed).volume() <= CUT_TOL_MM3, (part["part"], k)
            assert closed.min_gap(posed, 10.0) <= tol, (part["part"], k)
            contact = np.array(part["points_gripper"][k])
            probe = m3.Manifold.tetrahedron().scale([1e-4] * 3).translate(contact.tolist())
            assert closed.min_gap(probe, 10.0) <= tol, (part["part"], k)


def _slice(stl, tmp_path):
    gcode = tmp_path / (stl.stem + ".gcode")
    res = subprocess.run([SLICER, "--export-gcode", str(stl), "--output", str(gcode)], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert gcode.read_text(errors="replace").count(";LAYER_CHANGE") > 10


@pytest.mark.skipif(SLICER is None, reason="PrusaSlicer not installed (.ci/run installs it)")
def test_export_of_the_best_design_without_template_builds_touches_and_slices(family, tmp_path):
    proj, summary = family
    best = summary["best_buildable"]
    out = tmp_path / "best"
    doc = json.loads(ok(cli("export", best, "-p", proj, "--out", out, "--json")).stdout)
    first = next(v for v in summary["designs"][0]["buildable"] if v["passed"])
    assert doc["passed"] and doc["template"]["name"] == first["template"] and doc["template"]["size"] == first["size"]
    assert doc["buildable"]["passed"] and doc["buildable"]["failed"] == []
    _, meshes, _ = _load(proj, best)
    _check_grasp_geometry(out, meshes, doc)
    for name in doc["fingers"] + ([doc["palm"]] if doc.get("palm") else []):
        _slice(out / name, tmp_path)


@pytest.mark.skipif(SLICER is None, reason="PrusaSlicer not installed (.ci/run installs it)")
def test_every_design_solve_marks_buildable_exports_and_slices(family, tmp_path):
    proj, summary = family
    marked = [d for d in summary["designs"] if d["builds_with"]]
    for d in marked:
        out = tmp_path / f"d{d['id']}"
        doc = json.loads(ok(cli("export", d["id"], "-p", proj, "--out", out, "--json")).stdout)
        assert doc["passed"] and doc["template"]["name"] == d["builds_with"][0]
        _, meshes, _ = _load(proj, d["id"])
        _check_grasp_geometry(out, meshes, doc)
        for name in doc["fingers"]:
            _slice(out / name, tmp_path)


@pytest.fixture(scope="module")
def fully_checked(family, tmp_path_factory):
    """A copy of the family project solved with every complete design checked."""
    return fully_checked_copy(family[0], tmp_path_factory.mktemp("all") / "proj")


def test_solve_and_export_agree_on_every_design_of_the_family(fully_checked, tmp_path):
    proj, summary = fully_checked
    assert all(d["buildable"] is not None for d in summary["designs"])
    assert_solve_and_export_agree(proj, tmp_path)


def test_designs_and_solve_show_the_buildable_column(family):
    proj, summary = family
    res = ok(cli("designs", "-p", proj))
    assert "buildable" in res.stdout and "yes: palm3" in res.stdout
    assert "buildability checked on the best" in res.stdout
    data = json.loads(ok(cli("designs", "-p", proj, "--json")).stdout)
    assert [d["buildable"] for d in data["designs"]] == [d["buildable"] for d in summary["designs"]]


def test_export_size_flag_pins_a_size_and_refuses_an_unknown_one(family, tmp_path):
    proj, summary = family
    best = summary["best_buildable"]
    first = next(v for v in summary["designs"][0]["buildable"] if v["passed"])
    sizes = load_template(first["template"]).sizes
    bigger = sizes[sizes.index(first["size"]) + 1]
    doc = json.loads(ok(cli("export", best, "-p", proj, "-t", first["template"], "--size", bigger, "--out",
                             tmp_path / "big", "--json")).stdout)
    assert doc["template"]["size"] == bigger and doc["buildable"]["sizes_tried"] == [bigger]
    error_line(cli("export", best, "-p", proj, "--size", "XL", "--out", tmp_path / "x"), "unknown size 'XL'")
    assert not (tmp_path / "x").exists()
