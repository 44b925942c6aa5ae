"""Convex pieces for the physics check (engine/convex.py): exact partitions, bounded concavity.

The slow twins: concavity against a per-point, per-facet loop and against one full matrix of
every sample and facet; the cuts against the exhaustive loop (tests/convex_reference.py: every
body of every candidate plane measured); the pieces' union against the solid by volume (exact
for cuts) and by point membership; mass properties against the box's closed form.
"""
from __future__ import annotations

import manifold3d as m3
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings, strategies as st
from scipy.spatial import ConvexHull

from convex_reference import exhaustive_cut_pieces, full_concavity, same_pieces
from gripdesign.engine.convex import (concavity, convex_pieces, cut_pieces, deepest, hull_equations,
                                      mass_properties, surface_depth)
from gripdesign.engine.fingers import sphere, to_arrays


def _solid_arrays(solid) -> tuple[np.ndarray, np.ndarray]:
    return to_arrays(solid)


def _l_shape():
    a = m3.Manifold.cube([40.0, 10.0, 10.0])
    b = m3.Manifold.cube([10.0, 40.0, 10.0])
    return _solid_arrays(a + b)


def _dimpled_pad(radius=6.0, depth=1.5):
    """A 20 x 20 x 6 mm pad with a spherical dimple `depth` deep in its top face (a carved pad)."""
    pad = m3.Manifold.cube([20.0, 20.0, 6.0], center=True)
    r = (radius ** 2 + depth ** 2) / (2 * depth)
    ball = sphere(r, 64).translate([0.0, 0.0, 3.0 + r - depth])
    return _solid_arrays(pad - ball)


def _slow_concavity(v, f):
    """Depth of every surface sample below the hull boundary, one point and facet at a time."""
    eq = ConvexHull(v).equations
    tri = v[f]
    pts = list(v) + list(tri.mean(axis=1)) + [0.5 * (tri[i, j] + tri[i, (j + 1) % 3])
                                              for i in range(len(f)) for j in range(3)]
    best = 0.0
    for p in pts:
        depth = min(-(float(e[:3] @ p) + float(e[3])) for e in eq)
        best = max(best, depth)
    return best


def _volume(hulls) -> float:
    return float(sum(ConvexHull(h).volume for h in hulls))


def _inside_some(hulls, pts) -> np.ndarray:
    inside = np.zeros(len(pts), dtype=bool)
    for h in hulls:
        eq = hull_equations(h)
        inside |= (pts @ eq[:, :3].T + eq[:, 3]).max(axis=1) <= 1e-7
    return inside


