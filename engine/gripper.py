"""A design's gripper, computed: pose search, finger strokes, pads, fingers, slides, palm, checks.

Gripper model: docs/gripper.md. For one design (a DesignRecord-shaped object: per part
the verified fingertip points and outward normals, finger k takes contact k) and a
template's GripperSpec, ``run_trials``

1. takes the candidate poses (engine.pose.pose_search: the margin-optimal pose of each
   approach side, then, for fingers with free directions, every grid axis whose closing
   directions fit inside every friction cone);
2. for each candidate in turn runs the checks in three stages, each stage only when the
   one before passed, so that the solids are built only for poses that can pass:
   a. the closing directions inside every part's friction cone (from the pose alone);
   b. the fingers closed onto every part (engine.pose.seat_parts: one common jaw travel per
      part for a centric gripper, one stroke per finger and part for independent fingers),
      the pad sizes (every part's contact must land on its pad), then the travel, the pads'
      fit and, for set-force actuators once those pass, the force balance (engine.forces):
      all decided from the strokes and pads without a solid;
   c. the fingers built (engine.fingers, routed behind their pads around every posed part),
      the slides and the palm, and the collision checks (engine.collide);
3. keeps the first candidate whose checks all pass; else the one that got furthest (built
   before not built), then with the fewest failing checks, earliest first.

A failing stage's checks are exactly the full checks' verdict on them (every quantity a
stage decides is computed the same way, on the same numbers, as after the build), so
skipping the later stages never changes which checks fail first. ``build_gripper`` runs
the same trials and builds the chosen candidate even when it stopped early (for
``export --force`` and for the tests' full reports). Frames: gripper frame (origin at the
mounting face centre, +z toward the part); lengths mm, angles rad (keys ending in _deg:
degrees), forces N. Pure computation: no disk.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gripdesign.engine import collide
from gripdesign.engine.errors import GripError
from gripdesign.engine.clipping import probe_depth
from gripdesign.engine.fingers import NECK_SEAT, SEGMENTS, build_finger, pad_disc, slide_body, to_manifold
from gripdesign.engine.palm import flange_bolts_covered, flange_phase_for, palm_hull, palm_plate
from gripdesign.engine.forces import balance
from gripdesign.engine.pose import GripperPose, PoseSearch, pose_search, seat_parts

MAX_TRIES = 16  # candidate poses built and checked at most per design
PAD_STEP = 0.5  # mm: enlarged pad radii and thicknesses are rounded up to this step
PAD_PROBE = 50.0  # mm: depth of the probe disc that measures how far parts reach behind a pad face
CHECK_ORDER = ("closing_in_cone", "jaw_travel", "pads_on_contacts", "forces_balance", "closed_contact_only_at_pads",
               "open_approach_clear", "fingers_apart", "fingers_solid")
STAGE_POSE, STAGE_SEATED, STAGE_BUILT = 1, 2, 3  # how far a candidate got (module docstring, step 2)


@dataclass(frozen=True)
class GripperBuild:
    """Everything the exporter writes, computed (gripper frame, mm).

    pose: the seated GripperPose; strokes: (m,3) mm finger k's travel past its nominal
    pad along its closing direction to close on part P (centric: the same for the three
    jaws); fingers: three engine.fingers.Finger; palm: Manifold or None (no palm; or a
    report=False build, which no writer reads: full_build rebuilds it); slides: the
    palm's engine.fingers.Slide bodies ([] for a centric gripper); parts: posed part
    Manifolds; checks: {name: dict with "ok"}, in CHECK_ORDER; search: how the pose was chosen.
    """

    pose: GripperPose
    strokes: np.ndarray
    fingers: list
    palm: object
    parts: list
    checks: dict
    slides: list = field(default_factory=list)
    search: dict = field(default_factory=dict)
    complete: bool = True  # False: built with report=False (figures that decide nothing left out)
    flange_phase: float = math.pi / 4  # rad: azimuth of the palm's first flange bolt (engine.palm.palm_plate)

    @property
    def closure(self) -> np.ndarray:
        """(m,) mm each part's largest finger stroke (a centric gripper's jaw travel)."""
        return self.strokes.max(axis=1)


@dataclass
class DesignInputs:
    """One design's arrays, shared by every template and size tried on it.

    names: part names; points, normals: (m,3,3) part frames, mm; verts: m (nv,3) mesh
    vertices; coms: (m,3) centres of mass, part frames; loads: (m,) N each part's required
    load (force balance); solids: the parts as Manifolds (made on first use). shared: {(part
    name, what): value} the per-part arrays and solids (hulls, triangles, Manifolds) of the
    designs a solve judges in turn, computed once for all of them (same meshes, same values)."""

    names: list
    points: np.ndarray
    normals: np.ndarray
    verts: list
    faces: list
    coms: np.ndarray
    loads: np.ndarray
    _solids: list | None = None
    _hulls: list | None = None
    _tris: list | None = None
    shared: dict | None = None

    @classmethod
    def of(cls, design, meshes: dict, loads: dict | None = None, shared: dict | None = None) -> "DesignInputs":
        """From a DesignRecord and {part name: PartMesh}; loads: {part name: N} (default 0);
        shared: a dict kept across designs on the same meshes (see the class docstring)."""
        names = [pg.part for pg in design.parts]
        missing = [n for n in names if n not in meshes]
        if missing:
            raise GripError(f"design {design.id}: no mesh for part {missing[0]!r}")
        return cls(names=names, points=np.stack([np.asarray(pg.points, dtype=np.float64) for pg in design.parts]),
                   normals=np.stack([np.asarray(pg.normals, dtype=np.float64) for pg in design.parts]),
                   verts=[np.asarray(meshes[n].vertices, dtype=np.float64) for n in names],
                   faces=[np.asarray(meshes[n].faces) for n in names],
                   coms=np.stack([np.asarray(meshes[n].com, dtype=np.float64) for n in names]),
                   loads=np.array([float((loads or {}).get(n, 0.0)) for n in names]), shared=shared)

    def _per_part(self, what: str, make) -> list:
        """[make(i) for each part i], through `shared` when given."""
        if self.shared is None:
            return [make(i) for i in range(len(self.names))]
        for i, n in enumerate(self.names):
            if (n, what) not in self.shared:
                self.shared[(n, what)] = make(i)
        return [self.shared[(n, what)] for n in self.names]

    @property
    def hull_points(self) -> list:
        """m (h,3) the vertices of each part's convex hull, part frames (the part lies in their
        hull; engine.collide's separating-plane prefilter reads these instead of every vertex)."""
        if self._hulls is None:
            from scipy.spatial import ConvexHull

            self._hulls = self._per_part("hull", lambda i: self.verts[i][np.sort(ConvexHull(self.verts[i]).vertices)])
        return self._hulls

    @property
    def triangles(self) -> list:
        """m (T,3,3) each part's mesh triangles, part frames, mm."""
        if self._tris is None:
            self._tris = self._per_part("triangles", lambda i: self.verts[i][self.faces[i]])
        return self._tris

    @property
    def solids(self) -> list:
        if self._solids is None:
            self._solids = self._per_part("solid", lambda i: to_manifold(self.verts[i], self.faces[i], self.names[i]))
        return self._solids

    @classmethod
    def warm_shared(cls, meshes: dict, shared: dict) -> None:
        """Fill `shared` with every part's hull, triangles and solid now ({part name: PartMesh}:
        the values the designs' DesignInputs would compute on first use, e.g. in a helper
        process while the search runs)."""
        names = list(meshes)
        none = np.zeros((len(names), 3, 3))
        inputs = cls(names=names, points=none, normals=none,
                     verts=[np.asarray(meshes[n].vertices, dtype=np.float64) for n in names],
                     faces=[np.asarray(meshes[n].faces) for n in names], coms=none[:, 0], loads=none[:, 0, 0],
                     shared=shared)
        _ = inputs.hull_points, inputs.triangles, inputs.solids

    def search(self, spec, mu: float) -> PoseSearch:
        """The pose search for a template's jaws (sizes of one template share it)."""
        return pose_search(self.points, self.normals, self.verts, mu, spec.jaw_phase, spec.free_directions,
                           grid=not spec.synchronized)


