"""The palm and the body under the gripper (docs/design.md §8, "The gripper model"; docs/gripper.md).

The palm of a palm template: a plate on the robot flange with the flange's bolt pattern, a
centring spigot and the screws of the fingers' slides (engine.fingers.slide_body), as a
manifold3d solid (palm_plate), its convex hull for the collision checks (palm_hull) and CAD
primitives (palm_csg); the flange pattern's azimuth that keeps its bolts free of the slides
(flange_phase_for). The body drawn under a gripper: the robot flange or the bought centric
gripper's housing and base jaws (body_radius, centric_body). Lengths mm, angles rad, gripper
frame (z the gripper axis, the palm top at z = thickness).
"""
from __future__ import annotations

import math

import numpy as np

from gripdesign.engine import cad
from gripdesign.engine.fingers import SEGMENTS, GripperSpec, cylinder, manifold_module

FLANGE_RADIUS_PER_PCD = 0.63  # ISO 9409-1: a flange's outer diameter is about 1.26 x its pitch circle
HOUSING_HEIGHT = 1.0  # a centric gripper's housing height / its radius (nominal envelope, CAD only)


def _palm_layout(spec: GripperSpec, openings: np.ndarray | None, slides: list | None,
                 flange_phase: float) -> tuple:
    """(feet, cuts) of the palm: feet (n,2) the slide footprints' corners grown by palm_rim (None
    without slides); cuts [(name, x, y, z0, height, radius)] every hole and counterbore (mm)."""
    p = spec.palm
    feet, screws = None, []
    if slides:
        feet = []
        for s in slides:
            c = s.footprint.mean(axis=0)
            feet.append(c + (s.footprint - c) * (1.0 + 2 * spec.palm_rim
                                                 / np.linalg.norm(s.footprint - c, axis=1, keepdims=True)))
        feet = np.vstack(feet)
        screws = [b for s in slides for b in s.bolts]
    else:
        for opening in openings:
            for i in range(spec.bolt_count):
                screws.append((spec.jaw_radius + (i - (spec.bolt_count - 1) / 2.0) * spec.bolt_pitch) * opening[:2])
    cuts, r = [], p.flange_pcd / 2
    for i in range(p.flange_bolts):
        a = flange_phase + 2 * math.pi * i / p.flange_bolts
        x, y = r * math.cos(a), r * math.sin(a)
        cuts.append((f"flange bolt hole {i + 1}", x, y, -p.spigot_height - 1, p.thickness + p.spigot_height + 2,
                     p.flange_hole / 2))
        cuts.append((f"flange counterbore {i + 1}", x, y, p.thickness - p.flange_counterbore_depth,
                     p.flange_counterbore_depth + 1, p.flange_counterbore / 2))
    a = flange_phase + math.pi / p.flange_bolts
    cuts.append(("dowel pin hole", r * math.cos(a), r * math.sin(a), -1.0, p.thickness / 2 + 1, p.pin / 2))
    for i, xy in enumerate(screws):
        x, y = float(xy[0]), float(xy[1])
        cuts.append((f"foot screw hole {i + 1}", x, y, -1.0, p.thickness + 2, p.foot_hole / 2))
        cuts.append((f"foot counterbore {i + 1}", x, y, -1.0, p.foot_counterbore_depth + 1, p.foot_counterbore / 2))
    return feet, cuts


def palm_plate(spec: GripperSpec, openings: np.ndarray | None = None, slides: list | None = None,
               flange_phase: float = math.pi / 4):
    """The palm (gripper frame) for spec.palm: a plate z in [0, t] with the flange's counterbored
    bolt holes on its pitch circle (the first at azimuth flange_phase rad, default 45 deg), a
    dowel pin hole between bolts 1 and 2, a
    centring spigot below z = 0, and clearance holes counterbored from below for the screws that
    hold the fingers' feet (fitted before the flange). With `slides` the plate is the convex hull
    of the flange disc and every slide footprint grown by spec.palm_rim, and the screws sit under
    the slides' bolts; otherwise (openings (3,3)) a disc with the feet at jaw_radius."""
    m3 = manifold_module()
    outline, cuts = palm_parts(spec, openings, slides, flange_phase)
    holes = [cylinder(h, r, SEGMENTS).translate([x, y, z]) for x, y, z, h, r in cuts]
    return outline - m3.Manifold.batch_boolean(holes, m3.OpType.Add)


