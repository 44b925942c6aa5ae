"""The collision checks' fast paths against their slow, obviously-right twins.

- engine.collide's separating-plane prefilter (Convex, pieces_apart, convex_apart): whenever it
  says "apart", the exact manifold3d boolean finds no overlap and min_gap at least its bound;
  checked on random, adversarial and near-touching poses of convex pieces against convex and
  concave parts.
- engine.palm.palm_hull against the hull of the drilled palm plate.
- engine.buildable.judge with every prefilter on against judge with every one off (each
  overlap decided by its boolean), on every checked design of a test project, both templates:
  the same verdicts, and with report=True the same check figures (to FIGURE_TOL: manifold3d 4's
  distance queries may differ in the last bits between two evaluations of one solid).
"""
from __future__ import annotations

import dataclasses
import math

import manifold3d as m3
import numpy as np
import pytest

from small_family import CONTACTS, write_family
from store_checks import project_with
from gripdesign.engine import collide, fingers, palm
from gripdesign.engine.buildable import judge
from gripdesign.engine.gripper import PAD_PROBE, build_gripper
from gripdesign.store.catalog import Project
from gripdesign.store.designs import load_design
from gripdesign.workflows.solve import SolveRequest, solve
from gripdesign.store.templates import load_template, template_series

GAP_TOL = 1e-6  # mm: min_gap against the prefilter's lower bound (manifold3d's float rounding)


def _concave_part():
    """A 30 mm cube with a 20 mm slot cut from its top: concave, so its hull is not itself."""
    return m3.Manifold.cube([30.0, 30.0, 30.0], center=True) - m3.Manifold.cube([20.0, 40.0, 20.0]).translate(
        [-10.0, -20.0, 0.0])


def _parts():
    return {"sphere": fingers.sphere(15.0, 32), "concave": _concave_part(),
            "cylinder": fingers.cylinder(30.0, 10.0, 24).translate([0.0, 0.0, -15.0])}


def _random_piece(rng):
    """A random convex piece: a rotated box, a cylinder or the hull of random points (mm)."""
    kind = rng.integers(3)
    if kind == 0:
        piece = m3.Manifold.cube(list(rng.uniform(1.0, 12.0, 3)), center=True)
    elif kind == 1:
        piece = fingers.cylinder(rng.uniform(1.0, 10.0), rng.uniform(0.5, 6.0), 48)
    else:
        piece = m3.Manifold.hull_points(np.ascontiguousarray(rng.normal(0.0, 4.0, (12, 3))))
    return piece.rotate(list(rng.uniform(-180.0, 180.0, 3)))


def _place(piece, part, rng, gap):
    """The piece moved along a random direction until its gap to the part is about `gap` mm
    (bisection on the exact min_gap; negative gaps: pushed in by that much)."""
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    lo, hi = 0.0, 80.0
    for _ in range(50):
        mid = (lo + hi) / 2
        moved = piece.translate(list(mid * u))
        if collide.overlap(moved, part) > 0.0 or moved.min_gap(part, 5.0) < max(gap, 0.0):
            lo = mid
        else:
            hi = mid
    return piece.translate(list((hi + min(gap, 0.0)) * u))


@pytest.mark.parametrize("name", ["sphere", "concave", "cylinder"])
def test_a_separating_plane_never_says_apart_when_the_boolean_finds_an_overlap(name):
    part = _parts()[name]
    verts = collide.vertices(part)
    mesh = part.to_mesh64()
    tris = collide.Triangles(verts[np.asarray(mesh.tri_verts, dtype=np.int64)])
    rng = np.random.default_rng(13)
    decided = {False: 0, True: 0}
    for i in range(120):
        gap = [1.0, 1e-2, 1e-4, 1e-6, 0.0, -1e-4, -0.5][i % 7]
        piece = _place(_random_piece(rng), part, rng, gap)
        exact = collide.overlap(piece, part)
        for with_mesh in (False, True):  # the hull's planes alone, then with the triangles (mesh_separation)
            bound = collide.pieces_apart([collide.Convex(piece)], verts, tris if with_mesh else None)
            if bound > 0.0:
                decided[with_mesh] += 1
                assert exact == 0.0
                assert piece.min_gap(part, 10.0) >= min(bound, 10.0) - GAP_TOL
            if gap < 0.0:
                assert bound == -math.inf  # overlapping pieces are never called apart
    assert decided[True] >= max(10, decided[False]), decided  # the triangles decide clear cases the hull cannot


