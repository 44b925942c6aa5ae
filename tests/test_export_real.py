"""Export on a real solved project: the paper's three example parts (handset, bottle, banana).

Their matched contact triangles are large (edges 80-145 mm) and differ within the
solve tolerances (edges by up to 4 %, normals by up to ~17 deg), and their contacts
push two-against-one: a centric 3-jaw gripper cannot hold them and must say why, a
palm with one slide per finger (palm3) must produce fingers that pass every check, its
pneumatic slides set to forces that balance.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh

from buildable_checks import assert_solve_and_export_agree, fully_checked_copy
from gripdesign.engine.buildable import judge
from gripdesign.engine.errors import GripError
from gripdesign.store.catalog import Project
from gripdesign.workflows.demo import PAPER_PARTS, example_file
from gripdesign.store.designs import load_design
from gripdesign.workflows.writers import export_design
from gripdesign.workflows.parts import AddRequest, add_part
from gripdesign.workflows.solve import SolveRequest, solve
from gripdesign.store.templates import load_template, template_for, template_series

CONTACTS = 250  # the smallest count (seed 0) at which the three parts share designs


@pytest.fixture(scope="module")
def real_project(tmp_path_factory):
    """(project path, solve summary) of the three paper parts at CONTACTS contacts each."""
    proj = tmp_path_factory.mktemp("real") / "proj"
    Project.init(proj).close()
    for name in PAPER_PARTS:
        add_part(proj, AddRequest(file=example_file(name), contacts=CONTACTS, workers=1))
    return proj, solve(proj, SolveRequest())


def _load(proj, design_id):
    with Project.open(proj, read_only=True) as pr:
        design = load_design(pr, design_id)
        meshes = {pg.part: pr.mesh(pg.part_id) for pg in design.parts}
        return design, meshes, pr.settings


def test_best_real_design_exports_with_palm3_and_every_check_passes(real_project, tmp_path):
    proj, summary = real_project
    complete = [d for d in summary["designs"] if d.get("complete", True)]
    assert complete, "the example parts share no design at this contact count"
    design, meshes, settings = _load(proj, complete[0]["id"])
    assert len(design.parts) == 3
    pts = [np.asarray(pg.points) for pg in design.parts]
    spans = [max(np.linalg.norm(p[i] - p[j]) for i, j in ((0, 1), (1, 2), (2, 0))) for p in pts]
    assert min(spans) > 60.0  # large triangles, as the issue describes
    doc = export_design(design, meshes, template_for(settings, "palm3"), tmp_path / "jaws", mu=settings.grasp.mu)
    assert doc["passed"] and doc["failed"] == [], doc["failed"]
    checks = doc["checks"]
    assert all(c["ok"] for c in checks.values())
    tol = doc["template"]["params"]["contact_tol_mm"]
    # every jaw inside every cone, the bodies clear, the pads catch every contact
    assert checks["closing_in_cone"]["margin_deg"] > 0.0
    closed = checks["closed_contact_only_at_pads"]
    assert np.max(closed["body_overlap_mm3"]) <= closed["tolerance_mm3"]
    assert np.max(closed["closing_path_overlap_mm3"]) <= closed["tolerance_mm3"]
    assert closed["min_body_gap_mm"] >= doc["template"]["params"]["clearance_mm"] - 1e-6
    pads = checks["pads_on_contacts"]
    assert pads["worst_normal_mm"] <= tol and pads["worst_landing_mm"] <= tol and pads["worst_rim_margin_mm"] >= tol
    # the parts' contacts differ: each finger's per-part stroke takes that up, within its slide's travel
    strokes = np.array([p["finger_stroke_mm"] for p in doc["parts"]])
    assert strokes.min() >= 0.0 and strokes.max() > 0.5
    assert checks["jaw_travel"]["travel_needed_mm"] <= checks["jaw_travel"]["travel_mm"]
    approach = checks["open_approach_clear"]
    assert approach["worst_overlap_mm3"] <= approach["tolerance_mm3"] and approach["min_gap_mm"] > 0.0
    assert checks["fingers_apart"]["min_gap_mm"] > 0.0
    assert checks["fingers_solid"]["flange_bolts_under_slides"] == []
    for name in [*doc["fingers"], doc["palm"]]:
        mesh = trimesh.load(tmp_path / "jaws" / name, force="mesh")
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.is_volume
    saved = json.loads((tmp_path / "jaws" / "design.json").read_text())
    assert saved["passed"] and [p["part"] for p in saved["parts"]] == [pg.part for pg in design.parts]


def test_centric3_refuses_the_real_design_and_says_why(real_project, tmp_path):
    proj, summary = real_project
    design, meshes, settings = _load(proj, summary["designs"][0]["id"])
    with pytest.raises(GripError) as err:
        export_design(design, meshes, template_series(settings, "centric3"), tmp_path / "c", mu=settings.grasp.mu)
    text = str(err.value)
    assert "\n" not in text and "closing_in_cone: 120-deg jaws cannot close inside the friction cones" in text
    assert "120 deg apart" in text and "palm3" in text
    # two contacts push the same way: far less than 120 deg - 2 atan(mu) = 58 deg apart
    apart = float(text.split(" push ")[1].split(" deg apart")[0])
    assert apart < 58.0
    assert not (tmp_path / "c").exists()
    assert math.isfinite(summary["designs"][0]["worst_q"])


def test_the_best_design_needs_chosen_set_forces_on_pneumatic_slides(real_project):
    """Two fingers push one way, one the other: with one set force for all three the part is
    pushed out of the grasp; with a force per slide (the lone finger pushing about as hard as
    the pair) it balances."""
    proj, summary = real_project
    design, meshes, settings = _load(proj, summary["designs"][0]["id"])
    equal = judge(design, meshes, [load_template("palm3", {"equal_forces": True})], settings.grasp.mu)
    assert not equal.verdict.passed and "forces_balance" in equal.verdict.failed
    balance = equal.outcome.chosen.checks["forces_balance"]
    assert balance["forces_n"] is None and balance["closing_directions_net"] > 0.5
    assert "holds" in next(r for r in equal.verdict.reasons if r.startswith("forces_balance"))
    chosen = judge(design, meshes, [load_template("palm3")], settings.grasp.mu)
    assert chosen.verdict.passed and chosen.verdict.forces_n is not None
    forces = np.array(chosen.verdict.forces_n)
    assert forces.max() / forces.min() > 1.5  # unequal, chosen per finger
    position = judge(design, meshes, [load_template("palm3", {"actuator": "position"})], settings.grasp.mu)
    assert position.verdict.passed and "forces_balance" not in position.outcome.chosen.checks


def test_solve_and_export_agree_on_every_design_of_the_paper_parts(real_project, tmp_path_factory, tmp_path):
    proj, _ = real_project
    copy, summary = fully_checked_copy(proj, tmp_path_factory.mktemp("all") / "proj")
    assert all(d["buildable"] is not None for d in summary["designs"])
    assert_solve_and_export_agree(copy, tmp_path)
