"""Collision checks of a gripper against the parts it holds (docs/design.md §8, "The gripper model").

All checks are exact manifold3d booleans and volumes (mm^3) plus manifold3d's
min_gap distances (mm), on solids in the gripper frame:

- closed pose: each finger's body (everything but its pad) meets no part
  (intersection volume <= tol) and keeps the template's clearance from it (min_gap)
  with the finger closed onto that part (its stroke s_Pk along its closing direction
  d_k), and meets it nowhere on its closing path from the open pose (the body's
  convex pieces swept along d_k); the pads may touch (their
  overlap and depth are reported: carved pads conform, an uncarved pad must not be
  pressed in deeper than contact_tol, see pads on contacts);
- pads on contacts: with finger k closed by s_Pk onto part P, P's contact p_Pk lies
  on the pad: writing x = p_Pk - s_Pk d_k - c_k (c_k the nominal pad face centre,
  m_k its normal), |x . m_k| <= contact_tol (the stroke takes up the normal gap,
  so this is the fit of the closing model), |x - (x . m_k) m_k| <= R_k - contact_tol
  (R_k the finger's pad radius: the contact lands on the pad face, contact_tol
  inside its rim) and the distance from p_Pk - s_Pk d_k to the finished (carved)
  finger is <= contact_tol (carving by the other parts did not remove the spot); an
  uncarved (rigid, flat) pad also needs every part's depth into it <= contact_tol
  (else the part would touch the pad elsewhere first and stop short of its contact);
- approach: with each finger backed off by the stroke along its opening
  direction, the volume it sweeps while the part comes in along -z (the
  gripper moving +z) meets no part. A part P moving from P + t ez (t -> inf)
  to P hits finger F iff P meets F - t ez for some t >= 0, so each convex
  piece c of the finger is swept as hull(c, c - L ez) (exact for convex
  pieces; the union over pieces covers the finger, holes ignored, so the test
  is conservative); fixed convex solids (a palm, the slides' bodies) are swept
  the same way;
- fingers apart: no two fingers overlap, closed or open (centric); for fingers
  that move on their own, no two overlap anywhere along their travel (each
  finger's pieces swept along its closing line over its whole travel) and none
  meets another finger's fixed slide body, nor do two slide bodies meet.

Every check takes report=False to leave out (NaN) the figures that decide nothing
(distances of what does not collide, the pads' overlaps): a solve judging many designs
needs only the verdict, an export writes the whole report; the verdicts are the same.
Overlaps and distances skip the boolean when the solids' bounding boxes show the answer
(apart: no overlap; farther than GAP_SEARCH: that cap).
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from gripdesign.engine.fingers import Finger, manifold_module

VOLUME_TOL = 1e-2  # mm^3: intersection volumes below this count as touching, not colliding
GAP_SEARCH = 10.0  # mm: min_gap searches this far; larger gaps are reported as this value
GAP_TOL = 1e-6  # mm: a body gap this far below the clearance still keeps it (rounding)


def box_distance(a, b) -> float:
    """Distance (mm) between the axis-aligned bounding boxes of two Manifolds (0 when they meet):
    a lower bound of the solids' distance."""
    lo_a, hi_a = np.asarray(a.bounding_box()).reshape(2, 3)
    lo_b, hi_b = np.asarray(b.bounding_box()).reshape(2, 3)
    return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo_a - hi_b, lo_b - hi_a))))


def overlap(a, b) -> float:
    """Intersection volume (mm^3) of two Manifolds (exactly 0 without a boolean when their
    bounding boxes are apart)."""
    if box_distance(a, b) > 0.0:
        return 0.0
    return float((a ^ b).volume())


def gap(a, b) -> float:
    """Smallest distance (mm) between two Manifolds, capped at GAP_SEARCH; 0 when they overlap
    (GAP_SEARCH without a search when their bounding boxes are that far apart)."""
    if box_distance(a, b) >= GAP_SEARCH:
        return GAP_SEARCH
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


