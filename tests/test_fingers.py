"""Gripper pose, jaw assignment and finger solids (engine/pose.py, engine/fingers.py)."""
from __future__ import annotations

import math

import manifold3d as m3
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings, strategies as st

from export_cases import cylinder, design_of, moved, prism, radial, sphere
from gripdesign.engine.fingers import to_arrays
from gripdesign.engine.pose import align_triangles, grasp_pose, kabsch
from gripdesign.workflows.writers import build_gripper
from gripdesign.store.templates import load_template

MU = 0.6
ALPHA = math.atan(MU)


@pytest.fixture(scope="module")
def centric():
    return load_template("centric3")


@pytest.fixture(scope="module")
def cyl_build(centric):
    design, meshes = design_of([cylinder()])
    return build_gripper(design, meshes, centric, MU)


def _inside(solid, point, eps=0.05) -> bool:
    """Whether a small cube around point (3,) lies (partly) inside the solid."""
    probe = m3.Manifold.cube([eps] * 3, center=True).translate([float(x) for x in point])
    return (solid ^ probe).volume() > 0.5 * eps ** 3


def test_kabsch_recovers_a_rigid_motion():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(5, 3))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    rot, t = kabsch(src, src @ q.T + [1.0, 2.0, 3.0])
    assert np.allclose(rot, q, atol=1e-12) and np.allclose(t, [1.0, 2.0, 3.0], atol=1e-12)


def test_procrustes_aligns_congruent_triangles_exactly():
    pts, _ = radial(20.0)
    rng = np.random.default_rng(0)
    tris = []
    for s in range(3):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        q *= np.sign(np.linalg.det(q))
        tris.append(pts @ q.T + rng.normal(size=3) * 30)
    rot, trans, mean = align_triangles(np.stack(tris))
    for r, t, p in zip(rot, trans, tris):
        assert np.allclose(p @ r.T + t, mean, atol=1e-9)
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-12) and np.linalg.det(r) == pytest.approx(1.0)


def test_radial_contacts_get_the_full_cone_margin(cyl_build):
    pose = cyl_build.pose
    assert pose.margin == pytest.approx(ALPHA, abs=1e-5)
    assert sorted(pose.jaw_of_finger.tolist()) == [0, 1, 2]
    opening = -pose.directions
    # jaws 120 deg apart, phase 90 deg: jaw j opens along azimuth 90 + 120 j
    for k, j in enumerate(pose.jaw_of_finger):
        az = math.radians(90.0 + 120.0 * j)
        assert np.allclose(opening[k], [math.cos(az), math.sin(az), 0.0], atol=1e-12)
    # contact k's outward normal points along finger k's opening direction
    assert np.allclose(pose.normals[0], opening, atol=1e-5)


def test_tilted_normals_lose_exactly_their_tilt():
    name, mesh, pts, nrm = sphere(lat_deg=10.0)
    pose = grasp_pose(pts[None], nrm[None], [np.asarray(mesh.vertices)], MU, math.pi / 2, False, 12.0, 20.0)
    assert pose.margin == pytest.approx(ALPHA - math.radians(10.0), abs=1e-5)


def test_free_directions_fit_any_normals_centric_jaws_do_not():
    # antipodal pair plus a third contact at 90 deg: 120-deg jaws cannot all fit the cones
    angles = np.radians([0.0, 90.0, 180.0])
    pts, nrm = radial(20.0, angles=angles)
    verts = [np.asarray(trimesh.creation.cylinder(radius=20, height=40).vertices)]
    centric = grasp_pose(pts[None], nrm[None], verts, MU, math.pi / 2, False, 12.0, 20.0)
    free = grasp_pose(pts[None], nrm[None], verts, MU, math.pi / 2, True, 12.0, 20.0)
    # best 120-deg fit: jaws at -30, 0, +30 deg from the three normals -> worst angle 30 deg
    assert centric.margin == pytest.approx(ALPHA - math.radians(30.0), abs=1e-4)
    assert free.margin == pytest.approx(ALPHA, abs=1e-5)


def test_pose_is_rigid_and_lifts_parts_above_the_blocks(cyl_build, centric):
    pose = cyl_build.pose
    t = pose.transforms[0]
    assert np.allclose(t[:3, :3].T @ t[:3, :3], np.eye(3), atol=1e-12) and np.linalg.det(t[:3, :3]) > 0
    assert np.allclose(t[3], [0, 0, 0, 1])
    lo = np.asarray(cyl_build.parts[0].bounding_box())[2]
    assert lo == pytest.approx(centric.spec.floor_z, abs=1e-9)
    assert pose.points[0, :, 2].min() >= centric.spec.min_contact_z - 1e-9


