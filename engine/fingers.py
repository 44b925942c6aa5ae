"""Finger solids for a posed design, built with manifold3d (docs/design.md §8, "The gripper model").

Each finger is a union of convex pieces, built in its finger frame (x along the
finger's opening direction r_k, y = z x r_k, z the gripper axis) and then turned
into the gripper frame. For a centric gripper the frame's origin is on the
gripper axis (the jaw slides radially); for a palm it is the pad centre's
projection onto the mounting face, so the finger's closing line runs through
its pad centre (each finger has its own linear actuator, a "slide").

- mount block: a box on the jaw (centric) or on the slide's carriage (palm),
  with blind bolt holes from its underside along the jaw line (the jaw interface);
- beam: a run along the block top out to x = R_out (centric only: on a palm the
  block sits right under the riser), a riser up to the contact height and a neck
  (convex hull of the riser end and a ring inside the pad);
- pad: a disc of radius pad_radius and thickness pad_thickness whose front face is
  centred on the nominal fingertip and faces the part (face normal -m_k, m_k the
  mean outward contact normal).

R_out is the smallest x at which the riser clears every posed part by the
clearance (exactly, from the parts' triangles clipped to the riser's corridor:
engine.clipping) and the neck stays behind the pad's back face: the beam is routed
outward, behind the pad, around every part. The convex pieces are kept: collision
checks sweep them (engine.collide). Optionally the pads are carved by the posed parts
so they conform. Palm templates also get the fixed bodies of the slides (boxes on the
palm top); the palm plate spanning the flange and the slides is engine/palm.py. Lengths mm,
angles rad, arrays float64.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass

import numpy as np

from gripdesign.engine import cad
from gripdesign.engine.clipping import slab_reach
from gripdesign.engine.errors import GripError
from gripdesign.engine.vectors import cross, disc_frame

SEGMENTS = 48  # circular segments of pads and holes (deterministic tessellation)
NECK_GAP = 0.5  # mm between the pad's back face and the riser end (the neck bridges it)
NECK_SEAT = 0.9  # the neck's base ring lies at this fraction of the pad's thickness behind its face


@dataclass(frozen=True)
class PalmSpec:
    """A palm plate on a robot flange (ISO 9409-1 pattern); z in [0, thickness], mm."""

    radius: float
    thickness: float
    flange_pcd: float
    flange_bolts: int
    flange_hole: float
    flange_counterbore: float
    flange_counterbore_depth: float
    spigot: float  # centring spigot diameter below the mounting face
    spigot_height: float
    pin: float  # dowel pin hole diameter, on the pitch circle between two bolts
    foot_hole: float  # clearance holes for the finger-foot screws, from below
    foot_counterbore: float  # their counterbores in the underside (heads sit below the flange face)
    foot_counterbore_depth: float


@dataclass(frozen=True)
class SlideSpec:
    """A single-finger linear actuator (a mini slide) bolted onto the palm top, mm.

    Its fixed body is a box length x width x height whose long axis is the finger's
    closing line; its carriage (top face) carries the finger's mount block and travels
    `stroke` mm along that line. bolt_pitch: the two palm screws under the body, on its axis.
    """

    length: float
    width: float
    height: float
    stroke: float
    bolt_pitch: float


@dataclass(frozen=True)
class GripperSpec:
    """Geometry of one gripper template, code units (mm, rad). See templates/*.toml.

    travel: the actuator's whole travel per finger (the centric gripper's jaw stroke,
    or a palm slide's stroke); grip_reserve: travel kept past the grasp. pad_radius is
    the least pad radius; the generator may enlarge a pad up to pad_radius_max so that
    every part's contact lands on it, and thicken it up to pad_thickness_max so that the
    body behind it keeps the clearance from every part. actuator "pneumatic": each finger
    is pushed by a set force in [force_min, force_max] N (engine.forces checks that such
    forces hold every part); "position": the actuators hold their position.
    """

    kind: str  # "centric" | "palm"
    jaw_phase: float
    free_directions: bool
    stroke: float
    jaw_radius: float
    block_length: float
    block_width: float
    block_height: float
    bolt_count: int
    bolt_pitch: float
    bolt_hole: float  # blind hole diameter from the jaw face (tap drill or heat-set insert)
    bolt_depth: float
    beam_width: float
    beam_thickness: float
    pad_radius: float
    pad_thickness: float
    clearance: float
    contact_tol: float
    carve: bool
    palm: PalmSpec | None = None
    travel: float = math.inf
    grip_reserve: float = 0.0
    pad_radius_max: float = 0.0
    pad_thickness_max: float = 0.0
    slide: SlideSpec | None = None
    palm_rim: float = 4.0
    actuator: str = "position"  # "position" (holds its position) or "pneumatic" (a set force per finger)
    force_max: float = 0.0  # N: a finger's largest set force (pneumatic)
    force_min: float = 0.0  # N: its smallest set force
    equal_forces: bool = False  # one set force for all three fingers (one pressure regulator)

    @property
    def synchronized(self) -> bool:
        """Whether the three fingers close together by one amount (a centric gripper)."""
        return self.kind == "centric"

    @property
    def base_z(self) -> float:
        """z (mm) of the mount blocks' underside: the mounting face, or the palm top
        (plus the slides' height when the fingers ride on slides)."""
        if self.palm is None:
            return 0.0
        return self.palm.thickness + (self.slide.height if self.slide is not None else 0.0)

    @property
    def floor_z(self) -> float:
        """Lowest z (mm) a part may reach: the blocks' top plus the clearance."""
        return self.base_z + self.block_height + self.clearance

    @property
    def min_contact_z(self) -> float:
        """Lowest fingertip z (mm): the pad and the riser's end fit above the blocks."""
        return self.base_z + self.block_height + max(self.pad_radius, self.beam_thickness) + self.clearance


@dataclass(frozen=True)
class Finger:
    """One finger (gripper frame, closed pose), as manifold3d solids.

    pieces: convex pieces whose union is the uncarved finger (block without holes);
    body: block (with holes) + beam; pad: the pad disc; solid: the finished finger.
    opening: (3,) unit opening direction r_k; centre, normal: (3,) pad front-face
    centre and the outward contact normal m_k it faces; r_out: riser x in the finger
    frame, mm; pad_radius, pad_thickness: this finger's pad, mm; origin: (3,) the finger
    frame's origin (gripper frame, mm); block_x: the mount block centre's x there.
    jaw_frame: (4,4) jaw interface frame -> gripper frame (origin at the block's
    underside centre, x along r_k, z up).
    """

    index: int
    pieces: tuple
    body: object
    pad: object
    solid: object
    opening: np.ndarray
    centre: np.ndarray
    normal: np.ndarray
    r_out: float
    jaw_frame: np.ndarray
    pad_radius: float = 0.0
    origin: np.ndarray = None
    block_x: float = 0.0
    pad_thickness: float = 0.0
    n_pieces: int | None = None  # connected pieces of solid (counted when it was built)
    cad_inputs: tuple | None = None  # what _finger_csg needs (kept: the tree is made only for an export)

    @property
    def csg(self) -> dict | None:
        """The same finger as CAD primitives (engine.cad), gripper frame; None when unknown."""
        return None if self.cad_inputs is None else _finger_csg(*self.cad_inputs)


def manifold_module():
    """The manifold3d module, or GripError with the install hint."""
    try:
        import manifold3d
    except ImportError:
        raise GripError("finger solids need manifold3d: pip install manifold3d") from None
    return manifold3d


def single_thread_pool() -> None:
    """Start manifold3d's thread pool (oneTBB) with one thread, if it has not started: oneTBB
    sizes its pool once, by the CPUs this thread may run on when it first runs, so one tiny
    boolean runs with this thread pinned to one CPU, and the pin is then lifted. For a process
    that judges designs beside another one (workflows.checkpool): the pool's idle worker would
    spin on the core the other process needs, for booleans too small to gain from it. No-op
    where the OS has no affinity call."""
    if not hasattr(os, "sched_setaffinity"):
        return
    allowed = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(allowed)})
    try:
        cube = manifold_module().Manifold.cube([1.0, 1.0, 1.0])
        (cube - cube.translate([0.5, 0.0, 0.0])).volume()
    finally:
        os.sched_setaffinity(0, allowed)


def cylinder(height: float, radius: float, segments: int, radius_top: float | None = None):
    """manifold3d's cylinder (base disc on the origin, axis +z; mm) with ``segments`` chords around.

    The segment count goes in by position: manifold3d 3 calls it ``circular_segments``, 4 ``quality``.
    Made anew each time: a cylinder kept and reused carries manifold3d's same mesh id into every
    boolean, which orders the result's triangles differently, so an export's STL bytes would
    depend on what the process built before (tests/test_export.py, determinism)."""
    top = radius if radius_top is None else radius_top
    return manifold_module().Manifold.cylinder(float(height), float(radius), float(top), int(segments))


def sphere(radius: float, segments: int):
    """manifold3d's sphere on the origin (mm) with ``segments`` chords per great circle (by position, as
    ``cylinder``)."""
    return manifold_module().Manifold.sphere(float(radius), int(segments))


def to_manifold(vertices: np.ndarray, faces: np.ndarray, name: str = "mesh"):
    """manifold3d.Manifold of a closed, outward-wound mesh (vertices (nv,3) mm, faces (nf,3))."""
    m3 = manifold_module()
    # copies: the arrays may be read-only (frozen PartMesh), which manifold3d refuses
    mesh = m3.Mesh64(vert_properties=np.array(vertices, dtype=np.float64, order="C", copy=True),
                     tri_verts=np.array(faces, dtype=np.uint64, order="C", copy=True))
    solid = m3.Manifold(mesh)
    if solid.status() != m3.Error.NoError or solid.is_empty():
        raise GripError(f"part {name} is not a closed manifold mesh ({solid.status().name}); "
                        "collision checks and carving need a watertight part")
    return solid


def to_arrays(solid) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (nv,3) f8 mm, faces (nf,3) i8 outward) of a Manifold."""
    mesh = solid.to_mesh64()
    verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3].copy()
    return verts, np.asarray(mesh.tri_verts, dtype=np.int64).copy()


def drop_slivers(solid, min_volume: float = 1e-6):
    """The solid without the zero-volume shells a boolean can leave (volume <= min_volume mm^3)."""
    return drop_slivers_counted(solid, min_volume)[0]


def drop_slivers_counted(solid, min_volume: float = 1e-6) -> tuple:
    """(drop_slivers(solid), how many connected pieces it has): the pieces are disjoint, so
    their union decomposes into exactly the pieces kept."""
    m3 = manifold_module()
    pieces = solid.decompose()
    if len(pieces) <= 1:
        return solid, len(pieces)
    keep = [p for p in pieces if p.volume() > min_volume]
    if not keep:
        return solid, len(pieces)
    return m3.Manifold.batch_boolean(keep, m3.OpType.Add), len(keep)


def _boxes_meet(a, b) -> bool:
    """Whether the bounding boxes of two Manifolds meet (else the solids cannot)."""
    lo_a, hi_a = np.asarray(a.bounding_box()).reshape(2, 3)
    lo_b, hi_b = np.asarray(b.bounding_box()).reshape(2, 3)
    return bool((lo_a <= hi_b).all() and (lo_b <= hi_a).all())


def _affine(rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """3x4 [R | t] for Manifold.transform."""
    return np.ascontiguousarray(np.hstack([rot, np.asarray(trans, dtype=np.float64)[:, None]]))


def _jaw_rotation(opening: np.ndarray) -> np.ndarray:
    """Rotation (3,3) jaw frame -> gripper frame: columns r, z x r, z."""
    z = np.array([0.0, 0.0, 1.0])
    return np.stack([opening, cross(z, opening), z], axis=1)


def _box(m3, centre, size):
    """Axis-aligned box (jaw frame) of size (3,) centred at centre (3,)."""
    return m3.Manifold.cube(list(map(float, size)), center=True).translate(list(map(float, centre)))


def _bolt_holes(spec: GripperSpec, x0: float) -> list[tuple[float, float, float, float]]:
    """[(x, z0, height, radius)] of the block's blind bolt holes (finger frame, mm): on the jaw
    line around x0, from 1 mm below the block's underside."""
    return [(x0 + (i - (spec.bolt_count - 1) / 2.0) * spec.bolt_pitch, spec.base_z - 1.0, spec.bolt_depth + 1.0,
             spec.bolt_hole / 2) for i in range(spec.bolt_count)]


def mount_block(spec: GripperSpec, block_x: float | None = None):
    """(plain block, bolt holes) in the finger frame, the block centred on x = block_x
    (default: the template's jaw_radius).

    The holes are blind from the block's underside (the jaw face or the slide's carriage):
    tapped or heat-set insert holes for screws through the base jaw or the carriage, so the
    beam above never blocks them. Subtract them after the union with the beam.
    """
    m3 = manifold_module()
    h = spec.block_height
    x0 = spec.jaw_radius if block_x is None else float(block_x)
    plain = _box(m3, (x0, 0.0, spec.base_z + h / 2), (spec.block_length, spec.block_width, h))
    holes = [cylinder(height, radius, SEGMENTS).translate([x, 0.0, z0])
             for x, z0, height, radius in _bolt_holes(spec, x0)]
    return plain, m3.Manifold.batch_boolean(holes, m3.OpType.Add)


def _corridor_reach(spec: GripperSpec, tris_local: np.ndarray, tau: float, z_top: float) -> float:
    """Largest x (mm, finger frame) any posed part reaches inside the riser's corridor
    |y - tau| <= beam_width/2 + clearance, z <= z_top + clearance; -inf when none does.
    tris_local: the posed parts' closed meshes' triangles (T,3,3) together, finger frame (the
    reach is on the surface: engine.clipping)."""
    half = spec.beam_width / 2 + spec.clearance
    return slab_reach(tris_local, tau - half, tau + half, z_top + spec.clearance)


def _riser_radius(spec: GripperSpec, q: np.ndarray, m: np.ndarray, reach: float, index: int) -> float:
    """R_out (mm): riser clear of the parts (reach) and every corner of the riser-end box
    behind the pad's back face (q, m finger frame). GripError when m faces away from the jaw."""
    bt, bw = spec.beam_thickness, spec.beam_width
    if m[0] < 0.05:
        off = math.degrees(math.acos(max(-1.0, min(1.0, float(m[0])))))
        raise GripError(f"finger {index + 1}: its contact normal is {off:.0f} deg off its jaw's direction; "
                        "no finger of this template can hold that contact")
    corner = abs(m[0]) * bt / 2 + abs(m[1]) * bw / 2 + abs(m[2]) * bt / 2
    behind = q[0] + (spec.pad_thickness + corner + NECK_GAP) / m[0]
    clear = reach + spec.clearance + bt / 2
    return max(behind, clear)


def _beam(spec: GripperSpec, q: np.ndarray, m: np.ndarray, r_out: float, block_x: float,
          pad_radius: float) -> list:
    """Convex beam pieces (finger frame): run along the block top (when the block is not
    under the riser), riser, neck to the pad back."""
    m3 = manifold_module()
    bt, bw = spec.beam_thickness, spec.beam_width
    top = spec.base_z + spec.block_height
    size = (bt, bw, bt)
    a = _box(m3, (block_x, 0.0, top - bt / 2), size)
    a2 = _box(m3, (r_out, q[1], top - bt / 2), size)
    e = _box(m3, (r_out, q[1], q[2]), size)
    frame = disc_frame(m)
    ring = np.linspace(0.0, 2 * np.pi, SEGMENTS, endpoint=False)
    # the neck's base ring sits just inside the pad's back face (NECK_SEAT of its thickness deep,
    # 2 % smaller) so the union has no coincident faces and the pad's whole thickness is free
    # to be carved (or to give way) in front of the body
    back = q + NECK_SEAT * spec.pad_thickness * m + 0.98 * pad_radius * (
        np.cos(ring)[:, None] * frame[:, 0] + np.sin(ring)[:, None] * frame[:, 1])
    corners = np.asarray(e.to_mesh64().vert_properties)[:, :3]
    neck = m3.Manifold.hull_points(np.ascontiguousarray(np.vstack([corners, back])))
    run = [m3.Manifold.batch_hull([a, a2])] if abs(block_x - r_out) > 1e-9 or abs(q[1]) > 1e-9 else []
    return [*run, m3.Manifold.batch_hull([a2, e]), neck]


def pad_disc(centre: np.ndarray, normal: np.ndarray, radius: float, thickness: float):
    """A pad-shaped disc (any frame): front face of `radius` centred on centre (3,), the disc
    running `thickness` mm from there along the unit normal (3,)."""
    disc = cylinder(thickness, radius, SEGMENTS)
    return disc.transform(_affine(disc_frame(np.asarray(normal, dtype=np.float64)), centre))


def finger_origin(spec: GripperSpec, centre: np.ndarray) -> np.ndarray:
    """The finger frame's origin (3,) (gripper frame, mm): the gripper axis for a centric
    gripper; the pad centre's projection onto the mounting face (z = 0) for a palm."""
    if spec.synchronized:
        return np.zeros(3)
    return np.array([float(centre[0]), float(centre[1]), 0.0])


def build_finger(spec: GripperSpec, index: int, opening: np.ndarray, centre: np.ndarray,
                 normal: np.ndarray, parts: list, pad_radius: float | None = None,
                 pad_thickness: float | None = None, carve_parts: list | None = None, *,
                 part_tris: list) -> Finger:
    """Finger `index` (0..2) closing along -`opening` (3,) (gripper frame, z = 0).

    centre: (3,) nominal fingertip, normal: (3,) unit mean outward normal there (gripper
    frame, mm); parts: posed part Manifolds as this finger sees them (gripper frame), used,
    when spec.carve, to carve the pad; pad_radius, pad_thickness:
    this finger's pad, mm (default: the template's); carve_parts: [(part name, transform
    (4,4) part frame -> gripper frame)] saying where each of `parts` comes from, named in the
    finger's CAD tree (Finger.csg; default "part 1", ... with unit transforms); part_tris:
    the same parts' closed meshes as triangles (T,3,3), gripper frame, for the riser's corridor.
    """
    m3 = manifold_module()
    spec = dataclasses.replace(spec, pad_radius=spec.pad_radius if pad_radius is None else float(pad_radius),
                               pad_thickness=spec.pad_thickness if pad_thickness is None else float(pad_thickness))
    radius = spec.pad_radius
    rot = _jaw_rotation(opening)
    origin = finger_origin(spec, centre)
    q, m = rot.T @ (centre - origin), rot.T @ normal
    flat = np.concatenate(part_tris).reshape(-1, 3) if part_tris else np.zeros((0, 3))
    tris_local = ((flat - origin) @ rot).reshape(-1, 3, 3)  # rot.T (x - origin): the finger frame
    z_top = q[2] + max(spec.beam_thickness / 2, radius)
    r_out = _riser_radius(spec, q, m, _corridor_reach(spec, tris_local, q[1], z_top), index)
    block_x = spec.jaw_radius if spec.synchronized else r_out
    plain, holes = mount_block(spec, block_x)
    beam = _beam(spec, q, m, r_out, block_x, radius)
    to_grip = _affine(rot, origin)
    body = (m3.Manifold.batch_boolean([plain, *beam], m3.OpType.Add) - holes).transform(to_grip)
    pad = pad_disc(q, m, radius, spec.pad_thickness).transform(to_grip)
    pieces = tuple(p.transform(to_grip) for p in (plain, *beam)) + (pad,)
    cut, carved = pad, []
    if spec.carve:  # pad - (A u B u C) as ((pad - A) - B) - C: each boolean meets only the pad's region
        for i, p in enumerate(parts):
            if _boxes_meet(cut, p):
                cut = cut - p
                carved.append(i)
    solid, n_pieces = drop_slivers_counted(body + cut)
    frame = np.eye(4)
    frame[:3, :3] = rot
    frame[:3, 3] = origin + rot @ np.array([block_x, 0.0, spec.base_z])
    names = carve_parts or [(f"part {i + 1}", np.eye(4)) for i in range(len(parts))]
    cad_inputs = (spec, index, (rot, origin), (plain, beam, block_x), (q, m), [names[i] for i in carved])
    return Finger(index=index, pieces=pieces, body=body, pad=pad, solid=solid, opening=np.asarray(opening, float),
                  centre=np.asarray(centre, float), normal=np.asarray(normal, float), r_out=float(r_out),
                  jaw_frame=frame, pad_radius=radius, origin=origin, block_x=float(block_x),
                  pad_thickness=spec.pad_thickness, n_pieces=n_pieces, cad_inputs=cad_inputs)


def _finger_csg(spec: GripperSpec, index: int, frame: tuple, body: tuple, tip: tuple, carved: list) -> dict:
    """The finger as CAD primitives (engine.cad): ((block + run + riser + neck) - bolt holes)
    + (pad - the parts that carve it). frame: (rot, origin) finger frame -> gripper frame;
    body: (plain block, beam pieces [run?, riser, neck], block x) in the finger frame; tip: (q,
    m) pad centre and normal in the finger frame; carved: [(part name, transform)]."""
    rot, origin = frame
    plain, beam, block_x = body
    q, m = tip
    grip = lambda solid: solid.transform(_affine(rot, origin))  # noqa: E731
    holes = [cad.cylinder_node(f"bolt hole {i + 1}", r, h, rot, rot @ np.array([x, 0.0, z0]) + origin)
             for i, (x, z0, h, r) in enumerate(_bolt_holes(spec, block_x))]
    pieces = [cad.box_node("mount block", plain, rot, origin)]
    pieces += [cad.polyhedron_node("beam run", np.asarray(grip(p).to_mesh64().vert_properties)[:, :3])
               for p in beam[:-2]]
    pieces.append(cad.box_node("riser", beam[-2], rot, origin))
    pieces.append(cad.polyhedron_node("neck", np.asarray(grip(beam[-1]).to_mesh64().vert_properties)[:, :3]))
    pad = cad.cylinder_node("pad", spec.pad_radius, spec.pad_thickness, rot @ disc_frame(m), rot @ q + origin)
    body_node = cad.cut_node("finger body", cad.fuse_node("block and beam", pieces), holes)
    return cad.fuse_node(f"finger {index + 1}", [body_node, cad.carve_node("carved pad", pad, carved)])


@dataclass(frozen=True)
class Slide:
    """The fixed body of finger k's slide (gripper frame): solid (a box Manifold),
    footprint (4,2) its corners on the palm top (mm), bolts (n,2) its palm screws (mm),
    span (2,) the carriage travel it must offer, as x range of the block centre in the
    finger frame (closed-most, open), mm."""

    index: int
    solid: object
    footprint: np.ndarray
    bolts: np.ndarray
    span: tuple
    csg: dict | None = None  # the body as a CAD box (engine.cad), gripper frame


def slide_body(spec: GripperSpec, finger: Finger, closed_most: float) -> Slide:
    """Finger `finger`'s slide body: a box of spec.slide's size on the palm top, on the
    finger's closing line. Its inner end (toward the part) is flush with the mount block's
    inner end at the most closed grasp (the block closed_most mm past its nominal x, grip
    reserve included) and it runs outward from there, so the carriage stays on it up to the
    open pose (stroke mm back) whenever block_length + closed_most + stroke <= its length
    (the template's rules and the travel check guarantee it)."""
    m3, s = manifold_module(), spec.slide
    lo = finger.block_x - closed_most
    hi = finger.block_x + spec.stroke
    inner = lo - spec.block_length / 2
    mid = inner + s.length / 2
    z0 = spec.palm.thickness
    box = _box(m3, (mid, 0.0, z0 + s.height / 2), (s.length, s.width, s.height))
    rot = _jaw_rotation(finger.opening)
    to_grip = _affine(rot, finger.origin)
    signs = ((-1, -1), (1, -1), (1, 1), (-1, 1))
    corners = np.array([[mid + a * s.length / 2, b * s.width / 2, 0.0] for a, b in signs])
    bolts = np.array([[mid + a * s.bolt_pitch / 2, 0.0, 0.0] for a in (-1, 1)])
    to_xy = lambda pts: (pts @ rot.T + finger.origin)[:, :2]  # noqa: E731
    return Slide(index=finger.index, solid=box.transform(to_grip), footprint=to_xy(corners), bolts=to_xy(bolts),
                 span=(float(lo), float(hi)), csg=cad.box_node(f"slide {finger.index + 1}", box, rot, finger.origin))
