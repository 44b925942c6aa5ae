"""A design's gripper, computed: pose search, finger strokes, pads, fingers, slides, palm, checks.

DESIGN.md "Gripper model". For one design (a DesignRecord-shaped object: per part the
verified fingertip points and outward normals, finger k takes contact k) and a
template's GripperSpec, ``build_gripper``

1. lists candidate poses (engine.pose.grasp_candidates: the margin-optimal pose of
   each approach side, then, for fingers with free directions, every grid axis
   whose closing directions fit inside every friction cone);
2. for each candidate in turn: closes the fingers onto every part
   (engine.pose.seat_parts: one common jaw travel per part for a centric gripper,
   one stroke per finger and part for independent fingers), sizes each pad so every
   part's contact lands on it, builds the fingers (engine.fingers, routed behind
   their pads around every posed part), the slides and the palm, and runs every
   check (engine.collide);
3. keeps the first candidate whose checks all pass (else the one with the fewest
   failing checks, earliest first) and records what was tried.

Frames: gripper frame (origin at the mounting face centre, +z toward the part);
lengths mm, angles rad (keys ending in _deg: degrees). Pure computation: no disk.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gripdesign.engine import collide
from gripdesign.engine.errors import GripError
from gripdesign.engine.fingers import (NECK_SEAT, build_finger, flange_bolts_covered, flange_phase_for, pad_disc,
                                      palm_plate, slide_body, to_manifold)
from gripdesign.engine.pose import GripperPose, grasp_candidates, seat_parts

MAX_TRIES = 16  # candidate poses built and checked at most per design
PAD_STEP = 0.5  # mm: enlarged pad radii and thicknesses are rounded up to this step
PAD_PROBE = 50.0  # mm: depth of the probe disc that measures how far parts reach behind a pad face


@dataclass(frozen=True)
class GripperBuild:
    """Everything the exporter writes, computed (gripper frame, mm).

    pose: the seated GripperPose; strokes: (m,3) mm finger k's travel past its nominal
    pad along its closing direction to close on part P (centric: the same for the three
    jaws); fingers: three engine.fingers.Finger; palm: Manifold or None; slides: the
    palm's engine.fingers.Slide bodies ([] for a centric gripper); parts: posed part
    Manifolds; checks: {name: dict with "ok"}; search: how the pose was chosen.
    """

    pose: GripperPose
    strokes: np.ndarray
    fingers: list
    palm: object
    parts: list
    checks: dict
    slides: list = field(default_factory=list)
    search: dict = field(default_factory=dict)

    @property
    def closure(self) -> np.ndarray:
        """(m,) mm each part's largest finger stroke (a centric gripper's jaw travel)."""
        return self.strokes.max(axis=1)


def _transform(solid, t: np.ndarray):
    """A Manifold moved by a 4x4 column-vector transform."""
    return solid.transform(np.ascontiguousarray(t[:3, :4]))


def build_gripper(design, meshes: dict, template, mu: float, max_tries: int = MAX_TRIES) -> GripperBuild:
    """Pose, fingers and checks for `design` on `meshes` ({part name: PartMesh}); see module doc.

    template: a store.templates.Template (its .spec, .name); mu: friction coefficient.
    """
    spec = template.spec
    names = [pg.part for pg in design.parts]
    missing = [n for n in names if n not in meshes]
    if missing:
        raise GripError(f"design {design.id}: no mesh for part {missing[0]!r}")
    points = np.stack([np.asarray(pg.points, dtype=np.float64) for pg in design.parts])
    normals = np.stack([np.asarray(pg.normals, dtype=np.float64) for pg in design.parts])
    verts = [np.asarray(meshes[n].vertices, dtype=np.float64) for n in names]
    solids = [to_manifold(v, np.asarray(meshes[n].faces), n) for v, n in zip(verts, names)]
    min_contact_z = spec.min_contact_z + max(0.0, spec.pad_radius_max - max(spec.pad_radius, spec.beam_thickness))
    cands = grasp_candidates(points, normals, verts, mu, spec.jaw_phase, spec.free_directions, spec.floor_z,
                             min_contact_z, grid=not spec.synchronized)
    tried, best, first_error = [], None, None
    for i, pose in enumerate(cands[:max_tries]):
        try:
            build = _build_at(spec, pose, solids)
        except GripError as exc:  # a contact no finger of this template can hold at this pose
            first_error = first_error or exc
            tried.append({"candidate": i, "tilt_deg": math.degrees(pose.tilt), "side": pose.side,
                          "margin_deg": math.degrees(pose.margin), "failed": [str(exc)]})
            continue
        failed = [k for k, c in build.checks.items() if not c["ok"]]
        tried.append({"candidate": i, "tilt_deg": math.degrees(pose.tilt), "side": pose.side,
                      "margin_deg": math.degrees(pose.margin), "failed": failed})
        if best is None or len(failed) < len(best[1]):
            best = (build, failed, i)
        if not failed:
            break
    if best is None:
        raise first_error
    build, failed, chosen = best
    search = {"candidates": len(cands), "tried": len(tried), "chosen": chosen, "passed": not failed,
              "max_tries": max_tries, "rows": tried}
    return GripperBuild(pose=build.pose, strokes=build.strokes, fingers=build.fingers, palm=build.palm,
                        parts=build.parts, checks=build.checks, slides=build.slides, search=search)


def _pad_radii(spec, pose: GripperPose, centres: np.ndarray, normals: np.ndarray, strokes: np.ndarray) -> np.ndarray:
    """(3,) pad radius per finger: the template's least radius, grown (in PAD_STEP steps, up
    to pad_radius_max) until every part's contact, with its stroke taken out, lies
    contact_tol inside the rim."""
    local = pose.points - strokes[..., None] * pose.directions[None]
    delta = local - centres[None]
    off = np.einsum("pkc,kc->pk", delta, normals)
    in_plane = np.linalg.norm(delta - off[..., None] * normals[None], axis=2).max(axis=0)
    need = np.ceil((in_plane + spec.contact_tol) / PAD_STEP - 1e-9) * PAD_STEP
    return np.clip(np.maximum(need, spec.pad_radius), spec.pad_radius, spec.pad_radius_max)


def _pad_thickness(spec, centres: np.ndarray, normals: np.ndarray, radii: np.ndarray, rel: list) -> np.ndarray:
    """(3,) pad thickness per finger: the template's least thickness, grown (in PAD_STEP steps,
    up to pad_thickness_max) until the finger body, which starts NECK_SEAT of the pad's
    thickness behind its face, stays the clearance behind the deepest part (each part as the
    finger closed on it sees it: how far it reaches behind the pad face within the neck's
    footprint, the larger of the pad radius and the beam's half diagonal, plus the clearance)."""
    out = np.empty(3)
    for k in range(3):
        reach = max(float(radii[k]), math.hypot(spec.beam_width, spec.beam_thickness) / 2) + spec.clearance
        probe = pad_disc(centres[k], normals[k], reach, PAD_PROBE)
        depth = max(collide.depth_into(probe, p, centres[k], normals[k]) for p in rel[k])
        need = math.ceil((depth + spec.clearance) / NECK_SEAT / PAD_STEP - 1e-9) * PAD_STEP
        out[k] = min(max(need, spec.pad_thickness), spec.pad_thickness_max)
    return out


def _build_at(spec, pose: GripperPose, solids: list) -> GripperBuild:
    """The gripper for one candidate pose (module docstring, step 2)."""
    openings = -pose.directions
    normals = pose.nominal_normals
    facing = np.einsum("kc,kc->k", normals, openings)
    for k in np.flatnonzero(facing < 0.05):
        off = math.degrees(math.acos(max(-1.0, min(1.0, float(facing[k])))))
        raise GripError(f"finger {k + 1}: its contact normal is {off:.0f} deg off its jaw's direction; "
                        "no finger of this template can hold that contact")
    pose, strokes, centres = seat_parts(pose, pose.nominal, normals, synchronized=spec.synchronized)
    parts = [_transform(s, t) for s, t in zip(solids, pose.transforms)]
    # Finger k closed by strokes[P, k] onto part P: relative to the nominal finger the part
    # is shifted by that stroke along the finger's opening direction.
    rel = [[p.translate([float(s) * float(x) for x in openings[k]]) for p, s in zip(parts, strokes[:, k])]
           for k in range(3)]
    radii = _pad_radii(spec, pose, centres, normals, strokes)
    thick = _pad_thickness(spec, centres, normals, radii, rel)
    fingers = [build_finger(spec, k, openings[k], centres[k], normals[k], rel[k], radii[k], thick[k])
               for k in range(3)]
    slides, palm, phase = [], None, math.pi / 4
    if spec.slide is not None:
        slides = [slide_body(spec, f, float(strokes[:, f.index].max()) + spec.grip_reserve) for f in fingers]
        phase = flange_phase_for(spec, slides)
        palm = palm_plate(spec, slides=slides, flange_phase=phase)
    elif spec.palm is not None:
        palm = palm_plate(spec, openings)
    checks = _checks(spec, pose, strokes, fingers, palm, slides, parts, rel)
    if slides:
        checks["fingers_solid"]["flange_phase_deg"] = math.degrees(phase)
        checks["fingers_solid"]["flange_bolts_under_slides"] = flange_bolts_covered(spec, slides, phase)
    return GripperBuild(pose=pose, strokes=strokes, fingers=fingers, palm=palm, parts=parts, checks=checks,
                        slides=slides)


def _checks(spec, pose, strokes, fingers, palm, slides, parts, rel) -> dict:
    """Every check of DESIGN.md "Gripper model", each a dict with "ok" (rules in engine.collide
    and in travel_check)."""
    alpha = pose.alpha
    checks = {"closing_in_cone": {
        "ok": bool(pose.margin >= 0.0), "worst_angle_deg": math.degrees(float(pose.angles.max())),
        "friction_half_angle_deg": math.degrees(alpha), "margin_deg": math.degrees(pose.margin),
        "angles_deg": np.degrees(pose.angles).tolist(), "free_directions": bool(spec.free_directions),
        "contact_push_azimuths_deg": _push_azimuths(pose).tolist()}}
    per_finger = [collide.check_closed([f], rel[f.index], travel=spec.stroke + strokes[:, f.index],
                                       clearance=spec.clearance) for f in fingers]
    checks["closed_contact_only_at_pads"] = closed = _merge_closed(per_finger)
    local = pose.points - strokes[..., None] * pose.directions[None]
    depth = None if spec.carve else closed["pad_depth_mm"]
    checks["pads_on_contacts"] = collide.check_pads(fingers, local, spec.contact_tol, depth)
    checks["jaw_travel"] = travel_check(spec, strokes)
    fixed = ([palm.hull()] if palm is not None else []) + [s.solid for s in slides]
    approach = [collide.check_approach([f], parts, spec.stroke) for f in fingers]
    checks["open_approach_clear"] = _merge_approach(approach, collide.check_fixed(parts, fixed) if fixed else None)
    if spec.synchronized:
        squeeze = max(float(strokes.max()), 0.0)
        checks["fingers_apart"] = collide.check_apart(fingers, spec.stroke, closed_shift=-squeeze)
    else:
        ranges = [(-(float(strokes[:, k].max()) + spec.grip_reserve), spec.stroke) for k in range(3)]
        checks["fingers_apart"] = collide.check_apart_travel(fingers, ranges, [s.solid for s in slides])
    checks["fingers_solid"] = _solid_check(fingers)
    return checks


def _push_azimuths(pose: GripperPose) -> np.ndarray:
    """(3,) deg in [0, 360): azimuth in the gripper's xy plane of each contact's mean inward
    normal (the direction its finger must push)."""
    inward = -pose.nominal_normals
    return np.degrees(np.arctan2(inward[:, 1], inward[:, 0])) % 360.0


def travel_check(spec, strokes: np.ndarray) -> dict:
    """The actuator travel rule. Each finger opens `stroke` mm back from its nominal pad for
    the approach, that open position being the actuator's open end; closing on part P it
    travels stroke + s_Pk and must keep grip_reserve of travel: stroke + s_Pk + grip_reserve
    <= travel for every part and finger, and s_Pk > -stroke (the open pad is clear of the
    contact). travel: a centric gripper's jaw stroke, or each palm slide's stroke."""
    need = spec.stroke + strokes + spec.grip_reserve
    ok = bool((need <= spec.travel + 1e-9).all() and (strokes > -spec.stroke).all())
    return {"ok": ok, "stroke_per_part_mm": strokes.tolist(), "closure_mm": strokes.max(axis=1).tolist(),
            "travel_needed_mm": float(need.max()), "travel_mm": float(spec.travel),
            "grip_reserve_mm": float(spec.grip_reserve), "stroke_mm": float(spec.stroke),
            "rule": "stroke_mm + stroke_per_part_mm + grip_reserve_mm <= travel_mm and stroke_per_part_mm > -stroke_mm"}


def _merge_closed(rows: list[dict]) -> dict:
    """Per-finger check_closed results -> one (m,3) report."""
    keys = ("body_overlap_mm3", "closing_path_overlap_mm3", "pad_overlap_mm3", "pad_depth_mm", "body_gap_mm")
    out = {k: np.concatenate([np.asarray(r[k]) for r in rows], axis=1).tolist() for k in keys}
    out.update(ok=all(r["ok"] for r in rows), tolerance_mm3=rows[0]["tolerance_mm3"],
               clearance_mm=rows[0]["clearance_mm"],
               worst_body_overlap_mm3=max(r["worst_body_overlap_mm3"] for r in rows),
               min_body_gap_mm=float(np.min(out["body_gap_mm"])))
    return out


def _merge_approach(rows: list[dict], fixed: dict | None) -> dict:
    """Per-finger check_approach results (plus the fixed palm and slides) -> one (m,3) report."""
    vol = np.concatenate([np.asarray(r["overlap_mm3"]) for r in rows], axis=1)
    gaps = np.concatenate([np.asarray(r["gap_mm"]) for r in rows], axis=1)
    fixed_vol = np.asarray(fixed["overlap_mm3"]) if fixed is not None else np.zeros((vol.shape[0], 0))
    ok = all(r["ok"] for r in rows) and (fixed is None or fixed["ok"])
    return {"ok": bool(ok), "stroke_mm": rows[0]["stroke_mm"], "tolerance_mm3": collide.VOLUME_TOL,
            "overlap_mm3": vol.tolist(), "gap_mm": gaps.tolist(), "palm_overlap_mm3": fixed_vol.tolist(),
            "worst_overlap_mm3": float(max(vol.max(), fixed_vol.max(initial=0.0))), "min_gap_mm": float(gaps.min())}


def _solid_check(fingers) -> dict:
    """Each finger is one non-empty closed solid."""
    pieces = [len(f.solid.decompose()) for f in fingers]
    vols = [float(f.solid.volume()) for f in fingers]
    return {"ok": all(p == 1 for p in pieces) and all(v > 0 for v in vols), "pieces": pieces, "volume_mm3": vols}


def failed_checks(checks: dict, template_name: str = "") -> list[str]:
    """One clear phrase per failing check ("name: why")."""
    def cone(c):
        text = f"a jaw closes {-c['margin_deg']:.1f} deg outside its friction cone"
        if not c.get("free_directions", True):
            az = sorted(c["contact_push_azimuths_deg"])
            gaps = [(az[(i + 1) % 3] - az[i]) % 360.0 for i in range(3)]
            text += (f" ({template_name or 'this template'}'s jaws close along fixed directions 120 deg apart, "
                     f"while this design's contacts push along azimuths {az[0]:.0f}, {az[1]:.0f} and {az[2]:.0f} deg "
                     f"({gaps[0]:.0f}, {gaps[1]:.0f} and {gaps[2]:.0f} deg apart); a template with free directions, "
                     "e.g. palm3, can hold it)")
        return text

    def closed(c):
        if c["worst_body_overlap_mm3"] > c["tolerance_mm3"]:
            return f"a finger body cuts a part ({c['worst_body_overlap_mm3']:.3g} mm^3)"
        return (f"a finger body comes within {c['min_body_gap_mm']:.2f} mm of a part "
                f"(clearance {c['clearance_mm']:g} mm)")

    def travel(c):
        return (f"a part needs {c['travel_needed_mm']:.1f} mm of finger travel (stroke + closing + reserve) "
                f"but the template allows {c['travel_mm']:.1f} mm")

    words = {
        "closing_in_cone": cone,
        "closed_contact_only_at_pads": closed,
        "pads_on_contacts": lambda c: (f"a contact misses its pad (in-plane {c['worst_in_plane_mm']:.2f} mm, "
                                       f"rim margin {c['worst_rim_margin_mm']:.2f} mm, normal "
                                       f"{c['worst_normal_mm']:.2f} mm, landing {c['worst_landing_mm']:.2f} mm)"),
        "jaw_travel": travel,
        "open_approach_clear": lambda c: f"open fingers hit a part on the approach ({c['worst_overlap_mm3']:.3g} mm^3)",
        "fingers_apart": lambda c: f"fingers hit each other (least gap {c['min_gap_mm']:.2f} mm)",
        "fingers_solid": lambda c: f"a finger falls apart into {max(c['pieces'])} pieces",
    }
    return [f"{k}: {words[k](c)}" for k, c in checks.items() if not c["ok"]]