def check_closed(fingers: list[Finger], parts: list, tol: float = VOLUME_TOL, travel=None,
                 clearance: float = 0.0, report: bool = True, depth: bool = True) -> dict:
    """Closed pose: body overlaps must vanish and the body keep `clearance` mm from every
    part. parts: as the fingers see them (each finger closed onto it); travel: (m,) mm, how
    far the finger opens from there to its open pose (None: the closing path is not
    checked). Returns {ok, worst_body_overlap_mm3, body_overlap_mm3 (m,3),
    closing_path_overlap_mm3 (m,3), pad_overlap_mm3 (m,3), pad_depth_mm (m,3), body_gap_mm
    (m,3), clearance_mm} as lists. report=False leaves out (NaN) what decides nothing: the
    pad overlaps, and the pad depths unless depth (an uncarved pad's check needs them)."""
    body = np.array([[overlap(f.body, p) for f in fingers] for p in parts])
    pad = np.array([[overlap(f.pad, p) if report else np.nan for f in fingers] for p in parts])
    depth = np.array([[pad_depth(f, p) if report or depth else np.nan for f in fingers] for p in parts])
    gaps = np.array([[gap(f.body, p) for f in fingers] for p in parts])
    path = np.zeros_like(body)
    if travel is not None:
        for i, (p, t) in enumerate(zip(parts, travel)):
            path[i] = [overlap(closing_sweep(f, float(t)), p) for f in fingers]
    ok = (body <= tol).all() and (path <= tol).all() and (gaps >= clearance - GAP_TOL).all()
    return {"ok": bool(ok), "tolerance_mm3": tol, "clearance_mm": clearance,
            "worst_body_overlap_mm3": float(max(body.max(), path.max())), "body_overlap_mm3": body.tolist(),
            "closing_path_overlap_mm3": path.tolist(), "pad_overlap_mm3": pad.tolist(),
            "pad_depth_mm": depth.tolist(), "body_gap_mm": gaps.tolist()}


def closing_sweep(finger: Finger, travel: float):
    """The finger's body pieces (all but the pad) swept from where it stands to `travel` mm
    back along its opening direction: what the body passes through while closing."""
    m3 = manifold_module()
    hulls = [m3.Manifold.batch_hull([p, opened(p, finger.opening, travel)]) for p in finger.pieces[:-1]]
    return m3.Manifold.batch_boolean(hulls, m3.OpType.Add)


def pad_depth(finger: Finger, part) -> float:
    """How deep (mm) the part reaches into the uncarved pad, measured from the pad's front
    face along its normal (0 when they do not meet)."""
    return depth_into(finger.pad, part, finger.centre, finger.normal)


def depth_into(solid, part, centre: np.ndarray, normal: np.ndarray) -> float:
    """How far (mm) the part's intersection with `solid` reaches beyond the plane through
    centre (3,) along the unit normal (3,); 0 when they do not meet."""
    cut = solid ^ part
    if cut.is_empty():
        return 0.0
    verts = np.asarray(cut.to_mesh64().vert_properties)[:, :3]
    return float(max(0.0, ((verts - centre) @ normal).max()))


def landing_distance(solid, point: np.ndarray, search: float = GAP_SEARCH) -> float:
    """Distance (mm, capped at search) from a point (3,) to a Manifold's surface (0 inside)."""
    m3 = manifold_module()
    probe = m3.Manifold.tetrahedron().scale([1e-4] * 3).translate([float(v) for v in point])
    return float(solid.min_gap(probe, search))


def pad_fit(points: np.ndarray, centres: np.ndarray, normals: np.ndarray, radii: np.ndarray,
            contact_tol: float) -> dict:
    """The part of check_pads that needs no solid: each contact (points (m,3,3), strokes
    taken out) within contact_tol of its pad's face plane (centres, normals (3,3)) and
    contact_tol inside its rim (radii (3,) mm). Returns {ok, in_plane (m,3), normal_off
    (m,3)} (arrays)."""
    delta = points - centres[None]
    normal_off = np.einsum("pkc,kc->pk", delta, normals)
    in_plane = np.linalg.norm(delta - normal_off[..., None] * normals[None], axis=2)
    ok = (in_plane <= radii[None] - contact_tol) & (np.abs(normal_off) <= contact_tol)
    return {"ok": bool(ok.all()), "fits": ok, "in_plane": in_plane, "normal_off": normal_off}