def palm_hull(spec: GripperSpec, openings: np.ndarray | None = None, slides: list | None = None,
              flange_phase: float = math.pi / 4):
    """The convex hull of palm_plate(...) (same arguments) without its holes' booleans.

    Exact: the holes only remove material, so hull(outline - holes) lies in hull(outline);
    and when no vertex of hull(outline) lies in a hole (each hole cylinder grown by 1e-6 mm:
    the tessellated hole lies inside its circle), every such vertex is a vertex of the drilled
    plate too, so both hulls are the convex hull of the same extreme points. Otherwise the
    drilled plate is built and its hull taken."""
    outline, cuts = palm_parts(spec, openings, slides, flange_phase)
    hull = outline.hull()
    verts = np.asarray(hull.to_mesh64().vert_properties)[:, :3]
    for x, y, z, h, r in cuts:
        inside = ((np.hypot(verts[:, 0] - x, verts[:, 1] - y) <= r + 1e-6)
                  & (verts[:, 2] >= z - 1e-6) & (verts[:, 2] <= z + h + 1e-6))
        if inside.any():
            return palm_plate(spec, openings, slides, flange_phase).hull()
    return hull


def palm_parts(spec: GripperSpec, openings: np.ndarray | None, slides: list | None,
               flange_phase: float) -> tuple:
    """(outline Manifold: plate and spigot, holes: [(x, y, z0, height, radius)] vertical
    cylinders, mm, gripper frame) of palm_plate."""
    m3, p = manifold_module(), spec.palm
    seg = SEGMENTS
    feet, cuts = _palm_layout(spec, openings, slides, flange_phase)
    plate = cylinder(p.thickness, p.radius, 2 * seg)
    if feet is not None:
        corners = np.vstack([np.column_stack([feet, np.zeros(len(feet))]),
                             np.column_stack([feet, np.full(len(feet), p.thickness)])])
        plate = m3.Manifold.batch_hull([plate, m3.Manifold.hull_points(np.ascontiguousarray(corners))])
    plate += cylinder(p.spigot_height, p.spigot / 2, 2 * seg).translate(
        [0.0, 0.0, -p.spigot_height])
    return plate, [tuple(float(v) for v in c[1:]) for c in cuts]


def palm_csg(spec: GripperSpec, openings: np.ndarray | None = None, slides: list | None = None,
             flange_phase: float = math.pi / 4) -> dict:
    """palm_plate as CAD primitives (engine.cad): the plate (the exact outline of the flange disc
    and the grown slide footprints, lines and arcs, extruded; a disc without slides) and the
    spigot, minus every hole and counterbore as a cylinder."""
    p, unit = spec.palm, np.eye(3)
    feet, cuts = _palm_layout(spec, openings, slides, flange_phase)
    if feet is not None:
        plate = cad.extrusion_node("palm plate", cad.disc_hull_outline(p.radius, feet), p.thickness, 0.0)
    else:
        plate = cad.cylinder_node("palm plate", p.radius, p.thickness, unit, np.zeros(3))
    spigot = cad.cylinder_node("centring spigot", p.spigot / 2, p.spigot_height, unit,
                               np.array([0.0, 0.0, -p.spigot_height]))
    holes = [cad.cylinder_node(name, radius, h, unit, np.array([x, y, z0])) for name, x, y, z0, h, radius in cuts]
    return cad.cut_node("palm", cad.fuse_node("plate and spigot", [plate, spigot]), holes)