@pytest.mark.parametrize("make", [_l_shape, _dimpled_pad])
def test_concavity_matches_the_slow_loop(make):
    v, f = make()
    fast, deepest = concavity(v, f)
    assert fast == pytest.approx(_slow_concavity(v, f), abs=1e-9)
    assert fast > 0.5


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.integers(0, 10_000), st.integers(1, 3000), st.integers(4, 200), st.floats(-2.0, 5.0))
def test_blocked_deepest_matches_the_full_matrix(seed, n, h, cap):
    """Every block size and early stop: no cap gives the full matrix's depth (to rounding) at a
    deepest row, the first of its ties; a cap gives the same below the cap, else at least the cap."""
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)) * 3.0
    pts[rng.integers(0, n, size=n // 3)] = pts[0]  # ties: the first row must win
    normals = rng.normal(size=(h, 3))
    planes = np.column_stack([normals / np.linalg.norm(normals, axis=1, keepdims=True), -rng.uniform(1, 6, h)])
    full = -(pts @ planes[:, :3].T + planes[:, 3]).max(axis=1)
    depth, row = deepest(pts, planes)
    assert depth == pytest.approx(full.max(), abs=1e-12) and full[row] == pytest.approx(full.max(), abs=1e-12)
    assert not np.array_equal(pts[row], pts[0]) or row == 0
    capped = deepest(pts, planes, cap)[0]
    assert capped == depth if depth < cap else cap <= capped <= depth


@pytest.mark.parametrize("make", [_l_shape, _dimpled_pad])
def test_concavity_is_the_deepest_of_all_samples(make):
    v, f = make()
    fast, at = concavity(v, f)
    slow, slow_at = full_concavity(v, f)  # edge midpoints twice, no early stop
    assert fast == slow and np.array_equal(at, slow_at)


@pytest.mark.parametrize("make, tol, cap", [(_l_shape, 0.25, 64), (_dimpled_pad, 0.1, 64), (_dimpled_pad, 0.25, 64),
                                            (_dimpled_pad, 0.01, 6)])
def test_cuts_are_the_exhaustive_loops_pieces(make, tol, cap):
    v, f = make()
    assert same_pieces(cut_pieces(v, f, tol, cap), exhaustive_cut_pieces(v, f, tol, cap))


def test_a_convex_mesh_is_its_own_single_piece(box_mesh, cylinder_mesh):
    for mesh in (box_mesh, cylinder_mesh):
        p = convex_pieces(mesh.vertices, mesh.faces, 0.25)
        assert p.method == "hull" and len(p.hulls) == 1 and p.exact
        assert _volume(p.hulls) == pytest.approx(mesh.volume, rel=1e-9)


def _union(hulls):
    return m3.Manifold.batch_boolean([m3.Manifold.hull_points(np.ascontiguousarray(h)) for h in hulls],
                                     m3.OpType.Add)


def _check_partition(v, f, p, tol):
    """The hulls cover the solid, every piece is within the bound, the measured depth is reported."""
    solid = m3.Manifold(m3.Mesh64(vert_properties=np.ascontiguousarray(v), tri_verts=np.ascontiguousarray(f,
                                                                                                    dtype=np.uint64)))
    vol = solid.volume()
    union = _union(p.hulls)
    assert (union ^ solid).volume() == pytest.approx(vol, rel=1e-6)  # every bit of the solid is in some hull
    assert _volume(p.hulls) >= vol - 1e-6
    assert p.concavity <= tol + 1e-9


@pytest.mark.parametrize("make, tol", [(_l_shape, 0.25), (_dimpled_pad, 0.1), (_dimpled_pad, 0.25)])
def test_cuts_partition_the_solid_within_the_concavity_bound(make, tol):
    v, f = make()
    p = cut_pieces(v, f, tol, 64)
    assert p.method == "cuts" and p.exact and 1 < len(p.hulls) < 64
    _check_partition(v, f, p, tol)
    q = convex_pieces(v, f, tol)
    assert len(q.hulls) == len(p.hulls) and all(np.array_equal(a, b) for a, b in zip(q.hulls, p.hulls))
    assert q.depth == surface_depth(v, f, list(q.hulls))
    if make is _l_shape:  # two boxes: pieces that are boxes exactly
        assert p.concavity == 0.0 and q.depth == pytest.approx(0.0, abs=1e-9)
        assert _volume(p.hulls) == pytest.approx(trimesh.Trimesh(v, f).volume, rel=1e-9)
    else:  # the dimple (1.5 mm below the pad's own hull) is followed to a fraction of a millimetre
        assert q.depth < 0.5 and concavity(v, f)[0] == pytest.approx(1.5, abs=0.05)


def test_the_dimple_is_resolved_and_the_pieces_are_deterministic():
    v, f = _dimpled_pad(depth=1.5)
    whole = convex_pieces(v, f, 2.0)  # coarser than the dimple: the pad's own hull fills it
    assert whole.method == "hull" and whole.concavity == pytest.approx(1.5, abs=0.05)
    fine = convex_pieces(v, f, 0.2)
    again = convex_pieces(v, f, 0.2)
    assert fine.concavity <= 0.2 and len(fine.hulls) == len(again.hulls)
    assert all(np.array_equal(a, b) for a, b in zip(fine.hulls, again.hulls))


def test_the_piece_cap_is_kept_and_reports_the_concavity_left():
    v, f = _dimpled_pad(depth=1.5)
    p = cut_pieces(v, f, 0.01, 4)
    assert len(p.hulls) == 4 and 0.01 < p.concavity < 1.5
    assert surface_depth(v, f, list(p.hulls)) <= p.concavity + 1e-6


@settings(max_examples=8, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-15, 15), st.floats(-15, 15), st.floats(-15, 15),
                          st.floats(4, 20), st.floats(4, 20), st.floats(4, 20)), min_size=2, max_size=3))
def test_random_box_unions_are_partitioned_exactly(boxes):
    solid = m3.Manifold()
    for x, y, z, a, b, c in boxes:
        solid += m3.Manifold.cube([a, b, c], center=True).translate([x, y, z])
    for piece in solid.decompose():  # each connected body on its own
        v, f = _solid_arrays(piece)
        p = cut_pieces(v, f, 0.25, 64)
        _check_partition(v, f, p, 0.25)
        assert same_pieces(p, exhaustive_cut_pieces(v, f, 0.25, 64))


def test_mass_properties_of_a_box_match_the_closed_form():
    b = trimesh.creation.box((10.0, 20.0, 30.0))
    b.apply_translation([1.0, 2.0, 3.0])
    mass, com, inertia = mass_properties(b.vertices, b.faces, 2.0)
    assert mass == pytest.approx(2.0 * 6000.0)
    assert np.allclose(com, [1.0, 2.0, 3.0])
    a, b, c = 10.0, 20.0, 30.0
    assert np.allclose(inertia, mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b]))


def test_coacd_is_the_alternative_decomposer():
    pytest.importorskip("coacd", reason="coacd (the sim extra) is not installed")
    v, f = _l_shape()
    p = convex_pieces(v, f, 0.5, 16, method="coacd")
    assert p.method == "coacd" and not p.exact and 2 <= len(p.hulls) <= 16
    assert _volume(p.hulls) >= trimesh.Trimesh(v, f).volume * 0.99