def test_a_piece_inside_a_part_is_never_called_apart():
    parts = _parts()
    rng = np.random.default_rng(5)
    for name, centre in (("sphere", [0.0, 0.0, 0.0]), ("concave", [0.0, 0.0, -8.0]), ("cylinder", [0.0, 0.0, 0.0])):
        part = parts[name]
        verts = collide.vertices(part)
        mesh = collide.Triangles(verts[np.asarray(part.to_mesh64().tri_verts, dtype=np.int64)])
        tris = mesh.tris
        for _ in range(5):  # wholly inside: no triangle meets it, the winding number must say so
            piece = m3.Manifold.cube(list(rng.uniform(0.5, 3.0, 3)), center=True).translate(centre)
            assert collide.pieces_apart([collide.Convex(piece)], verts, mesh) == -math.inf
            assert collide.overlap(piece, part) > 0.0
        assert collide.winding(np.array([100.0, 0.0, 0.0]), tris) == pytest.approx(0.0, abs=1e-9)
        assert collide.winding(np.array(centre), tris) == pytest.approx(1.0, abs=1e-9)


def test_two_convex_unions_are_apart_only_when_the_boolean_agrees():
    rng = np.random.default_rng(7)
    decided = 0
    for i in range(150):
        a = [_random_piece(rng) for _ in range(2)]
        b = [_random_piece(rng).translate(list(rng.uniform(-12.0, 12.0, 3))) for _ in range(2)]
        ua, ub = (m3.Manifold.batch_boolean(x, m3.OpType.Add) for x in (a, b))
        if i % 3 == 0:  # near-touching: b (now its hull, one convex piece) pushed off a by about 1e-5 mm
            ub = _place(ub.hull(), ua, rng, 1e-5)
            b = [ub]
        apart = collide.convex_apart([collide.Convex(p) for p in a], [collide.Convex(p) for p in b])
        if apart:
            decided += 1
            assert collide.overlap(ua, ub) == 0.0
    assert decided >= 20


def test_moved_convex_keeps_its_planes_exact():
    rng = np.random.default_rng(3)
    for _ in range(20):
        piece = collide.Convex(_random_piece(rng))
        shift = rng.uniform(-20.0, 20.0, 3)
        moved, fresh = piece.moved(shift), collide.Convex(piece.solid.translate(list(shift)))
        np.testing.assert_allclose(np.sort(moved.verts, axis=0), np.sort(fresh.verts, axis=0), atol=1e-9)
        assert (moved.verts @ moved.normals.T - moved.offsets).max() <= 1e-9  # the piece lies inside its planes