def min_contact_z(spec) -> float:
    """Lowest fingertip z (mm) the template allows, with room for its largest pad."""
    return spec.min_contact_z + max(0.0, spec.pad_radius_max - max(spec.pad_radius, spec.beam_thickness))


@dataclass
class Trial:
    """One candidate pose: how far it got (STAGE_*), its checks so far, its build if built."""

    index: int
    pose: GripperPose
    stage: int
    checks: dict
    build: GripperBuild | None = None
    seated: tuple | None = None  # (pose, strokes, centres, radii) once seated

    @property
    def failed(self) -> list[str]:
        return [k for k in CHECK_ORDER if k in self.checks and not self.checks[k]["ok"]]

    @property
    def passed(self) -> bool:
        return self.stage == STAGE_BUILT and not self.failed

    def row(self) -> dict:
        return {"candidate": self.index, "tilt_deg": math.degrees(self.pose.tilt), "side": self.pose.side,
                "margin_deg": math.degrees(self.pose.margin), "built": self.build is not None, "failed": self.failed}


@dataclass(frozen=True)
class Outcome:
    """The trials of one template size: chosen is the first passing trial, else the one that
    got furthest (then fewest failing checks, earliest); candidates: how many poses exist."""

    trials: list
    chosen: Trial
    candidates: int
    max_tries: int

    @property
    def passed(self) -> bool:
        return self.chosen.passed

    def search_report(self) -> dict:
        return {"candidates": self.candidates, "tried": len(self.trials), "chosen": self.chosen.index,
                "passed": self.passed, "max_tries": self.max_tries, "rows": [t.row() for t in self.trials]}


