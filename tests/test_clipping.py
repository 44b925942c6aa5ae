"""engine.clipping against its slow, obviously-right twins.

- slab_reach (compiled, engine/_clip.c) against slab_reach_numpy bit for bit, on the meshes
  and slabs below and on random triangle soups with bounds on their vertices.
- slab_reach (the riser corridor's reach, on the part's triangles) against the boolean it
  replaces: manifold3d's part ^ box and the largest x of the result, on convex and concave
  parts, the demo's meshes and the 45 mm family, in random poses, with slabs through
  vertices, tangent to the part, and missing it.
- clip against a linear program per triangle (scipy.optimize.linprog: the largest x over
  the triangle's barycentric coordinates inside the half-spaces), on random and
  degenerate triangles (sliver, zero-area, vertices on the bounds).
"""
from __future__ import annotations

import math
from pathlib import Path

import manifold3d as m3
import numpy as np
import pytest
from scipy.optimize import linprog

from small_family import write_family
from gripdesign.engine import _clip, clipping, fingers
from gripdesign.engine.mesh import load_part
from gripdesign.workflows.demo import PAPER_PARTS, example_file

REACH_TOL = 1e-6  # mm: the boolean's vertices against the clipped triangles' (manifold3d's rounding)
GROW = 1e-9  # mm: a slab whose bounds lie on the part's faces, grown by this for its boolean twin


def _boolean_reach(solid, y_lo: float, y_hi: float, z_hi: float) -> float:
    """The twin: the largest x of solid ^ (a box spanning the solid in x and below in z, y_lo..y_hi,
    up to z_hi), -inf when empty (what engine.fingers did before engine.clipping)."""
    lo, hi = np.asarray(solid.bounding_box()).reshape(2, 3)
    size = [hi[0] - lo[0] + 2.0, y_hi - y_lo, z_hi - lo[2] + 2.0]
    if min(size) <= 0.0:
        return -math.inf
    box = m3.Manifold.cube(size).translate([lo[0] - 1.0, y_lo, lo[2] - 2.0])
    cut = solid ^ box
    if cut.is_empty():
        return -math.inf
    return float(np.asarray(cut.bounding_box()).reshape(2, 3)[1, 0])


def _triangles(solid) -> np.ndarray:
    verts, faces = fingers.to_arrays(solid)
    return verts[faces]


def _concave():
    return m3.Manifold.cube([30.0, 30.0, 30.0], center=True) - m3.Manifold.cube([20.0, 40.0, 20.0]).translate(
        [-10.0, -20.0, 0.0])


@pytest.fixture(scope="module")
def solids(tmp_path_factory) -> dict:
    """Named Manifolds: primitives, a concave cube, the demo's parts and the 45 mm family."""
    out = {"sphere": fingers.sphere(15.0, 32), "concave": _concave(),
           "cylinder": fingers.cylinder(30.0, 10.0, 24).translate([0.0, 0.0, -15.0]),
           "box": m3.Manifold.cube([20.0, 10.0, 5.0], center=True)}
    files = [example_file(n) for n in PAPER_PARTS] + write_family(tmp_path_factory.mktemp("family"))
    for f in files:
        mesh = load_part(f)
        out[Path(f).stem] = fingers.to_manifold(np.asarray(mesh.vertices, float), np.asarray(mesh.faces), Path(f).stem)
    return out


def _random_pose(solid, rng):
    return solid.rotate(list(rng.uniform(-180.0, 180.0, 3))).translate(list(rng.uniform(-20.0, 20.0, 3)))


def test_slab_reach_equals_the_boolean_on_random_poses_and_slabs(solids):
    rng = np.random.default_rng(5)
    met = missed = 0
    for name, solid in solids.items():
        for _ in range(12):
            posed = _random_pose(solid, rng)
            lo, hi = np.asarray(posed.bounding_box()).reshape(2, 3)
            tau = rng.uniform(lo[1] - 3.0, hi[1] + 3.0)
            half = rng.uniform(0.5, 8.0)
            z_hi = rng.uniform(lo[2] - 2.0, hi[2] + 2.0)
            want = _boolean_reach(posed, tau - half, tau + half, z_hi)
            got = clipping.slab_reach(_triangles(posed), tau - half, tau + half, z_hi)
            if math.isinf(want):
                missed += 1
                assert got == -math.inf or got <= lo[0] + REACH_TOL, (name, got)  # at most a touching rim
            else:
                met += 1
                assert got == pytest.approx(want, abs=REACH_TOL), name
    assert met > 60 and missed > 5  # both cases exercised