def body_radius(spec: GripperSpec) -> float:
    """Radius (mm) of the body drawn under a gripper: a robot flange (ISO 9409-1: outer diameter
    ~ 1.26 x the pitch circle) below a palm, else the centric gripper's housing, reaching the
    mount blocks' outer ends at the open pose."""
    if spec.palm is not None:
        return FLANGE_RADIUS_PER_PCD * spec.palm.flange_pcd
    return spec.jaw_radius + spec.block_length / 2 + spec.stroke


def centric_body(spec: GripperSpec, fingers: list) -> list[dict]:
    """The bought centric gripper under the fingers as CAD primitives (a nominal envelope, not
    a vendor's drawing): [{name, kind, finger (base jaws: the finger it carries, 1-based),
    csg}] for base jaw 1..3, each a box block_length x block_width x block_height under its
    finger's mount block (its top face the jaw face, z = 0), and the housing, a cylinder of
    radius body_radius and HOUSING_HEIGHT x that below the jaws."""
    jaw = (spec.block_length, spec.block_width, spec.block_height)
    out = []
    for f in fingers:
        rot, at = f.jaw_frame[:3, :3], f.jaw_frame[:3, 3]
        lo = np.array([-jaw[0] / 2, -jaw[1] / 2, -jaw[2]])
        name = f"base jaw {f.index + 1}"
        out.append({"name": name, "kind": "base jaw", "finger": f.index + 1,
                    "csg": {"name": name, "box": list(jaw), "placement": cad.placement(rot, rot @ lo + at)}})
    radius = body_radius(spec)
    height = HOUSING_HEIGHT * radius
    out.append({"name": "housing", "kind": "housing",
                "csg": cad.cylinder_node("housing", radius, height, np.eye(3),
                                         np.array([0.0, 0.0, -spec.block_height - height]))})
    return out


def flange_bolts_covered(spec: GripperSpec, slides: list, flange_phase: float = math.pi / 4) -> list[int]:
    """Flange bolts (1-based, as palm_plate numbers them) whose counterbore a slide body
    covers (the palm must then be bolted to the flange before that slide is fitted)."""
    p = spec.palm
    frames = [_slide_frame(s) for s in slides]  # the same numbers for every bolt
    out = []
    for i in range(p.flange_bolts):
        a = flange_phase + 2 * math.pi * i / p.flange_bolts
        xy = p.flange_pcd / 2 * np.array([math.cos(a), math.sin(a)])
        for c, u, v, half in frames:
            d = np.abs([(xy - c) @ u, (xy - c) @ v]) - half
            if np.linalg.norm(np.maximum(d, 0.0)) < p.flange_counterbore / 2:
                out.append(i + 1)
                break
    return out


def _slide_frame(slide) -> tuple:
    """(centre (2,), unit long axis u (2,), unit cross axis v (2,), half sizes (2,)) of a slide's
    rectangular footprint (gripper xy, mm)."""
    f = slide.footprint
    u = (f[1] - f[0]) / np.linalg.norm(f[1] - f[0])
    return f.mean(axis=0), u, np.array([-u[1], u[0]]), np.linalg.norm([f[1] - f[0], f[2] - f[1]], axis=1) / 2


def flange_phase_for(spec: GripperSpec, slides: list, steps: int = 18) -> float:
    """The flange pattern's azimuth (rad): 45 deg, or the first of `steps` turns through one
    bolt pitch from there that leaves every flange bolt free of the slides (fewest covered
    when none does, earliest first)."""
    pitch = 2 * math.pi / spec.palm.flange_bolts
    best, fewest = None, math.inf
    for j in range(steps):  # the first phase with no bolt covered is the answer: none can beat it
        a = math.pi / 4 + pitch * j / steps
        n = len(flange_bolts_covered(spec, slides, a))
        if n < fewest:
            best, fewest = a, n
        if n == 0:
            break
    return best