def run_trials(spec, search: PoseSearch, inputs: DesignInputs, mu: float, max_tries: int = MAX_TRIES,
               max_builds: int | None = None, report: bool = True) -> Outcome:
    """The staged checks of the candidate poses in turn (module docstring): at most
    max_tries candidates, and at most max_builds of them built (None: no cap); report=False
    leaves out the figures that decide no check (engine.collide)."""
    trials = []
    for i in range(min(len(search.rows), max_tries)):  # each pose assembled only when tried
        trial = _trial(spec, i, search.pose(i, spec.floor_z, min_contact_z(spec)), inputs, mu, report)
        trials.append(trial)
        if trial.passed or (max_builds is not None and sum(t.build is not None for t in trials) >= max_builds):
            break
    chosen = next((t for t in trials if t.passed), None) or min(trials, key=lambda t: (-t.stage, len(t.failed),
                                                                                        t.index))
    return Outcome(trials=trials, chosen=chosen, candidates=len(search.rows), max_tries=max_tries)


def _trial(spec, index: int, pose: GripperPose, inputs: DesignInputs, mu: float, report: bool = True) -> Trial:
    """One candidate through the stages (stops at the first stage with a failing check)."""
    checks = {"closing_in_cone": cone_check(spec, pose)}
    if not checks["closing_in_cone"]["ok"]:
        return Trial(index, pose, STAGE_POSE, checks)
    seated = _seat(spec, pose)
    checks.update(_seated_checks(spec, seated, inputs, mu))
    trial = Trial(index, pose, STAGE_SEATED, checks, seated=seated)
    if trial.failed:
        return trial
    build = _build_at(spec, seated, inputs, mu, checks, report)
    return Trial(index, pose, STAGE_BUILT, build.checks, build=build, seated=seated)