def test_slab_reach_on_slabs_through_vertices_and_tangent_planes(solids):
    """Adversarial slabs: bounds exactly at vertex coordinates (the box's faces, the slotted
    cube's slot floor, the cylinder's bottom face): the closed slab counts what it touches."""
    for name in ("box", "concave", "cylinder"):
        solid = solids[name]
        verts, _ = fingers.to_arrays(solid)
        tris = _triangles(solid)
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        for y_lo, y_hi, z_hi in [(lo[1], hi[1], hi[2]), (lo[1], lo[1] + 1.0, 0.0), (hi[1] - 1.0, hi[1], lo[2] + 0.5),
                                 (verts[3, 1], verts[3, 1] + 2.0, verts[3, 2]), (-2.0, 2.0, 0.0)]:
            # the slab's bounds lie on the part's faces, where the boolean of coincident faces
            # is degenerate: the twin is the boolean of the slab grown by GROW (a real volume)
            want = _boolean_reach(solid, y_lo - GROW, y_hi + GROW, z_hi + GROW)
            assert clipping.slab_reach(tris, y_lo, y_hi, z_hi) == pytest.approx(want, abs=REACH_TOL), name
        # a slab entirely beside the part, and one that ends just below its underside
        assert clipping.slab_reach(tris, hi[1] + 1.0, hi[1] + 2.0, hi[2]) == -math.inf
        assert clipping.slab_reach(tris, lo[1], hi[1], lo[2] - 1e-3) == -math.inf
        # touching: the slab's top on the part's underside counts (closed slab)
        assert clipping.slab_reach(tris, lo[1], hi[1], lo[2]) == pytest.approx(hi[0], abs=1e-12)
    # the concave cube's slot: a slab inside the slot above its floor reaches only the slot's walls
    tris = _triangles(solids["concave"])
    assert clipping.slab_reach(tris, -5.0, 5.0, 10.0) == pytest.approx(15.0, abs=1e-12)
    assert clipping.slab_reach(tris, -5.0, 5.0, -1.0) == pytest.approx(15.0, abs=1e-12)


def test_slab_reach_moves_with_the_part(solids):
    """Translating the part by s moves the reach by s_x (slab moved with it in y, z)."""
    rng = np.random.default_rng(8)
    tris = _triangles(solids["sphere"])
    for _ in range(20):
        s = rng.uniform(-30.0, 30.0, 3)
        a = clipping.slab_reach(tris, -2.0, 3.0, 4.0)
        b = clipping.slab_reach(tris + s, -2.0 + s[1], 3.0 + s[1], 4.0 + s[2])
        assert b == pytest.approx(a + s[0], abs=1e-9)


def _lp_reach(tri: np.ndarray, bounds: list) -> float:
    """max x over the triangle tri (3,3) inside sign * p[axis] <= bound for each bound, by
    an LP over its barycentric coordinates; -inf when infeasible."""
    a_ub = np.array([sign * tri[:, axis] for axis, sign, _ in bounds])
    b_ub = np.array([b for _, _, b in bounds])
    res = linprog(-tri[:, 0], A_ub=a_ub, b_ub=b_ub, A_eq=np.ones((1, 3)), b_eq=[1.0], bounds=[(0, None)] * 3,
                  method="highs")
    return -res.fun if res.status == 0 else -math.inf


