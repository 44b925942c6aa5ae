"""Finger solids for a posed design, built with manifold3d (DESIGN.md "Gripper model").

Each finger is a union of convex pieces, built in its jaw's frame (x radial outward
along the jaw's opening direction r_k, y = z x r_k tangential, z the gripper axis;
origin on the gripper axis) and then turned into the gripper frame:

- mount block: a box on the jaw (centric) or on the palm (palm), with blind bolt
  holes from its underside along the jaw line (the jaw interface);
- beam: a run along the block top out to radius R_out, a riser up to the contact
  height and a neck (convex hull of the riser end and a ring inside the pad);
- pad: a disc of radius pad_radius and thickness pad_thickness whose front face is
  centred on the nominal fingertip and faces the part (face normal -m_k, m_k the
  mean outward contact normal).

R_out is the smallest radius at which the riser clears every posed part by the
clearance (exactly, from the parts' intersection with the riser's corridor) and the
neck stays behind the pad's back face. The convex pieces are kept: collision
checks sweep them (engine.collide). Optionally the pads are carved by the posed
parts so they conform. Lengths mm, angles rad, arrays float64.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gripdesign.engine.errors import GripError

SEGMENTS = 48  # circular segments of pads and holes (deterministic tessellation)
NECK_GAP = 0.5  # mm between the pad's back face and the riser end (the neck bridges it)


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
class GripperSpec:
    """Geometry of one gripper template, code units (mm, rad). See templates/*.toml."""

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

    @property
    def base_z(self) -> float:
        """z (mm) of the mount blocks' underside: the mounting face, or the palm top."""
        return self.palm.thickness if self.palm is not None else 0.0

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
    centre and the outward contact normal m_k it faces; r_out: riser radius, mm.
    jaw_frame: (4,4) jaw interface frame -> gripper frame (origin at the block's
    underside centre, x radial, z up).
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


def manifold_module():
    """The manifold3d module, or GripError with the install hint."""
    try:
        import manifold3d
    except ImportError:
        raise GripError("finger solids need manifold3d: pip install manifold3d") from None
    return manifold3d


def to_manifold(vertices: np.ndarray, faces: np.ndarray, name: str = "mesh"):
    """manifold3d.Manifold of a closed, outward-wound mesh (vertices (nv,3) mm, faces (nf,3))."""
    m3 = manifold_module()
    mesh = m3.Mesh64(vert_properties=np.ascontiguousarray(vertices, dtype=np.float64),
                     tri_verts=np.ascontiguousarray(faces, dtype=np.uint64))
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
    m3 = manifold_module()
    pieces = solid.decompose()
    if len(pieces) <= 1:
        return solid
    keep = [p for p in pieces if p.volume() > min_volume]
    return m3.Manifold.batch_boolean(keep, m3.OpType.Add) if keep else solid


def _affine(rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """3x4 [R | t] for Manifold.transform."""
    return np.ascontiguousarray(np.hstack([rot, np.asarray(trans, dtype=np.float64)[:, None]]))


def _jaw_rotation(opening: np.ndarray) -> np.ndarray:
    """Rotation (3,3) jaw frame -> gripper frame: columns r, z x r, z."""
    z = np.array([0.0, 0.0, 1.0])
    return np.stack([opening, np.cross(z, opening), z], axis=1)


def _box(m3, centre, size):
    """Axis-aligned box (jaw frame) of size (3,) centred at centre (3,)."""
    return m3.Manifold.cube(list(map(float, size)), center=True).translate(list(map(float, centre)))


def _disc_frame(normal: np.ndarray) -> np.ndarray:
    """Rotation (3,3) whose third column is the unit normal (3,)."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, normal)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(normal, e1), normal], axis=1)


def mount_block(spec: GripperSpec):
    """(plain block, bolt holes) in the jaw frame, the block centred on x = jaw_radius.

    The holes are blind from the block's underside (the jaw face): tapped or heat-set
    insert holes for screws through the base jaw or the palm, so the beam above never
    blocks them. Subtract them after the union with the beam.
    """
    m3 = manifold_module()
    h = spec.block_height
    plain = _box(m3, (spec.jaw_radius, 0.0, spec.base_z + h / 2), (spec.block_length, spec.block_width, h))
    holes = []
    for i in range(spec.bolt_count):
        x = spec.jaw_radius + (i - (spec.bolt_count - 1) / 2.0) * spec.bolt_pitch
        shaft = m3.Manifold.cylinder(spec.bolt_depth + 1.0, spec.bolt_hole / 2, circular_segments=SEGMENTS)
        holes.append(shaft.translate([x, 0.0, spec.base_z - 1.0]))
    return plain, m3.Manifold.batch_boolean(holes, m3.OpType.Add)


def _corridor_reach(spec: GripperSpec, parts_local: list, tau: float, z_top: float) -> float:
    """Largest radius (mm, jaw frame x) any posed part reaches inside the riser's corridor
    |y - tau| <= beam_width/2 + clearance, z <= z_top + clearance; -inf when none does."""
    m3 = manifold_module()
    half = spec.beam_width / 2 + spec.clearance
    reach = -math.inf
    for part in parts_local:
        lo, hi = np.asarray(part.bounding_box()).reshape(2, 3)
        size = (hi[0] - lo[0] + 2.0, 2 * half, z_top + spec.clearance - lo[2] + 2.0)
        centre = ((hi[0] + lo[0]) / 2, tau, (z_top + spec.clearance + lo[2] - 2.0) / 2)
        cut = part ^ _box(m3, centre, size)
        if not cut.is_empty():
            reach = max(reach, float(np.asarray(cut.bounding_box()).reshape(2, 3)[1, 0]))
    return reach


def _riser_radius(spec: GripperSpec, q: np.ndarray, m: np.ndarray, reach: float, index: int) -> float:
    """R_out (mm): riser clear of the parts (reach) and every corner of the riser-end box
    behind the pad's back face (q, m jaw frame). GripError when m faces away from the jaw."""
    bt, bw = spec.beam_thickness, spec.beam_width
    if m[0] < 0.05:
        off = math.degrees(math.acos(max(-1.0, min(1.0, float(m[0])))))
        raise GripError(f"finger {index + 1}: its contact normal is {off:.0f} deg off its jaw's direction; "
                        "no finger of this template can hold that contact")
    corner = abs(m[0]) * bt / 2 + abs(m[1]) * bw / 2 + abs(m[2]) * bt / 2
    behind = q[0] + (spec.pad_thickness + corner + NECK_GAP) / m[0]
    clear = reach + spec.clearance + bt / 2
    return max(behind, clear)


def _beam(spec: GripperSpec, q: np.ndarray, m: np.ndarray, r_out: float) -> list:
    """Convex beam pieces (jaw frame): run along the block top, riser, neck to the pad back."""
    m3 = manifold_module()
    bt, bw = spec.beam_thickness, spec.beam_width
    top = spec.base_z + spec.block_height
    size = (bt, bw, bt)
    a = _box(m3, (spec.jaw_radius, 0.0, top - bt / 2), size)
    a2 = _box(m3, (r_out, q[1], top - bt / 2), size)
    e = _box(m3, (r_out, q[1], q[2]), size)
    frame = _disc_frame(m)
    ring = np.linspace(0.0, 2 * np.pi, SEGMENTS, endpoint=False)
    # the neck's base ring sits inside the pad (half its thickness deep, 2 % smaller) so the
    # union has no coincident faces
    back = q + 0.5 * spec.pad_thickness * m + 0.98 * spec.pad_radius * (
        np.cos(ring)[:, None] * frame[:, 0] + np.sin(ring)[:, None] * frame[:, 1])
    corners = np.asarray(e.to_mesh64().vert_properties)[:, :3]
    neck = m3.Manifold.hull_points(np.ascontiguousarray(np.vstack([corners, back])))
    return [m3.Manifold.batch_hull([a, a2]), m3.Manifold.batch_hull([a2, e]), neck]


def _pad(spec: GripperSpec, q: np.ndarray, m: np.ndarray):
    """Pad disc (jaw frame): front face centred on q, from q to q + pad_thickness m."""
    m3 = manifold_module()
    disc = m3.Manifold.cylinder(spec.pad_thickness, spec.pad_radius, circular_segments=SEGMENTS)
    return disc.transform(_affine(_disc_frame(m), q))


def build_finger(spec: GripperSpec, index: int, opening: np.ndarray, centre: np.ndarray,
                 normal: np.ndarray, parts: list) -> Finger:
    """Finger `index` (0..2) on the jaw opening along `opening` (3,) (gripper frame, z = 0).

    centre: (3,) nominal fingertip, normal: (3,) unit mean outward normal there (gripper
    frame, mm); parts: posed part Manifolds (gripper frame), used for the riser radius
    and, when spec.carve, to carve the pad.
    """
    m3 = manifold_module()
    rot = _jaw_rotation(opening)
    to_jaw = _affine(rot.T, np.zeros(3))
    q, m = rot.T @ centre, rot.T @ normal
    parts_local = [p.transform(to_jaw) for p in parts]
    r_out = _riser_radius(spec, q, m, _corridor_reach(spec, parts_local, q[1], q[2] + spec.beam_thickness / 2), index)
    plain, holes = mount_block(spec)
    beam = _beam(spec, q, m, r_out)
    pad = _pad(spec, q, m)
    to_grip = _affine(rot, np.zeros(3))
    body = (m3.Manifold.batch_boolean([plain, *beam], m3.OpType.Add) - holes).transform(to_grip)
    pad = pad.transform(to_grip)
    pieces = tuple(p.transform(to_grip) for p in (plain, *beam, _pad(spec, q, m)))
    touching = [p for p in parts if (pad ^ p).volume() > 0.0]
    cut = pad - m3.Manifold.batch_boolean(touching, m3.OpType.Add) if spec.carve and touching else pad
    solid = drop_slivers(body + cut)
    frame = np.eye(4)
    frame[:3, :3] = rot
    frame[:3, 3] = rot @ np.array([spec.jaw_radius, 0.0, spec.base_z])
    return Finger(index=index, pieces=pieces, body=body, pad=pad, solid=solid, opening=np.asarray(opening, float),
                  centre=np.asarray(centre, float), normal=np.asarray(normal, float), r_out=float(r_out),
                  jaw_frame=frame)


def palm_plate(spec: GripperSpec, openings: np.ndarray):
    """The palm (gripper frame) for spec.palm: a disc z in [0, t] with the flange's counterbored
    bolt holes on its pitch circle (first at 45 deg), a dowel pin hole between bolts 1 and 2, a
    centring spigot below z = 0, and under each finger foot (openings (3,3)) clearance holes
    counterbored from below for the screws that hold the feet (fitted before the flange)."""
    m3, p = manifold_module(), spec.palm
    seg = SEGMENTS
    plate = m3.Manifold.cylinder(p.thickness, p.radius, circular_segments=2 * seg)
    plate += m3.Manifold.cylinder(p.spigot_height, p.spigot / 2, circular_segments=2 * seg).translate(
        [0.0, 0.0, -p.spigot_height])
    cuts, r = [], p.flange_pcd / 2
    for i in range(p.flange_bolts):
        a = math.pi / 4 + 2 * math.pi * i / p.flange_bolts
        xy = [r * math.cos(a), r * math.sin(a)]
        cuts.append(m3.Manifold.cylinder(p.thickness + p.spigot_height + 2, p.flange_hole / 2,
                                         circular_segments=seg).translate([*xy, -p.spigot_height - 1]))
        cuts.append(m3.Manifold.cylinder(p.flange_counterbore_depth + 1, p.flange_counterbore / 2,
                                         circular_segments=seg).translate([*xy, p.thickness - p.flange_counterbore_depth]))
    a = math.pi / 4 + math.pi / p.flange_bolts
    cuts.append(m3.Manifold.cylinder(p.thickness / 2 + 1, p.pin / 2, circular_segments=seg).translate(
        [r * math.cos(a), r * math.sin(a), -1.0]))
    for opening in openings:
        for i in range(spec.bolt_count):
            x = (spec.jaw_radius + (i - (spec.bolt_count - 1) / 2.0) * spec.bolt_pitch) * opening
            cuts.append(m3.Manifold.cylinder(p.thickness + 2, p.foot_hole / 2, circular_segments=seg).translate(
                [x[0], x[1], -1.0]))
            cuts.append(m3.Manifold.cylinder(p.foot_counterbore_depth + 1, p.foot_counterbore / 2,
                                             circular_segments=seg).translate([x[0], x[1], -1.0]))
    return plate - m3.Manifold.batch_boolean(cuts, m3.OpType.Add)


def build_fingers(spec: GripperSpec, openings: np.ndarray, centres: np.ndarray, normals: np.ndarray,
                  parts: list) -> list[Finger]:
    """The three fingers: openings (3,3) unit radial opening directions r_k, centres (3,3)
    nominal fingertips, normals (3,3) mean outward normals, gripper frame mm; parts as
    in build_finger."""
    return [build_finger(spec, k, openings[k], centres[k], normals[k], parts) for k in range(3)]