def build_gripper(design, meshes: dict, template, mu: float, max_tries: int = MAX_TRIES,
                  loads: dict | None = None) -> GripperBuild:
    """Pose, fingers and every check for `design` on `meshes` ({part name: PartMesh}): the
    chosen trial of run_trials, built even when its stages stopped early.

    template: a store.templates.Template (its .spec, .name); mu: friction coefficient;
    loads: {part name: N} each part's load for the force balance (default 0)."""
    inputs = DesignInputs.of(design, meshes, loads)
    outcome = run_trials(template.spec, inputs.search(template.spec, mu), inputs, mu, max_tries)
    return full_build(template.spec, outcome, inputs, mu)


def full_build(spec, outcome: Outcome, inputs: DesignInputs, mu: float) -> GripperBuild:
    """The chosen trial's GripperBuild with every check (built now if it stopped early)."""
    trial = outcome.chosen
    build = trial.build
    if build is None or not build.complete:
        seated = trial.seated or _seat(spec, trial.pose)
        checks = {"closing_in_cone": cone_check(spec, trial.pose), **_seated_checks(spec, seated, inputs, mu, True)}
        build = _build_at(spec, seated, inputs, mu, checks)
    return GripperBuild(pose=build.pose, strokes=build.strokes, fingers=build.fingers, palm=build.palm,
                        parts=build.parts, checks=build.checks, slides=build.slides, search=outcome.search_report(),
                        flange_phase=build.flange_phase)


def cone_check(spec, pose: GripperPose) -> dict:
    """closing_in_cone: every closing direction within atan(mu) of every part's inward normal."""
    return {"ok": bool(pose.margin >= 0.0), "worst_angle_deg": math.degrees(float(pose.angles.max())),
            "friction_half_angle_deg": math.degrees(pose.alpha), "margin_deg": math.degrees(pose.margin),
            "angles_deg": np.degrees(pose.angles).tolist(), "free_directions": bool(spec.free_directions),
            "contact_push_azimuths_deg": _push_azimuths(pose).tolist()}


def _seat(spec, pose: GripperPose) -> tuple:
    """(seated pose, strokes (m,3), pad centres (3,3), pad radii (3,)) of a candidate."""
    openings = -pose.directions
    normals = pose.nominal_normals
    facing = np.einsum("kc,kc->k", normals, openings)
    for k in np.flatnonzero(facing < 0.05):
        off = math.degrees(math.acos(max(-1.0, min(1.0, float(facing[k])))))
        raise GripError(f"finger {k + 1}: its contact normal is {off:.0f} deg off its jaw's direction; "
                        "no finger of this template can hold that contact")
    pose, strokes, centres = seat_parts(pose, pose.nominal, normals, synchronized=spec.synchronized)
    return pose, strokes, centres, _pad_radii(spec, pose, centres, normals, strokes)


def _local(pose: GripperPose, strokes: np.ndarray) -> np.ndarray:
    """(m,3,3) the contacts with each finger's stroke taken out, p_Pk - s_Pk d_k."""
    return pose.points - strokes[..., None] * pose.directions[None]


def _seated_checks(spec, seated: tuple, inputs: DesignInputs, mu: float, every: bool = False) -> dict:
    """Stage b: travel, the pads' fit (the solid-free part of pads_on_contacts) and, for
    set-force actuators, the force balance (a linear program: only when the travel and the
    pads pass, unless every)."""
    pose, strokes, centres, radii = seated
    out = {"jaw_travel": travel_check(spec, strokes)}
    fit = collide.pad_fit(_local(pose, strokes), centres, pose.nominal_normals, radii, spec.contact_tol)
    out["pads_on_contacts"] = collide.pad_report(fit, radii, spec.contact_tol, None)
    if spec.actuator == "pneumatic" and (every or all(c["ok"] for c in out.values())):
        out["forces_balance"] = forces_check(spec, pose, inputs, mu)
    return out