def pad_report(fit: dict, radii: np.ndarray, contact_tol: float, landing: np.ndarray | None) -> dict:
    """check_pads' report of a pad_fit (landing (m,3) mm, or None when no finger was built)."""
    in_plane, normal_off = fit["in_plane"], fit["normal_off"]
    out = {"ok": fit["ok"], "contact_tol_mm": contact_tol, "pad_radius_mm": np.asarray(radii).tolist(),
           "in_plane_offset_mm": in_plane.tolist(), "normal_offset_mm": normal_off.tolist(),
           "worst_in_plane_mm": float(in_plane.max()),
           "worst_rim_margin_mm": float((np.asarray(radii)[None] - in_plane).min()),
           "worst_normal_mm": float(np.abs(normal_off).max())}
    if landing is not None:
        out.update(landing_distance_mm=landing.tolist(), worst_landing_mm=float(landing.max()))
    return out


def check_pads(fingers: list[Finger], points: np.ndarray, contact_tol: float, depth=None) -> dict:
    """Each part's contact on its finger's pad (module docstring): points (m,3,3) are the
    contacts with each finger's stroke taken out, p_Pk - s_Pk d_k (gripper frame, mm),
    i.e. where the nominal finger meets them; the pad radius is each finger's own.
    depth: (m,3) mm the parts' depth into uncarved pads (check_closed's pad_depth_mm), for a
    rigid uncarved pad; None for carved pads."""
    centres = np.stack([f.centre for f in fingers])
    normals = np.stack([f.normal for f in fingers])
    radii = np.array([f.pad_radius for f in fingers])
    fit = pad_fit(points, centres, normals, radii, contact_tol)
    landing = np.array([[landing_distance(f.solid, p[f.index]) for f in fingers] for p in points])
    ok = fit["fits"] & (landing <= contact_tol)
    if depth is not None:
        landing = np.maximum(landing, np.asarray(depth))
        ok &= landing <= contact_tol
    return pad_report(dict(fit, ok=bool(ok.all())), radii, contact_tol, landing)


def check_approach(fingers: list[Finger], parts: list, stroke: float, tol: float = VOLUME_TOL,
                   report: bool = True) -> dict:
    """Open fingers (backed off by the stroke) clear every part along the approach.
    Returns {ok, overlap_mm3 (m,3), gap_mm (m,3) (NaN unless report), ...}."""
    depth = _sweep_depth(parts)
    sweeps = [swept(f.pieces, f.opening, stroke, depth) for f in fingers]
    vol = np.array([[overlap(s, p) for s in sweeps] for p in parts])
    gaps = np.array([[gap(s, p) if report else np.nan for s in sweeps] for p in parts])
    return {"ok": bool((vol <= tol).all()), "stroke_mm": stroke, "tolerance_mm3": tol, "overlap_mm3": vol.tolist(),
            "gap_mm": gaps.tolist(), "worst_overlap_mm3": float(vol.max()), "min_gap_mm": float(gaps.min())}


def check_fixed(parts: list, fixed: list, tol: float = VOLUME_TOL) -> dict:
    """Fixed convex solids (a palm's hull, slide bodies) clear every part along the approach
    (each swept down like a finger piece). Returns {ok, overlap_mm3 (m, len(fixed))}."""
    depth = _sweep_depth(parts)
    sweeps = [swept([e], np.zeros(3), 0.0, depth) for e in fixed]
    vol = np.array([[overlap(s, p) for s in sweeps] for p in parts]).reshape(len(parts), len(fixed))
    return {"ok": bool((vol <= tol).all()), "tolerance_mm3": tol, "overlap_mm3": vol.tolist(),
            "worst_overlap_mm3": float(vol.max(initial=0.0))}