def _random_triangles(rng, n: int) -> np.ndarray:
    tris = rng.uniform(-5.0, 5.0, (n, 3, 3))
    tris[: n // 8, 2] = tris[: n // 8, 1] + 1e-9 * rng.normal(size=(n // 8, 3))  # slivers
    tris[n // 8: n // 4, 2] = tris[n // 8: n // 4, 0]  # zero area
    tris[n // 4: n // 3, :, 1] = np.round(tris[n // 4: n // 3, :, 1])  # vertices on integer bounds
    return tris


def test_clip_equals_a_linear_program_per_triangle():
    rng = np.random.default_rng(21)
    tris = _random_triangles(rng, 400)
    for _ in range(6):
        bounds = [(1, 1.0, float(rng.integers(-2, 3))), (1, -1.0, float(rng.integers(-2, 3))),
                  (2, 1.0, float(rng.uniform(-3.0, 3.0))), (0, -1.0, float(rng.uniform(-6.0, 2.0)))]
        poly, count = tris.copy(), np.full(len(tris), 3)
        for axis, sign, bound in bounds:
            poly, count = clipping.clip(poly, count, axis, sign, bound)
        valid = np.arange(poly.shape[1])[None, :] < count[:, None]
        for i, tri in enumerate(tris):
            want = _lp_reach(tri, bounds)
            if count[i] == 0:
                assert want == -math.inf or all(  # empty only where the region barely touches the triangle
                    abs(sign * tri[:, axis].min() - b) < 1e-9 for axis, sign, b in bounds
                    if sign * tri[:, axis].min() > b - 1e-9), i
                continue
            pts = poly[i][valid[i]]
            for axis, sign, bound in bounds:  # every vertex inside every half-space
                assert (sign * pts[:, axis] <= bound + 1e-9).all()
            assert pts[:, 0].max() == pytest.approx(want, abs=1e-7), i


def test_clip_keeps_polygons_wholly_inside_and_empties_those_outside():
    tri = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    poly, count = clipping.clip(tri, np.array([3]), 0, 1.0, 2.0)
    assert count.tolist() == [3] and np.array_equal(poly, tri)
    poly, count = clipping.clip(tri, np.array([3]), 0, -1.0, -2.0)  # x >= 2: nothing
    assert count.tolist() == [0]
    poly, count = clipping.clip(tri, np.array([3]), 0, 1.0, 0.5)  # x <= 0.5: a quadrilateral
    assert count.tolist() == [4]
    assert poly[0, :4, 0].max() == 0.5


def test_compiled_slab_reach_equals_numpy_bit_for_bit(solids):
    rng = np.random.default_rng(34)
    cases = []
    for solid in solids.values():
        for _ in range(6):
            tris = _triangles(_random_pose(solid, rng))
            lo, hi = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
            tau, half = rng.uniform(lo[1] - 2.0, hi[1] + 2.0), rng.uniform(0.0, 8.0)
            cases.append((tris, tau - half, tau + half, rng.uniform(lo[2] - 1.0, hi[2] + 1.0)))
            v = tris[rng.integers(len(tris)), rng.integers(3)]  # bounds through a vertex
            cases.append((tris, v[1], v[1] + half, v[2]))
            cases.append((tris, v[1] - half, v[1], v[2]))
    soup = _random_triangles(rng, 300)
    for y in (-2.0, 0.0, 1.0):
        cases.append((soup, y, y, 0.5))  # a slab of zero width
        cases.append((soup, y, y + 1.0, float(np.round(soup[0, 0, 2]))))
    cases.append((soup[:0], 0.0, 1.0, 1.0))  # no triangles
    met = 0
    for tris, y_lo, y_hi, z_hi in cases:
        got, want = clipping.slab_reach(tris, y_lo, y_hi, z_hi), clipping.slab_reach_numpy(tris, y_lo, y_hi, z_hi)
        assert got == want or (math.isinf(got) and math.isinf(want) and got < 0 and want < 0)
        met += got > -math.inf
    assert met > len(cases) // 2


def test_compiled_slab_reach_refuses_other_arrays():
    with pytest.raises(ValueError, match="float64"):
        _clip.slab_reach(np.zeros((2, 3, 2)), 0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="float64"):
        _clip.slab_reach(np.zeros((2, 3, 3), dtype=np.float32), 0.0, 1.0, 1.0)


def test_halfspace_reach_equals_a_linear_program_per_triangle():
    """The compiled clip with general planes (the probe's prism) against an LP per triangle."""
    rng = np.random.default_rng(55)
    tris = _random_triangles(rng, 200)
    for _ in range(8):
        n = rng.normal(size=(int(rng.integers(1, 12)), 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        planes = np.column_stack([n, rng.uniform(-1.0, 4.0, len(n))])
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        want = -math.inf
        for tri in tris:
            res = linprog(-(tri @ u), A_ub=n @ tri.T, b_ub=planes[:, 3], A_eq=np.ones((1, 3)), b_eq=[1.0],
                          bounds=[(0, None)] * 3, method="highs")
            if res.status == 0:
                want = max(want, -res.fun)
        got = clipping.halfspace_reach(tris, planes, u)
        assert got == pytest.approx(want, abs=1e-7) or (got == want == -math.inf)
    with pytest.raises(ValueError, match="planes"):
        clipping.halfspace_reach(tris, np.zeros((65, 4)), np.array([1.0, 0.0, 0.0]))


def test_probe_depth_equals_the_probe_boolean(solids):
    """probe_depth (the pad-thickness probe on the part's triangles) against collide.depth_into
    on the probe disc itself, for parts that stay below the probe's far end."""
    from gripdesign.engine import collide

    rng = np.random.default_rng(61)
    met = 0
    for name in ("sphere", "concave", "cylinder", "banana", "phone_handset", "bottle"):
        solid = solids[name]
        tris = _triangles(solid)
        verts = tris.reshape(-1, 3)
        for _ in range(10):
            n = rng.normal(size=3)
            n /= np.linalg.norm(n)
            surface = verts[rng.integers(len(verts))]
            centre = surface + rng.uniform(-3.0, 1.0) * n + rng.normal(0.0, 1.0, 3)
            radius, length = rng.uniform(2.0, 9.0), 400.0
            if ((verts - centre) @ n).max() >= length:
                continue
            want = collide.depth_into(fingers.pad_disc(centre, n, radius, length), solid, centre, n)
            got = clipping.probe_depth(tris, centre, n, radius, length, fingers.SEGMENTS)
            assert got == pytest.approx(want, abs=REACH_TOL), name
            met += want > 0.0
    assert met >= 20


def test_probe_depth_past_the_probe_end_equals_the_boolean(solids):
    """engine.gripper._probe_depth for parts whose hull reaches past the probe's far end (short
    probes into the parts, and probes whose far end lies inside a part) against
    collide.depth_into's boolean on the probe disc."""
    from gripdesign.engine import collide
    from gripdesign.engine.gripper import PAD_PROBE, _probe_depth

    rng = np.random.default_rng(67)
    far_inside = far_outside = 0
    for name in ("sphere", "concave", "cylinder", "banana", "bottle"):
        solid = solids[name]
        tris = _triangles(solid)
        verts = tris.reshape(-1, 3)
        centroid = verts.mean(axis=0)
        for i in range(8):
            n = rng.normal(size=3)
            n /= np.linalg.norm(n)
            # start the probe PAD_PROBE before a point inside (its far end inside the part) or
            # just outside a surface point pointing in (its far end through the part or past it)
            if i % 2 == 0:
                centre = centroid + rng.normal(0.0, 1.0, 3) - PAD_PROBE * n
            else:
                centre = verts[rng.integers(len(verts))] - rng.uniform(0.0, 2.0) * n
            radius = rng.uniform(1.0, 4.0)
            if ((verts - centre) @ n).max() < PAD_PROBE:
                continue
            want = collide.depth_into(fingers.pad_disc(centre, n, radius, PAD_PROBE), solid, centre, n)
            got = _probe_depth(centre, n, radius, solid, (verts, collide.Triangles(tris)))
            assert got == pytest.approx(want, abs=REACH_TOL), name
            inside = abs(collide.winding(centre + PAD_PROBE * n, tris)) >= 0.5
            far_inside += inside
            far_outside += not inside
    assert far_inside >= 5 and far_outside >= 5, (far_inside, far_outside)  # both ways past the end
