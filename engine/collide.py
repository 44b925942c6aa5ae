"""Collision checks of a gripper against the parts it holds (DESIGN.md "Gripper model").

All checks are exact manifold3d booleans and volumes (mm^3) plus manifold3d's
min_gap distances (mm), on solids in the gripper frame:

- closed pose: each finger's body (everything but its pad) meets no part
  (intersection volume <= tol); the pads may touch (their overlap is reported);
- pads on contacts: each part's posed contact point lies on its finger's pad
  face: in-plane offset from the pad centre <= pad radius - contact_tol, offset
  along the normal within +-contact_tol;
- approach: with each finger backed off by the stroke along its opening
  direction, the volume it sweeps while the part comes in along -z (the
  gripper moving +z) meets no part. A part P moving from P + t ez (t -> inf)
  to P hits finger F iff P meets F - t ez for some t >= 0, so each convex
  piece c of the finger is swept as hull(c, c - L ez) (exact for convex
  pieces; the union over pieces covers the finger, holes ignored, so the test
  is conservative);
- fingers apart: no two fingers overlap, closed or open.
"""
from __future__ import annotations

import itertools

import numpy as np

from gripdesign.engine.fingers import Finger, manifold_module

VOLUME_TOL = 1e-2  # mm^3: intersection volumes below this count as touching, not colliding
GAP_SEARCH = 10.0  # mm: min_gap searches this far; larger gaps are reported as this value


def overlap(a, b) -> float:
    """Intersection volume (mm^3) of two Manifolds."""
    return float((a ^ b).volume())


def gap(a, b) -> float:
    """Smallest distance (mm) between two Manifolds, capped at GAP_SEARCH; 0 when they overlap."""
    return float(a.min_gap(b, GAP_SEARCH))


def opened(solid, opening: np.ndarray, stroke: float):
    """The solid moved by `stroke` mm along the unit opening direction (3,)."""
    return solid.translate([float(v) for v in stroke * np.asarray(opening)])


def swept(pieces, opening: np.ndarray, stroke: float, depth: float):
    """Union of hull(c, c - depth ez) over the convex pieces, each opened by the stroke."""
    m3 = manifold_module()
    hulls = []
    for piece in pieces:
        c = opened(piece, opening, stroke)
        hulls.append(m3.Manifold.batch_hull([c, c.translate([0.0, 0.0, -float(depth)])]))
    return m3.Manifold.batch_boolean(hulls, m3.OpType.Add)


def check_closed(fingers: list[Finger], parts: list, tol: float = VOLUME_TOL) -> dict:
    """Closed pose: body overlaps must vanish. Returns {ok, worst_body_overlap_mm3,
    body_overlap_mm3 (m,3), pad_overlap_mm3 (m,3), body_gap_mm (m,3)} as lists."""
    body = np.array([[overlap(f.body, p) for f in fingers] for p in parts])
    pad = np.array([[overlap(f.pad, p) for f in fingers] for p in parts])
    gaps = np.array([[gap(f.body, p) for f in fingers] for p in parts])
    return {"ok": bool((body <= tol).all()), "tolerance_mm3": tol,
            "worst_body_overlap_mm3": float(body.max()), "body_overlap_mm3": body.tolist(),
            "pad_overlap_mm3": pad.tolist(), "body_gap_mm": gaps.tolist()}


def check_pads(fingers: list[Finger], points: np.ndarray, pad_radius: float, contact_tol: float) -> dict:
    """Each posed contact points (m,3,3) (gripper frame, mm) on its finger's pad face."""
    centres = np.stack([f.centre for f in fingers])
    normals = np.stack([f.normal for f in fingers])
    delta = points - centres[None]
    normal_off = np.einsum("pkc,kc->pk", delta, normals)
    in_plane = np.linalg.norm(delta - normal_off[..., None] * normals[None], axis=2)
    ok = (in_plane <= pad_radius - contact_tol) & (np.abs(normal_off) <= contact_tol)
    return {"ok": bool(ok.all()), "contact_tol_mm": contact_tol, "in_plane_offset_mm": in_plane.tolist(),
            "normal_offset_mm": normal_off.tolist(), "worst_in_plane_mm": float(in_plane.max()),
            "worst_normal_mm": float(np.abs(normal_off).max())}


def check_approach(fingers: list[Finger], parts: list, stroke: float, tol: float = VOLUME_TOL,
                   extra: list | None = None) -> dict:
    """Open fingers (backed off by the stroke) and the fixed `extra` solids (a palm) clear
    every part along the approach. Returns {ok, overlap_mm3 (m,3), gap_mm (m,3), ...}."""
    tops = [np.asarray(p.bounding_box()).reshape(2, 3)[1, 2] for p in parts]
    depth = max(tops + [0.0]) + 10.0
    sweeps = [swept(f.pieces, f.opening, stroke, depth) for f in fingers]
    vol = np.array([[overlap(s, p) for s in sweeps] for p in parts])
    gaps = np.array([[gap(s, p) for s in sweeps] for p in parts])
    fixed = [overlap(e, p) for e in (extra or []) for p in parts]
    ok = bool((vol <= tol).all() and all(v <= tol for v in fixed))
    return {"ok": ok, "stroke_mm": stroke, "tolerance_mm3": tol, "overlap_mm3": vol.tolist(),
            "gap_mm": gaps.tolist(), "worst_overlap_mm3": float(max(vol.max(), max(fixed, default=0.0))),
            "min_gap_mm": float(gaps.min())}


def check_apart(fingers: list[Finger], stroke: float, tol: float = VOLUME_TOL, closed_shift: float = 0.0) -> dict:
    """No two fingers overlap at the closed pose (each moved by closed_shift mm along its
    opening direction: negative = further closed) or at the open pose (backed off by the stroke)."""
    rows = []
    for i, j in itertools.combinations(range(len(fingers)), 2):
        a = opened(fingers[i].solid, fingers[i].opening, closed_shift)
        b = opened(fingers[j].solid, fingers[j].opening, closed_shift)
        ao = opened(fingers[i].solid, fingers[i].opening, stroke)
        bo = opened(fingers[j].solid, fingers[j].opening, stroke)
        rows.append({"fingers": [i + 1, j + 1], "closed_overlap_mm3": overlap(a, b), "closed_gap_mm": gap(a, b),
                     "open_overlap_mm3": overlap(ao, bo), "open_gap_mm": gap(ao, bo)})
    ok = all(r["closed_overlap_mm3"] <= tol and r["open_overlap_mm3"] <= tol for r in rows)
    return {"ok": ok, "tolerance_mm3": tol, "pairs": rows,
            "min_gap_mm": min(min(r["closed_gap_mm"], r["open_gap_mm"]) for r in rows)}
