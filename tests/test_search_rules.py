"""The search rules of templates with 120-deg jaws (workflows/buildable.py, docs/gripper.md "Search rules").

The rule: 120-deg jaws close inside the friction cones of contacts i, j only if their inward
normals make at least 120 deg - 2 atan(mu) (less a slack for verification's move). Tested
here: its SQL on the stored features equals the angle of the stored contact normals; the
bound it comes from is never below the pose search's best margin (random designs); and on
real solves it never removes a design the full checks pass.
"""
from __future__ import annotations

import math
import shutil

import duckdb
import numpy as np
import pytest

from buildable_checks import fully_checked_copy
from small_family import CONTACTS, ROUND_NAMES, write_family
from store_checks import project_with
from gripdesign.engine.buildable import cone_bound
from gripdesign.engine.gripper import DesignInputs
from gripdesign.engine.pose import pose_search
from gripdesign.store import rules
from gripdesign.store.settings import GripperLimits, parse_settings
from gripdesign.workflows.solve import SolveRequest, solve

MU = 0.6


@pytest.fixture(scope="module")
def round_family(tmp_path_factory):
    """(project, fully checked summary) of ROUND_NAMES at CONTACTS contacts, default settings."""
    root = tmp_path_factory.mktemp("round")
    proj = project_with(root, write_family(root / "parts", ROUND_NAMES), CONTACTS)
    return fully_checked_copy(proj, root / "checked")


def test_the_rule_is_off_while_a_template_with_free_directions_is_allowed():
    assert rules.search_rule(parse_settings("gripdesign.toml", "")) is None
    rule = rules.search_rule(parse_settings("gripdesign.toml", '[gripper]\ntemplates = ["centric3"]\n'))
    assert rule is not None and rule.count("<=") == 3
    view = rules.search_view("SELECT 1", parse_settings("gripdesign.toml", '[gripper]\ntemplate = "centric3"\n'))
    assert view.startswith("SELECT * FROM (SELECT 1) AS lab WHERE ")
    least = rules.fixed_jaw_rule(MU)
    assert least == pytest.approx(math.radians(120.0 - 2 * math.degrees(math.atan(MU)) - 2 * rules.SEARCH_SLACK_DEG))
    assert rules.fixed_jaw_rule(3.0) is None  # wide cones: no pair of normals is ruled out


def test_the_sql_pair_cosines_are_the_stored_contact_normals_angles(round_family):
    proj, _ = round_family
    c12, c23, c13 = rules.pair_cosines_sql()
    con = duckdb.connect(str(proj / "gripdesign.duckdb"), read_only=True)
    rows = con.execute(f"""
        SELECT {c12}, {c23}, {c13},
               n1.nx * n2.nx + n1.ny * n2.ny + n1.nz * n2.nz,
               n2.nx * n3.nx + n2.ny * n3.ny + n2.nz * n3.nz,
               n1.nx * n3.nx + n1.ny * n3.ny + n1.nz * n3.nz
        FROM labelings l
        JOIN contacts n1 ON n1.part_id = l.part_id AND n1.contact_id = l.c1
        JOIN contacts n2 ON n2.part_id = l.part_id AND n2.contact_id = l.c2
        JOIN contacts n3 ON n3.part_id = l.part_id AND n3.contact_id = l.c3
        USING SAMPLE 20000 ROWS (reservoir, 7)""").fetchall()
    a = np.array(rows)
    assert a.shape == (20000, 6)
    assert np.abs(a[:, :3] - a[:, 3:]).max() < 1e-9


def test_the_bound_is_never_below_the_pose_searchs_margin():
    """Random one- and two-part designs (normals within atan(mu) of the contact plane, as in
    every force-closure grasp): the 120-deg bound is an upper bound of the best pose's margin
    found by the full search, so a negative bound is an exact refusal."""
    rng = np.random.default_rng(11)
    negative = 0
    for trial in range(80):
        m = 1 + trial % 2
        ang = rng.uniform(0.0, 2 * np.pi, (m, 1)) + np.radians([0.0, 120.0, 240.0]) + rng.normal(0.0, 0.7, (m, 3))
        pts = np.stack([20 * np.cos(ang), 20 * np.sin(ang), rng.uniform(-2, 2, (m, 3))], axis=2)
        lift = rng.uniform(-0.9, 0.9, (m, 3)) * math.atan(MU)
        turn = ang + rng.normal(0.0, 0.5, (m, 3))
        nrm = np.stack([np.cos(lift) * np.cos(turn), np.cos(lift) * np.sin(turn), np.sin(lift)], axis=2)
        verts = [np.vstack([p, p + 1.0, p - 1.0]) for p in pts]
        inputs = DesignInputs(names=[f"p{i}" for i in range(m)], points=pts, normals=nrm, verts=verts, faces=[],
                              coms=np.zeros((m, 3)), loads=np.zeros(m))
        bound = cone_bound(inputs, MU)["bound"]
        best = pose_search(pts, nrm, verts, MU, math.pi / 2, False, grid=False).best_margin
        assert best <= bound + 1e-9
        negative += bound < 0
    assert 10 <= negative <= 70  # both sides of the bound are exercised


def _stored_pair_angles(proj, design_id):
    """Per part of a design, the least angle (rad) between two of its matched grasp's
    stored inward contact normals."""
    con = duckdb.connect(str(proj / "gripdesign.duckdb"), read_only=True)
    rows = con.execute("""
        SELECT least(acos(least(1, greatest(-1, a.nx * b.nx + a.ny * b.ny + a.nz * b.nz))),
                     acos(least(1, greatest(-1, b.nx * c.nx + b.ny * c.ny + b.nz * c.nz))),
                     acos(least(1, greatest(-1, a.nx * c.nx + a.ny * c.ny + a.nz * c.nz))))
        FROM design_parts dp
        JOIN contacts a ON a.part_id = dp.part_id AND a.contact_id = dp.c1
        JOIN contacts b ON b.part_id = dp.part_id AND b.contact_id = dp.c2
        JOIN contacts c ON c.part_id = dp.part_id AND c.contact_id = dp.c3
        WHERE dp.design_id = ? AND dp.covered""", [design_id]).fetchall()
    return [r[0] for r in rows]


def test_the_rule_keeps_every_design_centric3_builds(round_family):
    proj, summary = round_family
    least = rules.fixed_jaw_rule(MU)
    built = [d for d in summary["designs"] if "centric3" in d["builds_with"]]
    assert len(built) >= 2
    for d in built:
        assert min(_stored_pair_angles(proj, d["id"])) >= least - 1e-9, d["id"]


def test_a_centric_only_project_searches_only_what_the_rule_keeps(round_family, tmp_path):
    proj, full = round_family
    copy = tmp_path / "proj"
    shutil.copytree(proj, copy)
    toml = copy / "gripdesign.toml"
    toml.write_text(toml.read_text().replace('templates = ["centric3", "palm3"]', 'templates = ["centric3"]'))
    summary = solve(copy, SolveRequest())
    assert summary["search_rule"] and summary["templates"] == ["centric3"]
    least = rules.fixed_jaw_rule(MU)
    for d in summary["designs"] + summary["partial"]:
        assert min(_stored_pair_angles(copy, d["id"])) >= least - 1e-9
    found = sum(1 for d in summary["designs"] if d["builds_with"])
    assert found >= min(GripperLimits.buildable_wanted, sum(1 for d in full["designs"] if "centric3" in d["builds_with"]))