def forces_check(spec, pose: GripperPose, inputs: DesignInputs, mu: float) -> dict:
    """forces_balance: set forces along the closing directions that hold every part (engine.forces)."""
    coms = np.einsum("pij,pj->pi", pose.transforms[:, :3, :3], inputs.coms) + pose.transforms[:, :3, 3]
    res = balance(pose.points, pose.normals, pose.directions, coms, mu, inputs.loads, spec.force_min,
                  spec.force_max, spec.equal_forces)
    return {"ok": res.ok, "equal_forces": res.equal_forces, "force_range_n": list(res.force_range_n),
            "forces_n": None if res.forces_n is None else res.forces_n.tolist(),
            "load_capacity_n": res.capacity_n, "required_load_n": res.required_n.tolist(),
            "closing_directions_net": res.unbalanced, "failing_parts": [inputs.names[p] for p in res.failing],
            "rule": "f_k . d_k = F_k (set force along the slide), f_k in the friction pyramid, sum f_k + load = 0 "
                    "and sum (p_k - c) x f_k = 0 for a load of load_capacity_n along each of +-x, +-y, +-z; "
                    "load_capacity_n / sqrt(3) >= each part's required load"}


def _build_at(spec, seated: tuple, inputs: DesignInputs, mu: float, checks: dict, report: bool = True) -> GripperBuild:
    """Stage c: the gripper solids for one seated candidate and every check."""
    pose, strokes, centres, radii = seated
    normals = pose.nominal_normals
    openings = -pose.directions
    parts = [_transform(s, t) for s, t in zip(inputs.solids, pose.transforms)]
    for p in parts:  # rotated once here: each finger's shifted copy is then a translation of it,
        p.num_vert()  # which manifold3d applies without rebuilding the part's collision tree
    # Finger k closed by strokes[P, k] onto part P: relative to the nominal finger the part
    # is shifted by that stroke along the finger's opening direction.
    rel = [[p.translate([float(s) * float(x) for x in openings[k]]) for p, s in zip(parts, strokes[:, k])]
           for k in range(3)]
    moved = [(h @ t[:3, :3].T + t[:3, 3], collide.Triangles(tri @ t[:3, :3].T + t[:3, 3]))
             for h, tri, t in zip(inputs.hull_points, inputs.triangles, pose.transforms)]
    seen = _seen(moved, strokes, openings)
    thick = _pad_thickness(spec, centres, normals, radii, rel, seen)
    fingers = [build_finger(spec, k, openings[k], centres[k], normals[k], rel[k], radii[k], thick[k],
                            _carve_names(inputs.names, pose.transforms, strokes[:, k], openings[k]),
                            part_tris=[t.tris for _, t in seen[k]])
               for k in range(3)]
    slides, palm, hull, phase = [], None, None, math.pi / 4
    if spec.slide is not None:
        slides = [slide_body(spec, f, float(strokes[:, f.index].max()) + spec.grip_reserve) for f in fingers]
        phase = flange_phase_for(spec, slides)
        palm = palm_plate(spec, slides=slides, flange_phase=phase) if report else None
        hull = palm_hull(spec, slides=slides, flange_phase=phase)
    elif spec.palm is not None:  # the checks read the palm's hull only; the plate is for export
        palm, hull = palm_plate(spec, openings) if report else None, palm_hull(spec, openings)
    solid = _solid_checks(spec, pose, strokes, fingers, hull, slides, parts, rel, report, moved)
    out = {k: (solid[k] if k in solid else checks[k]) for k in CHECK_ORDER if k in solid or k in checks}
    if slides:
        out["fingers_solid"]["flange_phase_deg"] = math.degrees(phase)
        out["fingers_solid"]["flange_bolts_under_slides"] = flange_bolts_covered(spec, slides, phase)
    return GripperBuild(pose=pose, strokes=strokes, fingers=fingers, palm=palm, parts=parts, checks=out,
                        slides=slides, complete=report, flange_phase=phase)