def _sweep_depth(parts: list) -> float:
    """How far (mm) to sweep: past the mounting face from above the highest part."""
    tops = [np.asarray(p.bounding_box()).reshape(2, 3)[1, 2] for p in parts]
    return max(tops + [0.0]) + 10.0


def check_apart(fingers: list[Finger], stroke: float, tol: float = VOLUME_TOL, closed_shift: float = 0.0,
                report: bool = True) -> dict:
    """No two fingers overlap at the closed pose (each moved by closed_shift mm along its
    opening direction: negative = further closed) or at the open pose (backed off by the stroke)."""
    rows = []
    for i, j in itertools.combinations(range(len(fingers)), 2):
        a = opened(fingers[i].solid, fingers[i].opening, closed_shift)
        b = opened(fingers[j].solid, fingers[j].opening, closed_shift)
        ao = opened(fingers[i].solid, fingers[i].opening, stroke)
        bo = opened(fingers[j].solid, fingers[j].opening, stroke)
        rows.append({"fingers": [i + 1, j + 1], "closed_overlap_mm3": overlap(a, b),
                     "closed_gap_mm": gap(a, b) if report else math.nan,
                     "open_overlap_mm3": overlap(ao, bo), "open_gap_mm": gap(ao, bo) if report else math.nan})
    ok = all(r["closed_overlap_mm3"] <= tol and r["open_overlap_mm3"] <= tol for r in rows)
    return {"ok": ok, "tolerance_mm3": tol, "pairs": rows,
            "worst_overlap_mm3": max(max(r["closed_overlap_mm3"], r["open_overlap_mm3"]) for r in rows),
            "min_gap_mm": min(min(r["closed_gap_mm"], r["open_gap_mm"]) for r in rows)}


def travel_sweep(finger: Finger, lo: float, hi: float):
    """Union over the finger's convex pieces of hull(piece at lo, piece at hi): everything the
    finger occupies while it moves between lo and hi mm along its opening direction."""
    m3 = manifold_module()
    hulls = [m3.Manifold.batch_hull([opened(p, finger.opening, lo), opened(p, finger.opening, hi)])
             for p in finger.pieces]
    return m3.Manifold.batch_boolean(hulls, m3.OpType.Add)


def check_apart_travel(fingers: list[Finger], ranges: list[tuple[float, float]], fixed: list,
                       tol: float = VOLUME_TOL, report: bool = True) -> dict:
    """Fingers on their own slides never meet: ranges[k] = (lo, hi) mm of finger k's travel
    along its opening direction (lo < 0: closed past nominal, hi = the open stroke); fixed[k]
    the k-th finger's slide body (or []). Checks every pair of travel sweeps, each sweep
    against the other fingers' slide bodies, and every pair of slide bodies."""
    sweeps = [travel_sweep(f, lo, hi) for f, (lo, hi) in zip(fingers, ranges)]
    rows = []
    for i, j in itertools.combinations(range(len(fingers)), 2):
        row = {"fingers": [i + 1, j + 1], "travel_overlap_mm3": overlap(sweeps[i], sweeps[j]),
               "travel_gap_mm": gap(sweeps[i], sweeps[j]) if report else math.nan}
        if fixed:
            row["slide_overlap_mm3"] = max(overlap(sweeps[i], fixed[j]), overlap(sweeps[j], fixed[i]),
                                           overlap(fixed[i], fixed[j]))
            row["slide_gap_mm"] = (min(gap(sweeps[i], fixed[j]), gap(sweeps[j], fixed[i]), gap(fixed[i], fixed[j]))
                                   if report else math.nan)
        rows.append(row)
    ok = all(r["travel_overlap_mm3"] <= tol and r.get("slide_overlap_mm3", 0.0) <= tol for r in rows)
    return {"ok": ok, "tolerance_mm3": tol, "pairs": rows, "travel_mm": [list(map(float, r)) for r in ranges],
            "worst_overlap_mm3": max(max(r["travel_overlap_mm3"], r.get("slide_overlap_mm3", 0.0)) for r in rows),
            "min_gap_mm": min(min(r["travel_gap_mm"], r.get("slide_gap_mm", math.inf)) for r in rows)}
