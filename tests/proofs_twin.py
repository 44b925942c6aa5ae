"""The numpy twins of engine/_proofs.c: engine.collide.separation and mesh_separation as they
were written before they were compiled (whole-array numpy, the same tests in the same order),
with the compiled one's last resort for a triangle no plane separates (Frank-Wolfe's
directions), and gap_bound. tests/test_proofs.py compares the compiled proofs with these."""
from __future__ import annotations

import math

import numpy as np

from gripdesign.engine import collide
from gripdesign.engine.collide import SEPARATED
from gripdesign.engine.vectors import cross

ROUNDING = 1e-9  # mm, as engine/_proofs.c
FW_PROOF = 32  # Frank-Wolfe steps for a triangle no plane separates, as engine/_proofs.c


def frank_wolfe(tri: np.ndarray, verts: np.ndarray, need: float, iterations: int) -> float:
    """The best lower bound of the distance from the triangle (3,3) to the hull of verts (V,3)
    over Frank-Wolfe's iterates on the difference triangle - piece (engine/_proofs.c's
    fw_tri, one triangle, plain numpy): for each iterate x, min over the difference of
    (x / |x|) . z; stops once it reaches need."""
    x = tri.mean(axis=0) - verts.mean(axis=0)
    best = -math.inf
    for _ in range(iterations):
        norm = math.sqrt(float(x @ x))
        if not norm > 0.0:
            break
        a, b = verts[np.argmax(verts @ x)], tri[np.argmin(tri @ x)]
        best = max(best, (float(b @ x) - float(a @ x)) / norm)
        if best - ROUNDING >= need:
            break
        d = x - (b - a)
        dd = float(d @ d)
        if not dd > 0.0:
            break
        x = x - min(max(float(x @ d) / dd, 0.0), 1.0) * d
    return best


def gap_bound(piece, mesh, need: float, iterations: int) -> float:  # -inf: need not shown
    """engine/_proofs.c's gap_bound: min over the triangles of the larger of their box distance
    and frank_wolfe's bound (where the box does not already show `need`), less ROUNDING."""
    lo, hi = piece.verts.min(axis=0), piece.verts.max(axis=0)
    box = np.linalg.norm(np.maximum(0.0, np.maximum(mesh.lo - hi, lo - mesh.hi)), axis=1)
    out = math.inf
    for t, b in zip(mesh.tris, box):
        b = float(b)
        if b - ROUNDING < need:
            b = max(b, frank_wolfe(t, piece.verts, need, iterations))
        out = min(out, b - ROUNDING)
        if out < need:
            return -math.inf
    return out


def mesh_separation(piece, mesh) -> float:
    """engine.collide.mesh_separation in numpy (its docstring there), with the compiled one's
    Frank-Wolfe last resort for a triangle no plane separates."""
    lo, hi = piece.verts.min(axis=0), piece.verts.max(axis=0)
    tris = mesh.tris
    box = np.linalg.norm(np.maximum(0.0, np.maximum(mesh.lo - hi, lo - mesh.hi)), axis=1)  # (T,)
    near = np.flatnonzero(box <= SEPARATED)
    bound = float(box[box > SEPARATED].min(initial=math.inf))
    if near.size:
        t = tris[near]
        proj = (t.reshape(-1, 3) @ piece.normals.T - piece.offsets).reshape(len(t), 3, -1)  # (t,3,F)
        by_piece = proj.min(axis=1).max(axis=1)  # (t,)
        rest = by_piece <= SEPARATED
        if rest.any():
            r = t[rest]
            n = cross(r[:, 1] - r[:, 0], r[:, 2] - r[:, 0])
            norm = np.linalg.norm(n, axis=1)
            if (norm <= 1e-12).any():
                return -math.inf
            n /= norm[:, None]
            own = np.einsum("tc,tc->t", n, r[:, 0])
            reach = piece.verts @ n.T - own  # (V,t): signed height of each piece vertex over the triangle
            gap = np.maximum(-reach.max(axis=0), reach.min(axis=0))  # all behind, or all in front
            for j in np.flatnonzero(gap <= SEPARATED):  # no plane separates: Frank-Wolfe's directions
                gap[j] = frank_wolfe(r[j], piece.verts, SEPARATED + ROUNDING, FW_PROOF) - ROUNDING
            if (gap <= SEPARATED).any():
                return -math.inf
            by_piece[rest] = gap
        bound = min(bound, float(by_piece.min()))
    inside_box = ((piece.verts >= mesh.box_lo) & (piece.verts <= mesh.box_hi)).all(axis=1)
    if inside_box.all() and abs(collide.winding(piece.verts[0], tris)) >= 0.5:
        return -math.inf
    return bound


def separation(piece, verts: np.ndarray) -> float:
    """mm: the largest clearance by which one face plane of the convex piece has every point of
    `verts` (V,3) beyond it, a lower bound of the distance from the piece to any solid inside
    the hull of verts when positive (<= 0 proves nothing)."""
    if not len(verts) or not len(piece.offsets):
        return -math.inf
    return float(((verts @ piece.normals.T) - piece.offsets).min(axis=0).max())