def _carve_names(names: list, transforms: np.ndarray, strokes: np.ndarray, opening: np.ndarray) -> list:
    """[(part name, (4,4) part frame -> gripper frame as the finger sees the part)]: the part's
    pose shifted by the finger's stroke on it along the finger's opening direction (_build_at)."""
    out = []
    for name, t, s in zip(names, transforms, strokes):
        shifted = np.array(t, dtype=np.float64)
        shifted[:3, 3] += float(s) * np.asarray(opening, dtype=np.float64)
        out.append((name, shifted))
    return out


def _transform(solid, t: np.ndarray):
    """A Manifold moved by a 4x4 column-vector transform."""
    return solid.transform(np.ascontiguousarray(t[:3, :4]))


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


def _seen(posed: list, strokes: np.ndarray, openings: np.ndarray) -> list:
    """[[(hull vertices, Triangles) per part] per finger]: the posed parts (gripper frame) as
    finger k closed on them sees them, each moved by its stroke along the opening direction."""
    return [[(h + s * openings[k], t.moved(s * openings[k])) for (h, t), s in zip(posed, strokes[:, k])]
            for k in range(3)]


def _pad_thickness(spec, centres: np.ndarray, normals: np.ndarray, radii: np.ndarray, rel: list,
                   seen: list | None = None) -> np.ndarray:
    """(3,) pad thickness per finger: the template's least thickness, grown (in PAD_STEP steps,
    up to pad_thickness_max) until the finger body, which starts NECK_SEAT of the pad's
    thickness behind its face, stays the clearance behind the deepest part (each part as the
    finger closed on it sees it: how far it reaches behind the pad face within the neck's
    footprint, the larger of the pad radius and the beam's half diagonal, plus the clearance).
    seen: the parts' hulls and meshes as each finger sees them (_seen): where an upper bound of
    the depth (collide.depth_bound) already needs no more than the least thickness, that is
    the answer without the probe's booleans; and as the thickness needed grows with the depth,
    a part whose bound needs no more than the least thickness cannot raise it, so only the
    other parts' depths are measured."""
    out = np.empty(3)
    for k in range(3):
        reach = max(float(radii[k]), math.hypot(spec.beam_width, spec.beam_thickness) / 2) + spec.clearance
        deep = range(len(rel[k]))
        if seen is not None:
            deep = [i for i, (h, t) in enumerate(seen[k]) if not _bound_needs_no_more(
                spec, collide.depth_bound(t, h, centres[k], normals[k], reach, PAD_PROBE))]
        if not deep:  # every part's bound needs no more: the least thickness
            out[k] = min(spec.pad_thickness, spec.pad_thickness_max)
            continue
        depth = max(_probe_depth(centres[k], normals[k], reach, rel[k][i], seen[k][i] if seen else None)
                    for i in deep)
        out[k] = min(max(_thickness_need(spec, depth), spec.pad_thickness), spec.pad_thickness_max)
    return out


def _probe_depth(centre: np.ndarray, normal: np.ndarray, reach: float, part, seen: tuple | None) -> float:
    """mm: how deep the part (its Manifold, and its hull vertices and collide.Triangles as the
    finger sees it, or None) reaches into the probe disc pad_disc(centre, normal, reach,
    PAD_PROBE), what collide.depth_into's boolean measures (its fallback when seen is None):
    engine.clipping.probe_depth on its triangles. That is exact where the part stays below
    the probe's far end; where its hull reaches past it, the far end's disc either meets the
    part's surface (then the clipped triangles reach the far end too), or lies wholly inside
    the part (its centre's winding number 1: the depth is the probe's length) or wholly
    outside it (the deepest point is on the surface again)."""
    if seen is None:
        return collide.depth_into(pad_disc(centre, normal, reach, PAD_PROBE), part, centre, normal)
    hull, mesh = seen
    top = probe_depth(mesh.tris, centre, normal, reach, PAD_PROBE, SEGMENTS)
    if float(((hull - centre) @ normal).max(initial=-math.inf)) < PAD_PROBE:
        return top
    far = np.asarray(centre, dtype=np.float64) + PAD_PROBE * np.asarray(normal, dtype=np.float64)
    return PAD_PROBE if abs(collide.winding(far, mesh.tris)) >= 0.5 else top