def test_finger_is_one_watertight_solid_in_the_expected_volume_range(cyl_build, centric):
    s = centric.spec
    block = s.block_length * s.block_width * s.block_height
    holes = s.bolt_count * math.pi * (s.bolt_hole / 2) ** 2 * s.bolt_depth
    pad = math.pi * s.pad_radius ** 2 * s.pad_thickness * (1 - 0.01)  # 48-gon
    for f in cyl_build.fingers:
        vol = f.solid.volume()
        assert block - holes + pad <= vol <= sum(p.volume() for p in f.pieces)
        assert 5000.0 <= vol <= 8000.0  # default centric3 on a 40 mm cylinder: about 6600 mm^3
        assert len(f.solid.decompose()) == 1 and f.solid.genus() == 0
        v, faces = to_arrays(f.solid)
        tm = trimesh.Trimesh(v, faces, process=False)
        assert tm.is_watertight and tm.is_winding_consistent and tm.is_volume
        assert tm.volume == pytest.approx(vol, rel=1e-9)


def test_pad_centre_sits_on_the_contact_and_faces_the_normal(cyl_build, centric):
    s = centric.spec
    pose = cyl_build.pose
    for f in cyl_build.fingers:
        k = f.index
        p, n = pose.points[0, k], pose.normals[0, k]
        assert np.linalg.norm(f.centre - p) < 1e-9
        assert f.normal @ n == pytest.approx(1.0, abs=1e-12)
        # solid on the pad side of the contact, nothing on the part side of it
        assert _inside(f.solid, p + 0.5 * s.pad_thickness * n)
        assert _inside(f.solid, p + 0.05 * n + 0.8 * s.pad_radius * np.cross(n, [0, 0, 1]))
        assert not _inside(f.solid, p - 0.1 * n)
        assert not _inside(f.solid, p + (s.pad_thickness + 0.5) * n + 1.05 * s.pad_radius * np.array([0, 0, 1]))


def test_blind_bolt_holes_open_on_the_jaw_face(cyl_build, centric):
    s = centric.spec
    for f in cyl_build.fingers:
        jaw = f.jaw_frame
        for i in range(s.bolt_count):
            x = (i - (s.bolt_count - 1) / 2) * s.bolt_pitch
            bottom = jaw[:3, :3] @ [x, 0.0, 0.5] + jaw[:3, 3]
            top = jaw[:3, :3] @ [x, 0.0, s.bolt_depth + 0.5] + jaw[:3, 3]
            assert not _inside(f.solid, bottom) and _inside(f.solid, top)


@settings(max_examples=6, deadline=None, derandomize=True)
@given(st.integers(min_value=0, max_value=10_000))
def test_pose_and_fingers_do_not_depend_on_the_part_frame(seed):
    base = prism()
    ref_design, ref_meshes = design_of([base])
    design, meshes = design_of([moved(base, seed)])
    tmpl = load_template("centric3")
    a, b = build_gripper(ref_design, ref_meshes, tmpl, MU), build_gripper(design, meshes, tmpl, MU)
    assert b.pose.margin == pytest.approx(a.pose.margin, abs=1e-6)
    for fa, fb in zip(a.fingers, b.fingers):
        assert fb.solid.volume() == pytest.approx(fa.solid.volume(), rel=1e-6)
    # the transform maps the moved part's own contacts onto the fingertips
    t = b.pose.transforms[0]
    assert np.allclose(design.parts[0].points @ t[:3, :3].T + t[:3, 3], b.pose.points[0], atol=1e-9)
    assert np.allclose([f.centre for f in b.fingers], b.pose.points[0], atol=1e-6)


def test_two_similar_parts_share_pads_within_tolerance(centric):
    design, meshes = design_of([cylinder("a"), moved(cylinder("b", radius=20.6, height=50), 7)])
    build = build_gripper(design, meshes, centric, MU)
    pads = build.checks["pads_on_contacts"]
    assert pads["ok"] and pads["worst_normal_mm"] < 1e-9  # the centric jaws close onto each part
    assert pads["worst_in_plane_mm"] < 1.0
    assert build.closure[0] == pytest.approx(-build.closure[1], abs=1e-9)  # 0.6 mm radius spread, split
    assert abs(build.closure[0]) == pytest.approx(0.3, abs=1e-6)


# ----------------------------------------------------------------------------- palm: a slide per finger

@pytest.fixture(scope="module")
def palm():
    return load_template("palm3")


@pytest.fixture(scope="module")
def palm_build(palm):
    """Two cylinders, radius 20 and 20.6 mm (the second in another frame), on palm3."""
    design, meshes = design_of([cylinder("a"), moved(cylinder("b", radius=20.6, height=50), 7)])
    return build_gripper(design, meshes, palm, MU)


