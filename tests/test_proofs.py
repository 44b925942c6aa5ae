"""The compiled separating-plane proofs (engine/_proofs.c, through engine.collide.separation and
mesh_separation) against their numpy twins (tests/proofs_twin.py), on random convex pieces
and their sweeps against convex and concave parts at gaps from 5 mm down to touching,
pushed in and wholly inside, and against triangle soups with degenerate triangles: the same
decision (proven apart or not) wherever the numpy bound is not within rounding of the
threshold, and the same bound to ROUND_TOL. The proofs' soundness against manifold3d's
booleans is tests/test_collide_prefilter.py's.
"""
from __future__ import annotations

import math

import manifold3d as m3
import numpy as np
import pytest

import proofs_twin
from test_collide_prefilter import _concave_part, _random_piece
from gripdesign.engine import collide, fingers

ROUND_TOL = 1e-9  # mm: dot products summed in another order (BLAS) differ in their last bits


def _mesh(solid) -> collide.Triangles:
    verts, faces = fingers.to_arrays(solid)
    return collide.Triangles(verts[faces])


def _same(fast: float, slow: float) -> None:
    """The same bound to ROUND_TOL, and the same decision unless slow is that close to the threshold."""
    if abs(slow - collide.SEPARATED) > ROUND_TOL:
        assert (fast > collide.SEPARATED) == (slow > collide.SEPARATED), (fast, slow)
    if math.isfinite(fast) and math.isfinite(slow):
        assert fast == pytest.approx(slow, abs=ROUND_TOL, rel=1e-12)
    elif abs(slow - collide.SEPARATED) > ROUND_TOL:
        assert fast == slow


@pytest.mark.parametrize("name", ["sphere", "concave", "cylinder"])
def test_compiled_proofs_equal_numpy_on_pieces_and_sweeps(name):
    part = {"sphere": fingers.sphere(15.0, 32), "concave": _concave_part(),
            "cylinder": fingers.cylinder(30.0, 10.0, 24).translate([0.0, 0.0, -15.0])}[name]
    mesh, verts = _mesh(part), collide.vertices(part)
    rng = np.random.default_rng(17)
    outcomes = {True: 0, False: 0}
    for i in range(160):
        piece = _random_piece(rng)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        shift = [5.0, 1.0, 1e-3, 1e-6, 0.0, -0.5, -40.0][i % 7] + 18.0 * (i % 2)  # far, near, touching, inside
        piece = collide.Convex(piece.translate(list(shift * u)))
        for p in (piece, collide.Swept(piece, np.zeros(3), rng.uniform(-6.0, 6.0, 3))):
            _same(collide.separation(p, verts), proofs_twin.separation(p, verts))
            fast, slow = collide.mesh_separation(p, mesh), proofs_twin.mesh_separation(p, mesh)
            _same(fast, slow)
            outcomes[fast > collide.SEPARATED] += 1
            for need in (0.0, 1.0, 3.0):
                fast = collide.gap_bound(p, mesh, need)
                slow = proofs_twin.gap_bound(p, mesh, need, collide.GAP_ITERATIONS)
                assert (fast >= need) == (slow >= need) or abs(slow - need) <= ROUND_TOL
                assert fast == -math.inf or fast >= need
                if fast >= need and slow >= need:
                    assert fast == pytest.approx(slow, abs=ROUND_TOL)
            fast, slow = collide.gap_bound(p, mesh), proofs_twin.gap_bound(p, mesh, -math.inf, collide.GAP_ITERATIONS)
            assert fast == pytest.approx(slow, abs=ROUND_TOL)  # the full bound
    assert min(outcomes.values()) >= 20, outcomes  # both outcomes exercised


def test_compiled_proofs_equal_numpy_on_triangle_soups_with_degenerate_triangles():
    rng = np.random.default_rng(29)
    for i in range(200):
        tris = rng.uniform(-10.0, 10.0, (40, 3, 3))
        if i % 4 == 0:
            tris[:5, 2] = tris[:5, 1]  # zero area: never proven apart by its own plane
        if i % 4 == 1:
            tris[5:9, 2] = tris[5:9, 1] + 1e-13
        mesh = collide.Triangles(tris)
        piece = collide.Convex(_random_piece(rng).translate(list(rng.uniform(-15.0, 15.0, 3))))
        _same(collide.mesh_separation(piece, mesh), proofs_twin.mesh_separation(piece, mesh))
        _same(collide.separation(piece, tris.reshape(-1, 3)), proofs_twin.separation(piece, tris.reshape(-1, 3)))


def test_compiled_proofs_on_empty_inputs_and_bad_arrays():
    piece = collide.Convex(m3.Manifold.cube([1.0, 1.0, 1.0]))
    assert collide.separation(piece, np.zeros((0, 3))) == -math.inf
    assert collide.mesh_separation(piece, collide.Triangles(np.zeros((0, 3, 3)), box=(np.zeros(3), np.zeros(3)))) \
        == math.inf  # nothing to be near: no triangle, and its vertices outside the (empty) box
    from gripdesign.engine import _proofs

    with pytest.raises(ValueError, match="float64"):
        _proofs.separation(np.zeros((2, 2)), piece.normals, piece.offsets)
    with pytest.raises(ValueError, match="offset per normal"):
        _proofs.separation(piece.verts, piece.normals, piece.offsets[:-1])


@pytest.mark.parametrize("name", ["sphere", "concave"])
def test_gap_bound_never_exceeds_min_gap_and_shows_clear_gaps(name):
    """The soundness twin: gap_bound against manifold3d's min_gap for pieces outside the part at
    gaps from 4 mm down to touching; it must never exceed it, and with a need of half the
    gap it must show most of them (else the solve would fall back to min_gap every time)."""
    part = {"sphere": fingers.sphere(15.0, 32), "concave": _concave_part()}[name]
    mesh = _mesh(part)
    rng = np.random.default_rng(41)
    shown = tried = 0
    for i in range(80):
        piece = _random_piece(rng)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        moved = piece.translate(list(rng.uniform(18.0, 40.0) * u))
        exact = moved.min_gap(part, 10.0)
        if not 0.0 < exact < 10.0:
            continue
        c = collide.Convex(moved)
        assert collide.gap_bound(c, mesh) <= exact + 1e-6
        half = collide.gap_bound(c, mesh, need=0.5 * exact)
        assert half == -math.inf or 0.5 * exact <= half <= exact + 1e-6
        tried += 1
        shown += half >= 0.5 * exact
    assert tried >= 30 and shown >= 0.8 * tried, (shown, tried)