def _bound_needs_no_more(spec, bound: float) -> bool:
    """Whether a part whose depth behind a pad face is at most `bound` mm (collide.depth_bound)
    needs no more than the template's least pad thickness."""
    return bound < PAD_PROBE and _thickness_need(spec, bound) <= spec.pad_thickness


def _thickness_need(spec, depth: float) -> float:
    """mm: the pad thickness that keeps the body the clearance behind a part `depth` mm deep."""
    return math.ceil((depth + spec.clearance) / NECK_SEAT / PAD_STEP - 1e-9) * PAD_STEP


def _solid_checks(spec, pose, strokes, fingers, palm_hull, slides, parts, rel, report: bool = True,
                  posed: list | None = None) -> dict:
    """The checks that need the solids (docs/gripper.md; rules in engine.collide), each a
    dict with "ok"; palm_hull: the palm's convex hull (engine.palm.palm_hull) or None;
    posed: per posed part (its convex hull's vertices (h,3), its collide.Triangles), gripper
    frame, for engine.collide's separating-plane prefilter; report=False leaves out the
    figures that decide nothing."""
    checks = {}
    openings = -pose.directions
    posed = posed or [(None, None)] * len(parts)
    hull_pts, tris = [h for h, _ in posed], [t for _, t in posed]
    seen = (_seen(posed, strokes, openings) if posed[0][0] is not None else
            [[(None, None)] * len(posed)] * 3)  # as finger k closed on them sees them
    convex = [[collide.Convex(p) for p in f.pieces] for f in fingers]  # shared by every check below
    per_finger = [collide.check_closed([f], rel[f.index], travel=spec.stroke + strokes[:, f.index],
                                       clearance=spec.clearance, report=report, depth=not spec.carve,
                                       verts=[h for h, _ in seen[f.index]] if posed[0][0] is not None else None,
                                       tris=[t for _, t in seen[f.index]], convex=[convex[f.index]])
                  for f in fingers]
    checks["closed_contact_only_at_pads"] = closed = _merge_closed(per_finger)
    depth = None if spec.carve else closed["pad_depth_mm"]
    checks["pads_on_contacts"] = collide.check_pads(fingers, _local(pose, strokes), spec.contact_tol, depth)
    fixed = ([palm_hull] if palm_hull is not None else []) + [s.solid for s in slides]
    hull_pts = hull_pts if hull_pts[0] is not None else None
    approach = [collide.check_approach([f], parts, spec.stroke, report=report, verts=hull_pts,
                                       tris=tris if tris[0] is not None else None, convex=[convex[f.index]])
                for f in fingers]
    checks["open_approach_clear"] = _merge_approach(approach, collide.check_fixed(parts, fixed, verts=hull_pts)
                                                    if fixed else None)
    if spec.synchronized:
        squeeze = max(float(strokes.max()), 0.0)
        checks["fingers_apart"] = collide.check_apart(fingers, spec.stroke, closed_shift=-squeeze, report=report)
    else:
        ranges = [(-(float(strokes[:, k].max()) + spec.grip_reserve), spec.stroke) for k in range(3)]
        checks["fingers_apart"] = collide.check_apart_travel(fingers, ranges, [s.solid for s in slides], report=report,
                                                             convex=convex)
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
    pieces = [f.n_pieces if f.n_pieces is not None else len(f.solid.decompose()) for f in fingers]
    vols = [float(f.solid.volume()) for f in fingers]
    return {"ok": all(p == 1 for p in pieces) and all(v > 0 for v in vols), "pieces": pieces, "volume_mm3": vols}