def _slides(rng, spec):
    """Three random slide footprints on a palm (engine.fingers.Slide, only what palm_plate reads)."""
    out = []
    for k in range(3):
        a = 2 * math.pi * k / 3 + rng.uniform(-0.4, 0.4)
        u, v = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
        c = u * rng.uniform(15.0, 35.0)
        half_l, half_w = spec.slide.length / 2, spec.slide.width / 2
        corners = np.array([c + sl * half_l * u + sw * half_w * v for sl, sw in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        bolts = np.array([c - spec.slide.bolt_pitch / 2 * u, c + spec.slide.bolt_pitch / 2 * u])
        out.append(fingers.Slide(index=k, solid=None, footprint=corners, bolts=bolts, span=(0.0, 1.0)))
    return out


@pytest.mark.parametrize("size", ["6", "8", "12", "16"])
def test_palm_hull_is_the_hull_of_the_drilled_plate(size):
    spec = load_template("palm3", size=size).spec
    rng = np.random.default_rng(int(size))
    cases = [(spec, _slides(rng, spec), rng.uniform(0.0, 2 * math.pi)) for _ in range(4)]
    # adversarial: flange holes on the plate's rim, so a hole cuts the hull (the fallback decides)
    rim = dataclasses.replace(spec, palm=dataclasses.replace(spec.palm, flange_pcd=2 * spec.palm.radius))
    cases += [(rim, _slides(rng, rim), 0.3)]
    for s, slides, phase in cases:
        fast = palm.palm_hull(s, slides=slides, flange_phase=phase)
        slow = palm.palm_plate(s, slides=slides, flange_phase=phase).hull()
        assert fast.volume() == pytest.approx(slow.volume(), rel=1e-9, abs=1e-6)
        np.testing.assert_allclose(np.asarray(fast.bounding_box()), np.asarray(slow.bounding_box()), atol=1e-9)
        assert (fast ^ slow).volume() == pytest.approx(slow.volume(), rel=1e-9)


@pytest.fixture(scope="module")
def family_designs(tmp_path_factory):
    """(designs, meshes by design, settings) of the small family's solve (all designs)."""
    root = tmp_path_factory.mktemp("prefilter")
    proj = project_with(root, write_family(root / "parts"), CONTACTS)
    summary = solve(proj, SolveRequest())
    out = []
    with Project.open(proj, read_only=True) as pr:
        for i in range(1, min(len(summary["designs"]), 10) + 1):
            d = load_design(pr, i)
            out.append((d, {pg.part: pr.mesh(pg.part_id) for pg in d.parts}))
        settings = pr.settings
    return out, settings


def _corridor_by_booleans(spec, tris_local: np.ndarray, tau: float, z_top: float) -> float:
    """engine.fingers._corridor_reach as it was: the posed parts (their triangles welded back
    into a Manifold, one piece per part) intersected with the corridor's box, the largest x of
    the result."""
    from test_clipping import _boolean_reach

    half = spec.beam_width / 2 + spec.clearance
    verts, inverse = np.unique(tris_local.reshape(-1, 3), axis=0, return_inverse=True)
    solids = fingers.to_manifold(verts, inverse.reshape(-1, 3).astype(np.int64)).decompose()
    return max((_boolean_reach(p, tau - half, tau + half, z_top + spec.clearance) for p in solids),
               default=-math.inf)


@pytest.fixture
def slow_collide(monkeypatch):
    """A switch that turns every prefilter off: each overlap is then decided by its boolean, each
    gap by min_gap, each pad depth and riser corridor by its boolean."""
    def off():
        monkeypatch.setattr(collide, "pieces_apart", lambda pieces, verts, tris=None: -math.inf)
        monkeypatch.setattr(collide, "convex_apart", lambda a, b: False)
        monkeypatch.setattr(collide, "gap_bound", lambda piece, mesh, need=-math.inf: -math.inf)
        monkeypatch.setattr(collide, "depth_bound", lambda *a: math.inf)  # every pad depth by its boolean
        monkeypatch.setattr("gripdesign.engine.gripper._probe_depth", lambda centre, normal, reach, part, seen:
                            collide.depth_into(fingers.pad_disc(centre, normal, reach, PAD_PROBE), part, centre, normal))
        monkeypatch.setattr(fingers, "_corridor_reach", _corridor_by_booleans)
        monkeypatch.setattr("gripdesign.engine.gripper.palm_hull",
                            lambda spec, openings=None, slides=None, flange_phase=math.pi / 4:
                            palm.palm_plate(spec, openings, slides, flange_phase).hull())
    return off


FIGURE_TOL = 1e-9  # mm, mm^3, deg, N: how far a reported figure may differ between the two paths


def _nan_equal(a, b):
    """The same nested figures: keys, lengths and non-float values equal, floats both NaN or within
    FIGURE_TOL (absolute, or relative to the larger)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_nan_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_nan_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=FIGURE_TOL, abs_tol=FIGURE_TOL)
    return a == b


@pytest.mark.parametrize("template", ["palm3", "centric3"])
def test_judge_with_the_prefilters_decides_what_the_booleans_decide(family_designs, slow_collide, template):
    designs, settings = family_designs
    fast = []
    for d, meshes in designs:
        series = template_series(settings, template, None, None)
        fast.append((judge(d, meshes, series, settings.grasp.mu, report=False).verdict.as_dict(),
                     build_gripper(d, meshes, series[0], settings.grasp.mu).checks))
    slow_collide()
    built = 0
    for (d, meshes), (verdict, checks) in zip(designs, fast):
        series = template_series(settings, template, None, None)
        assert judge(d, meshes, series, settings.grasp.mu, report=False).verdict.as_dict() == verdict
        slow = build_gripper(d, meshes, series[0], settings.grasp.mu).checks
        assert _nan_equal(slow, checks), d.id  # report=True: every figure the boolean's (FIGURE_TOL)
        built += "open_approach_clear" in slow
    assert template == "centric3" or built >= 3