def test_palm_strokes_take_up_the_normal_gap_per_part(palm_build, palm):
    build = palm_build
    # the larger part meets the nominal pads; the fingers close 0.6 mm further on the smaller one
    assert np.allclose(build.strokes[1], 0.0, atol=1e-9)
    assert np.allclose(build.strokes[0], 0.6, atol=1e-6)
    pads = build.checks["pads_on_contacts"]
    assert pads["ok"] and pads["worst_normal_mm"] < 1e-9 and pads["worst_in_plane_mm"] < 1e-6
    assert pads["worst_landing_mm"] < 1e-3
    travel = build.checks["jaw_travel"]
    assert travel["ok"] and travel["travel_needed_mm"] == pytest.approx(palm.spec.stroke + 0.6 + palm.spec.grip_reserve)
    assert all(c["ok"] for c in build.checks.values()), [k for k, c in build.checks.items() if not c["ok"]]


def test_palm_fingers_ride_their_slides_behind_their_pads(palm_build, palm):
    s = palm.spec
    for f, slide in zip(palm_build.fingers, palm_build.slides):
        # the finger frame sits under the pad centre, its x axis along the opening direction
        assert np.allclose(f.origin, [f.centre[0], f.centre[1], 0.0], atol=1e-12)
        assert abs(f.opening[2]) < 1e-12 and f.opening @ f.normal > 0.9
        # the riser stands behind the pad's back face, on the mount block, on the carriage
        assert f.r_out >= s.pad_thickness + s.beam_thickness / 2
        assert f.block_x == f.r_out
        lo, hi = np.asarray(slide.solid.bounding_box()).reshape(2, 3)[:, 2]
        assert lo == pytest.approx(s.palm.thickness) and hi == pytest.approx(s.base_z)
        block_top = f.jaw_frame[:3, 3] + [0.0, 0.0, 0.5]
        assert _inside(f.solid, block_top) and _inside(slide.solid, block_top - [0.0, 0.0, 1.0])
        # the slide body holds the carriage from the most closed grasp to the open pose
        along = (np.asarray(slide.footprint) - f.origin[:2]) @ f.opening[:2]
        assert along.min() <= slide.span[0] - s.block_length / 2 + 1e-9
        assert along.max() >= slide.span[1] + s.block_length / 2 - 1e-9
        # the palm plate lies under the whole slide
        centre = np.r_[np.asarray(slide.footprint).mean(axis=0), s.palm.thickness / 2]
        assert _inside(palm_build.palm, centre + [0.0, 0.0, 0.3 * s.palm.thickness])


def test_palm_pads_grow_until_every_contact_lands_on_them():
    name, mesh, _, _ = cylinder("c2")
    pts, nrm = radial(20.0, angles=np.radians([0.0, 140.0, 240.0]))  # a differently shaped triangle
    design, meshes = design_of([cylinder("c1"), moved((name, mesh, pts, nrm), 3)])
    build = build_gripper(design, meshes, load_template("palm3", {"pad_radius_mm": 1.0}), MU, max_tries=1)
    pads = build.checks["pads_on_contacts"]
    radii = np.array([f.pad_radius for f in build.fingers])
    offsets = np.array(pads["in_plane_offset_mm"]).max(axis=0)
    assert (radii > 1.0).any() and pads["ok"]
    assert (offsets <= radii - 0.5 + 1e-9).all() and (radii - 0.5 < offsets + 0.5 + 1e-9).all()  # smallest 0.5 step
    capped = build_gripper(design, meshes, load_template("palm3", {"pad_radius_mm": 1.0, "pad_radius_max_mm": 1.0}),
                           MU, max_tries=1)
    assert not capped.checks["pads_on_contacts"]["ok"]
    assert capped.checks["pads_on_contacts"]["worst_rim_margin_mm"] < 0.0


@settings(max_examples=4, deadline=None, derandomize=True)
@given(st.integers(min_value=0, max_value=10_000))
def test_palm_build_does_not_depend_on_the_part_frame(seed):
    tmpl = load_template("palm3")
    a = build_gripper(*design_of([cylinder("a"), cylinder("b", radius=20.6, height=50)]), tmpl, MU)
    b = build_gripper(*design_of([moved(cylinder("a"), seed), moved(cylinder("b", radius=20.6, height=50), seed + 1)]),
                      tmpl, MU)
    assert a.search["passed"] and b.search["passed"]
    assert b.pose.margin == pytest.approx(a.pose.margin, abs=1e-6)
    assert np.allclose(np.sort(b.strokes, axis=1), np.sort(a.strokes, axis=1), atol=1e-6)
    va, vb = sorted(f.solid.volume() for f in a.fingers), sorted(f.solid.volume() for f in b.fingers)
    assert vb == pytest.approx(va, rel=1e-5)