def failed_checks(checks: dict, template_name: str = "") -> list[str]:
    """One clear phrase per failing check ("name: why"), in CHECK_ORDER."""
    def cone(c):
        if "pair_angle_deg" in c:  # decided by the 120-deg bound without a pose (buildable.cone_bound)
            text = (f"120-deg jaws cannot close inside the friction cones: contacts {c['contacts'][0]} and "
                    f"{c['contacts'][1]} of part {c['part']} push {c['pair_angle_deg']:.0f} deg apart, so some jaw "
                    f"closes at least {-c['margin_deg']:.1f} deg outside its cone")
        else:
            text = f"a jaw closes {-c['margin_deg']:.1f} deg outside its friction cone"
        if not c.get("free_directions", True):
            if "contact_push_azimuths_deg" in c:
                az = sorted(c["contact_push_azimuths_deg"])
                gaps = [(az[(i + 1) % 3] - az[i]) % 360.0 for i in range(3)]
                text += (f" ({template_name or 'this template'}'s jaws close along fixed directions 120 deg apart, "
                         f"while this design's contacts push along azimuths {az[0]:.0f}, {az[1]:.0f} and "
                         f"{az[2]:.0f} deg ({gaps[0]:.0f}, {gaps[1]:.0f} and {gaps[2]:.0f} deg apart); a template "
                         "with free directions, e.g. palm3, can hold it)")
            else:
                text += (f" ({template_name or 'this template'}'s jaws close along fixed directions 120 deg apart; "
                         "a template with free directions, e.g. palm3, can hold it)")
        return text

    def closed(c):
        if c["worst_body_overlap_mm3"] > c["tolerance_mm3"]:
            return f"a finger body cuts a part ({c['worst_body_overlap_mm3']:.3g} mm^3)"
        return (f"a finger body comes within {c['min_body_gap_mm']:.2f} mm of a part "
                f"(clearance {c['clearance_mm']:g} mm)")

    def travel(c):
        return (f"a part needs {c['travel_needed_mm']:.1f} mm of finger travel (stroke + closing + reserve) "
                f"but the template allows {c['travel_mm']:.1f} mm")

    def pads(c):
        text = (f"a contact misses its pad (in-plane {c['worst_in_plane_mm']:.2f} mm, rim margin "
                f"{c['worst_rim_margin_mm']:.2f} mm, normal {c['worst_normal_mm']:.2f} mm")
        return text + (f", landing {c['worst_landing_mm']:.2f} mm)" if "worst_landing_mm" in c else ")")

    def forces(c):
        who = ", ".join(c["failing_parts"]) or "every part at once"
        if c["forces_n"] is None:
            kind = "one set force for all three fingers" if c["equal_forces"] else "set forces"
            return (f"no {kind} in {c['force_range_n'][0]:g}..{c['force_range_n'][1]:g} N along the closing "
                    f"directions holds {who} in equilibrium (the closing directions sum to "
                    f"{c['closing_directions_net']:.2f} of one finger's force)")
        return (f"the set forces hold {c['load_capacity_n'] / math.sqrt(3):.2f} N in any direction, less than the "
                f"required {max(c['required_load_n']):.2f} N")

    words = {
        "closing_in_cone": cone,
        "closed_contact_only_at_pads": closed,
        "pads_on_contacts": pads,
        "jaw_travel": travel,
        "forces_balance": forces,
        "open_approach_clear": lambda c: f"open fingers hit a part on the approach ({c['worst_overlap_mm3']:.3g} mm^3)",
        "fingers_apart": lambda c: f"fingers hit each other ({c['worst_overlap_mm3']:.3g} mm^3)",
        "fingers_solid": lambda c: f"a finger falls apart into {max(c['pieces'])} pieces",
    }
    return [f"{k}: {words[k](checks[k])}" for k in CHECK_ORDER if k in checks and not checks[k]["ok"]]
