"""Regenerate the example parts shipped in ``gripdesign.examples``.

Usage::

    python examples/generate.py            # rewrite every example file here
    python examples/generate.py --check    # exit 1 if a shipped file differs
    python examples/generate.py --out DIR  # write (or check) into DIR instead

Every part is a closed, watertight, single-body solid in millimetres with
outward winding, modelled procedurally: revolved profiles and swept sections
are built directly as numpy meshes, and the booleans (the handset's union,
the bracket's and flange's holes) run in manifold3d. The output is byte for
byte the same on every run: vertices are quantised to ``QUANTUM`` mm, then
vertices and faces are put in a canonical order, binary STL headers are fixed
text, and the STEP writer uses fixed number formats and a fixed time stamp.

The paper's three parts (Sintov & Shapiro: phone handset, bottle, banana) are
STL; ``bracket.stl`` and ``flange.step`` are machined-looking parts, the
flange as STEP (AP214, polyhedral B-rep written by :func:`step_bytes`) so the
STEP import path is exercised. Sizes and triangle counts: ``README.md``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import manifold3d
import numpy as np

HERE = Path(__file__).resolve().parent
HANDLE_ARC = (200.0, 0.40)  # mm, rad: the handset grip's centreline arc
CUP_ANGLE = 0.35  # rad: where the handset's cups sit on that arc
BANANA_ARC = (120.0, 0.70)  # mm, rad: the banana's centreline arc
BOTTLE = (32.0, 90.0, 160.0)  # mm: body radius, top of the straight body, height
QUANTUM = 1e-4  # mm; vertex coordinates are rounded to this grid
STEP_TIME_STAMP = "2024-01-01T00:00:00"  # fixed: no clock in the output

Mesh = tuple[np.ndarray, np.ndarray]  # vertices (n, 3) f8 mm, faces (m, 3) i8


# ---------------------------------------------------------------- primitives
def revolve(profile: np.ndarray, segments: int) -> Mesh:
    """Solid of revolution about +z of an (r, z) profile, mm.

    ``profile`` (m, 2) f8 lists (r, z) counterclockwise in the (r, z)
    half-plane seen with r to the right and z up: either an open polyline
    whose first and last points lie on the axis (r = 0, they become poles),
    or a closed loop with every r > 0 (a ring solid, e.g. a bored flange).
    Returns the watertight mesh with ``segments`` sectors, outward winding.
    """
    prof = np.asarray(profile, dtype=np.float64)
    poles = prof[0, 0] == 0.0 and prof[-1, 0] == 0.0
    rings = prof[1:-1] if poles else prof
    ang = 2.0 * np.pi * np.arange(segments) / segments
    c, s = np.cos(ang), np.sin(ang)
    verts = [np.stack([np.outer(rings[:, 0], c).ravel(),
                       np.outer(rings[:, 0], s).ravel(),
                       np.repeat(rings[:, 1], segments)], axis=1)]
    nr, i = len(rings), np.arange(segments)
    j = (i + 1) % segments
    faces = []
    pairs = [(k, k + 1) for k in range(nr - 1)] + ([] if poles else [(nr - 1, 0)])
    for a, b in pairs:  # quad between ring a (lower in profile order) and ring b
        qa, qb = a * segments, b * segments
        faces.append(np.stack([qa + i, qa + j, qb + j], axis=1))
        faces.append(np.stack([qa + i, qb + j, qb + i], axis=1))
    if poles:
        bottom, top = nr * segments, nr * segments + 1
        verts.append(np.array([[0.0, 0.0, prof[0, 1]], [0.0, 0.0, prof[-1, 1]]]))
        faces.append(np.stack([np.full(segments, bottom), j, i], axis=1))
        last = (nr - 1) * segments
        faces.append(np.stack([np.full(segments, top), last + i, last + j], axis=1))
    return orient_outward(np.concatenate(verts), np.concatenate(faces))


def sweep(centres: np.ndarray, frames: np.ndarray, rings: np.ndarray,
          tips: np.ndarray) -> Mesh:
    """Tube through m section rings along a centreline, capped by two fans.

    ``centres`` (m, 3) mm; ``frames`` (m, 2, 3) the two unit axes (u, v) of
    each section plane; ``rings`` (m, k, 2) the section outline in (u, v)
    coordinates, mm, same winding at every station; ``tips`` (2, 3) mm the
    apex of the start and end cap fans. Returns the mesh, outward winding.
    """
    m, k = rings.shape[:2]
    pts = (centres[:, None, :] + rings[:, :, :1] * frames[:, None, 0, :]
           + rings[:, :, 1:] * frames[:, None, 1, :]).reshape(m * k, 3)
    i = np.arange(k)
    j = (i + 1) % k
    faces = []
    for a in range(m - 1):
        qa, qb = a * k, (a + 1) * k
        faces.append(np.stack([qa + i, qa + j, qb + j], axis=1))
        faces.append(np.stack([qa + i, qb + j, qb + i], axis=1))
    start, end = m * k, m * k + 1
    faces.append(np.stack([np.full(k, start), j, i], axis=1))
    faces.append(np.stack([np.full(k, end), (m - 1) * k + i, (m - 1) * k + j], axis=1))
    return orient_outward(np.concatenate([pts, tips]), np.concatenate(faces))


def arc_path(radius: float, half_angle: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Centreline on a circular arc in the x-z plane, bulging toward +z.

    Returns ``centres`` (n, 3) mm (chord on z = 0, symmetric about x = 0) and
    ``frames`` (n, 2, 3): u = the arc's outward normal (in x-z), v = +y.
    """
    t = np.linspace(-half_angle, half_angle, n)
    centres = np.stack([radius * np.sin(t), np.zeros(n),
                        radius * (np.cos(t) - np.cos(half_angle))], axis=1)
    u = np.stack([np.sin(t), np.zeros(n), np.cos(t)], axis=1)
    v = np.broadcast_to([0.0, 1.0, 0.0], (n, 3))
    return centres, np.stack([u, v], axis=1)


def arc_tangent(t: float) -> np.ndarray:
    """Unit tangent (3,) of :func:`arc_path`'s centreline at angle t (rad)."""
    return np.array([np.cos(t), 0.0, -np.sin(t)])


def rounded_rect(width: float, height: float, radius: float, per_corner: int) -> np.ndarray:
    """Counterclockwise outline (k, 2) mm of a rounded rectangle centred at 0."""
    cx, cy = width / 2 - radius, height / 2 - radius
    out = []
    for q, (sx, sy) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
        a = np.pi / 2 * (q + np.linspace(0.0, 1.0, per_corner))
        out.append(np.stack([sx * cx + radius * np.cos(a),
                             sy * cy + radius * np.sin(a)], axis=1))
    return np.concatenate(out)


def signed_volume(verts: np.ndarray, faces: np.ndarray) -> float:
    """Volume mm^3 by the divergence theorem (> 0 for outward winding)."""
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)


def orient_outward(verts: np.ndarray, faces: np.ndarray) -> Mesh:
    """Flip every face when the (consistently wound) mesh encloses < 0."""
    faces = np.asarray(faces, dtype=np.int64)
    if signed_volume(verts, faces) < 0:
        faces = faces[:, ::-1]
    return np.asarray(verts, dtype=np.float64), np.ascontiguousarray(faces)


def canonical(verts: np.ndarray, faces: np.ndarray) -> Mesh:
    """Quantise to QUANTUM mm and sort vertices and faces into a fixed order.

    Vertices go in lexicographic (x, y, z) order; each face is rotated to
    start at its smallest index (winding kept), then faces are sorted. Raises
    ValueError when quantising merges vertices or leaves the mesh open.
    """
    q = np.round(np.asarray(verts) / QUANTUM) * QUANTUM + 0.0  # + 0.0: no -0.0
    order = np.lexsort((q[:, 2], q[:, 1], q[:, 0]))
    rank = np.empty(len(q), dtype=np.int64)
    rank[order] = np.arange(len(q))
    f = rank[np.asarray(faces)]
    f = np.take_along_axis(f, (np.argmin(f, axis=1)[:, None] + np.arange(3)) % 3, axis=1)
    f = f[np.lexsort((f[:, 2], f[:, 1], f[:, 0]))]
    v = q[order]
    if len(np.unique(v, axis=0)) != len(v):
        raise ValueError("quantising merged vertices")
    check_closed(f)
    return v, f


def check_closed(faces: np.ndarray) -> None:
    """Raise ValueError unless every directed edge has exactly one reverse twin."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    fwd = np.unique(e, axis=0)
    if len(fwd) != len(e):
        raise ValueError("a directed edge is used twice (not an oriented 2-manifold)")
    back = np.unique(e[:, ::-1], axis=0)
    if not np.array_equal(fwd, back):
        raise ValueError("the mesh has open edges")


# ------------------------------------------------------------- manifold CSG
def to_manifold(mesh: Mesh) -> manifold3d.Manifold:
    """A manifold3d solid from (vertices (n, 3) mm, faces (m, 3) outward); float32 inside."""
    verts, faces = mesh
    solid = manifold3d.Manifold(manifold3d.Mesh(
        vert_properties=np.ascontiguousarray(verts, dtype=np.float32),
        tri_verts=np.ascontiguousarray(faces, dtype=np.uint32)))
    if solid.is_empty():
        raise ValueError(f"manifold3d rejected a primitive: {solid.status()}")
    return solid


def from_manifold(solid: manifold3d.Manifold) -> Mesh:
    """(vertices (n, 3) f8 mm, faces (m, 3) i8 outward) of a manifold3d solid."""
    out = solid.to_mesh()
    verts = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    return orient_outward(verts, np.asarray(out.tri_verts, dtype=np.int64))


def _box(lo, hi) -> manifold3d.Manifold:
    """Axis-aligned box from corner ``lo`` (3,) to corner ``hi`` (3,), mm."""
    lo = np.asarray(lo, dtype=np.float64)
    size = np.asarray(hi, dtype=np.float64) - lo
    return manifold3d.Manifold.cube(size.tolist()).translate(lo.tolist())


def _cylinder(radius: float, z0: float, z1: float, segments: int) -> manifold3d.Manifold:
    """Vertical prism (a ``segments``-gon of circumradius ``radius``) z0..z1."""
    prof = np.array([[0.0, z0], [radius, z0], [radius, z1], [0.0, z1]])
    return to_manifold(revolve(prof, segments))


# -------------------------------------------------------------------- parts
def bottle(radius: float = BOTTLE[0], body_top: float = BOTTLE[1], height: float = BOTTLE[2]) -> Mesh:
    """A compact glass bottle: by default 160 mm tall, 64 mm body diameter, 28 mm neck.

    Revolved (32 sectors) (r, z) profile, mm: chamfered base, straight body
    of ``radius`` to ``body_top``, a cosine shoulder 45 mm high to the neck
    (radius 14), a lip bead at the top (radius 16), flat top at ``height``.
    """
    neck, shoulder_top = 14.0, body_top + 45.0
    w = np.linspace(0.0, 1.0, 9)[1:-1]
    shoulder = np.stack([neck + (radius - neck) * (0.5 + 0.5 * np.cos(np.pi * w)),
                         body_top + 45.0 * w], axis=1)
    prof = np.concatenate([
        [[0.0, 0.0], [radius - 5.0, 0.0], [radius - 1.5, 1.0], [radius, 4.0], [radius, body_top]],
        shoulder,
        [[neck, shoulder_top], [neck, height - 14.0], [neck + 2.0, height - 12.0],
         [neck + 2.0, height - 5.0], [neck + 0.5, height], [0.0, height]],
    ])
    return revolve(prof, 32)


def banana(radius_mid: float = 22.0, arc: tuple[float, float] = BANANA_ARC,
           ridge: float = 0.1, taper: float = 0.2) -> Mesh:
    """A short, plump banana: 36 rounded-pentagon sections on an arc, ~160 mm long.

    The centreline is an arc (radius, half angle) = ``arc`` (mm, rad; by
    default 120 mm, 0.70 rad); the section (24 points, five soft ridges,
    ``ridge`` in [0, 1] blends a circle into a pentagon) is 2 ``radius_mid``
    (mm) across at the middle and stays full most of the way, tapering as
    sin(pi s) ** ``taper`` (s in [0, 1] along the arc) to a 10 mm stem at
    one end and a blunt 8 mm tip at the other.
    """
    n, k = 36, 24
    centres, frames = arc_path(*arc, n)
    s = np.linspace(0.0, 1.0, n)
    radius = np.maximum(radius_mid * np.sin(np.pi * s) ** taper, np.where(s < 0.5, 5.0, 4.0))
    radius[:3] = 5.0  # the stem
    phi = 2.0 * np.pi * np.arange(k) / k
    psi = np.mod(phi, 2 * np.pi / 5) - np.pi / 5
    lobe = 1.0 - ridge + ridge * np.cos(np.pi / 5) / np.cos(psi)  # 1 on a ridge's flat
    sect = np.stack([np.cos(phi), np.sin(phi)], axis=1) * lobe[:, None]
    rings = radius[:, None, None] * sect[None]
    tips = np.stack([centres[0] - 2.0 * arc_tangent(-arc[1]),
                     centres[-1] + 4.0 * arc_tangent(arc[1])])
    return sweep(centres, frames, rings, tips)


def _handle(arc: tuple[float, float] = HANDLE_ARC, width: float = 44.0, thick: float = 30.0) -> Mesh:
    """The handset's grip: a ``width`` x ``thick`` mm rounded section swept on ``arc`` (radius, half angle)."""
    n = 25
    centres, frames = arc_path(*arc, n)
    t = np.linspace(-1.0, 1.0, n)
    dome = np.sqrt(np.clip(1.0 - np.maximum(np.abs(t) - 0.80, 0.0) ** 2 / 0.2 ** 2, 0.0, 1.0))
    dome = np.maximum(dome, 0.35)
    sect = rounded_rect(thick, width, 11.0, 5)  # (u, v): thick along the arc's normal, width along y
    rings = dome[:, None, None] * sect[None]
    ends = np.stack([centres[0] - 4.0 * arc_tangent(-arc[1]),
                     centres[-1] + 4.0 * arc_tangent(arc[1])])
    return sweep(centres, frames, rings, ends)


def phone_handset(arc: tuple[float, float] = HANDLE_ARC, cup_angle: float = CUP_ANGLE, width: float = 44.0,
                  thick: float = 30.0, cup_radius: float = 32.0) -> Mesh:
    """A desk telephone handset: by default 181 mm long, 64 mm wide, 67 mm high.

    A curved grip (:func:`_handle`) united (manifold3d) with two revolved
    cups (24 sectors, 2 ``cup_radius`` across), earpiece and mouthpiece, set on the
    grip's arc at +-``cup_angle`` with their axes along the arc's normal there.
    """
    k = cup_radius / 32.0
    cup = to_manifold(revolve(np.array(
        [[0.0, -31.0], [30.0 * k, -31.0], [32.0 * k, -28.0], [31.5 * k, -24.0], [27.0 * k, -16.0],
         [21.0 * k, 0.0], [19.0 * k, 12.0], [0.0, 12.0]]), 24))
    parts = [to_manifold(_handle(arc, width, thick))]
    for side in (-1.0, 1.0):
        t = side * cup_angle
        radius, half = arc
        at = [radius * np.sin(t), 0.0, radius * (np.cos(t) - np.cos(half))]
        parts.append(cup.rotate([0.0, float(np.degrees(t)), 0.0]).translate(at))
    return from_manifold(manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add))


def handset_real() -> Mesh:
    """A desk-phone handset at its real size, 213 mm long: the grip (a 40 x 28 mm section) on a
    260 mm arc of half angle 0.38 rad, cups 56 mm across at +-0.34 rad."""
    return phone_handset(arc=(260.0, 0.38), cup_angle=0.34, width=40.0, thick=28.0, cup_radius=28.0)


def bottle_real() -> Mesh:
    """A 0.5 l PET water bottle at its real size: 65 mm across, 205 mm tall (body to z = 140)."""
    return bottle(radius=32.5, body_top=140.0, height=205.0)


def banana_real() -> Mesh:
    """A banana at its real size: 190 mm along its arc (radius 150 mm, half angle 0.633 rad),
    36 mm thick at the middle, tapering as sin(pi s)^0.3, with five ridges."""
    return banana(radius_mid=18.0, arc=(150.0, 0.633), ridge=0.15, taper=0.3)


def milk_carton(width: float = 44.0, body: float = 110.0, ridge: float = 142.0, top: float = 160.0) -> Mesh:
    """A gable-top milk carton, 44 x 44 x 160 mm: a square body to z = ``body``, a gable roof
    (ridge along y) to z = ``ridge`` and the sealed fin, 3 mm thick, to z = ``top`` (manifold3d)."""
    h = width / 2.0
    box = _box([-h, -h, 0.0], [h, h, body])
    gable = manifold3d.Manifold.extrude(manifold3d.CrossSection([[[-h, body], [h, body], [0.0, ridge]]]), width)
    gable = gable.rotate([90.0, 0.0, 0.0]).translate([0.0, h, 0.0])
    fin = _box([-1.5, -h, ridge - 6.0], [1.5, h, top])
    return from_manifold(manifold3d.Manifold.batch_boolean([box, gable, fin], manifold3d.OpType.Add))


def bracket() -> Mesh:
    """A machined steel L-bracket, 100 x 60 x 80 mm, 10 mm plates.

    Base plate and upright united with two triangular gussets and an inner
    corner chamfer; two 11 mm holes through each plate (manifold3d CSG,
    24-gon holes).
    """
    gusset = np.array([[9.0, 9.0], [52.0, 9.0], [9.0, 66.0]])  # (y, z)
    chamfer = np.array([[9.0, 9.0], [18.0, 9.0], [9.0, 18.0]])
    yz_x = [[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]  # (a, b, h) -> (h, a, b)
    body = [_box([-50, 0, 0], [50, 60, 10]), _box([-50, 0, 0], [50, 10, 80])]
    for x in (-40.0, 32.0):
        prism = manifold3d.Manifold.extrude(manifold3d.CrossSection([gusset]), 8.0)
        body.append(prism.transform(yz_x).translate([x, 0.0, 0.0]))
    prism = manifold3d.Manifold.extrude(manifold3d.CrossSection([chamfer]), 100.0)
    body.append(prism.transform(yz_x).translate([-50.0, 0.0, 0.0]))
    solid = manifold3d.Manifold.batch_boolean(body, manifold3d.OpType.Add)
    holes = [_cylinder(5.5, -1.0, 11.0, 24).translate([x, 38.0, 0.0]) for x in (-20.0, 20.0)]
    holes += [_cylinder(5.5, -1.0, 11.0, 24).rotate([-90.0, 0.0, 0.0])
              .translate([x, 0.0, 52.0]) for x in (-20.0, 20.0)]
    return from_manifold(manifold3d.Manifold.batch_boolean([solid] + holes, manifold3d.OpType.Subtract))


def flange() -> Mesh:
    """A stepped pipe flange, 100 mm across, 50 mm tall, bored 20 mm.

    Revolved (32 sectors): disk 100 x 12, hub 50 mm to z = 40, spigot 36 mm
    to z = 50, through bore 20 mm; six 9 mm bolt holes (16-gon) on a 76 mm
    pitch circle (manifold3d). Every face is planar (horizontal or vertical).
    """
    prof = np.array([[10.0, 0.0], [50.0, 0.0], [50.0, 12.0], [25.0, 12.0],
                     [25.0, 40.0], [18.0, 40.0], [18.0, 50.0], [10.0, 50.0]])
    body = to_manifold(revolve(prof, 32))
    holes = []
    for k in range(6):
        a = 2.0 * np.pi * (k + 0.5) / 6
        holes.append(_cylinder(4.5, -1.0, 13.0, 16).translate([38.0 * np.cos(a), 38.0 * np.sin(a), 0.0]))
    return from_manifold(manifold3d.Manifold.batch_boolean([body] + holes, manifold3d.OpType.Subtract))


PARTS = {
    "phone_handset.stl": phone_handset,
    "bottle.stl": bottle,
    "banana.stl": banana,
    "bracket.stl": bracket,
    "flange.step": flange,
    "handset_real.stl": handset_real,
    "bottle_real.stl": bottle_real,
    "banana_real.stl": banana_real,
    "milk_carton.stl": milk_carton,
}


# ------------------------------------------------------------------ writers
def stl_bytes(verts: np.ndarray, faces: np.ndarray, name: str) -> bytes:
    """Binary little-endian STL of a mesh (mm) with a fixed 80-byte header."""
    tri = verts[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    rec = np.zeros(len(faces), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"] = normal + 0.0
    rec["v"] = tri
    header = f"gripdesign example {name} (mm), examples/generate.py".encode("ascii")
    return header.ljust(80, b" ") + np.uint32(len(faces)).astype("<u4").tobytes() + rec.tobytes()


def _real(x: float, places: int = 4) -> str:
    """A STEP REAL in fixed notation (always a decimal point, never -0)."""
    text = f"{float(x) + 0.0:.{places}f}"
    return "0." + "0" * places if text.lstrip("-").strip("0.") == "" else text


def _coplanar_groups(verts: np.ndarray, faces: np.ndarray, tol: float = 1e-9) -> list[list[int]]:
    """Edge-connected sets of faces on one plane, in order of their first face.

    Two faces sharing an edge join when their unit normals agree within
    ``tol`` (1 - cos) and each plane holds the other face's vertices within
    ``tol`` mm. Union-find over the mesh edges.
    """
    tri = verts[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    offset = np.einsum("ij,ij->i", n, tri[:, 0])
    parent = list(range(len(faces)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    owner = {}
    for f, (a, b, c) in enumerate(faces.tolist()):
        for e in ((a, b), (b, c), (c, a)):
            owner[e] = f
    for (a, b), f in owner.items():
        g = owner[(b, a)]
        if f < g and n[f] @ n[g] > 1.0 - tol and abs(verts[faces[g]] @ n[f] - offset[f]).max() < tol:
            parent[find(g)] = find(f)
    groups: dict[int, list[int]] = {}
    for f in range(len(faces)):
        groups.setdefault(find(f), []).append(f)
    return sorted(groups.values(), key=lambda g: g[0])


def _face_loops(verts: np.ndarray, faces: np.ndarray, group: list[int]) -> tuple[np.ndarray, list[list[int]]]:
    """The boundary loops of a planar face group: (unit normal, loops).

    Loops are vertex-id lists wound counterclockwise about the outward normal
    for the outer bound (first) and clockwise for holes, as the triangles'
    winding gives them.
    """
    edges = {(a, b) for f in group for a, b in zip(faces[f], np.roll(faces[f], -1))}
    nxt = {int(a): int(b) for a, b in edges if (b, a) not in edges}
    loops, seen = [], set()
    for start in sorted(nxt):
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        loops.append(loop)
    tri = verts[faces[group[0]]]
    normal = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    normal /= np.linalg.norm(normal)
    area = [normal @ np.cross(verts[lp], verts[np.roll(lp, -1)]).sum(axis=0) for lp in loops]
    order = sorted(range(len(loops)), key=lambda i: -area[i])
    if area[order[0]] <= 0 or any(area[i] > 0 for i in order[1:]):
        raise ValueError("a planar face has no single outer loop")
    return normal, [loops[i] for i in order]


class _Entities:
    """Numbered STEP instances: ``add('CARTESIAN_POINT(...)') -> '#12'``.

    Equal DIRECTIONs are written once and shared.
    """

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.shared: dict[str, str] = {}

    def add(self, text: str) -> str:
        self.lines.append(f"#{len(self.lines) + 1}={text};")
        return f"#{len(self.lines)}"

    def direction(self, d: np.ndarray) -> str:
        text = "DIRECTION('',(" + ",".join(_real(x, 8) for x in d) + "))"
        if text not in self.shared:
            self.shared[text] = self.add(text)
        return self.shared[text]


def _step_header(name: str) -> list[str]:
    """The HEADER section lines (fixed time stamp) and the DATA opener."""
    return [
        "ISO-10303-21;", "HEADER;",
        f"FILE_DESCRIPTION(('gripdesign example part {name}, polyhedral B-rep, mm'),'2;1');",
        f"FILE_NAME('{name}.step','{STEP_TIME_STAMP}',('gripdesign'),('gripdesign'),"
        "'gripdesign examples/generate.py','gripdesign','');",
        "FILE_SCHEMA(('AUTOMOTIVE_DESIGN { 1 0 10303 214 1 1 1 1 }'));", "ENDSEC;", "DATA;",
    ]


def _step_context(ents: _Entities, name: str) -> tuple[str, str]:
    """Product, units (mm, rad, sr) and uncertainty: (representation context, product shape)."""
    app = ents.add("APPLICATION_CONTEXT('core data for automotive mechanical design processes')")
    ents.add(f"APPLICATION_PROTOCOL_DEFINITION('international standard','automotive_design',2000,{app})")
    pc = ents.add(f"PRODUCT_CONTEXT('',{app},'mechanical')")
    pdc = ents.add(f"PRODUCT_DEFINITION_CONTEXT('part definition',{app},'design')")
    prod = ents.add(f"PRODUCT('{name}','{name}','',({pc}))")
    ents.add(f"PRODUCT_RELATED_PRODUCT_CATEGORY('part',$,({prod}))")
    form = ents.add(f"PRODUCT_DEFINITION_FORMATION('','',{prod})")
    pdef = ents.add(f"PRODUCT_DEFINITION('design','',{form},{pdc})")
    shape = ents.add(f"PRODUCT_DEFINITION_SHAPE('','',{pdef})")
    mm = ents.add("(LENGTH_UNIT()NAMED_UNIT(*)SI_UNIT(.MILLI.,.METRE.))")
    rad = ents.add("(NAMED_UNIT(*)PLANE_ANGLE_UNIT()SI_UNIT($,.RADIAN.))")
    sr = ents.add("(NAMED_UNIT(*)SI_UNIT($,.STERADIAN.)SOLID_ANGLE_UNIT())")
    unc = ents.add(f"UNCERTAINTY_MEASURE_WITH_UNIT(LENGTH_MEASURE(1.E-06),{mm},"
                   "'distance_accuracy_value','confusion accuracy')")
    ctx = ents.add(f"(GEOMETRIC_REPRESENTATION_CONTEXT(3)GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT(({unc}))"
                   f"GLOBAL_UNIT_ASSIGNED_CONTEXT(({mm},{rad},{sr}))REPRESENTATION_CONTEXT('',''))")
    return ctx, shape


def _step_faces(ents: _Entities, verts: np.ndarray, faces: np.ndarray,
                point: dict[int, str], oriented) -> list[str]:
    """One planar ADVANCED_FACE per coplanar face group; returns their ids.

    ``point`` maps vertex ids to CARTESIAN_POINT ids; ``oriented(a, b)``
    returns the ORIENTED_EDGE id of the directed edge a -> b.
    """
    face_refs = []
    for group in _coplanar_groups(verts, faces):
        normal, loops = _face_loops(verts, faces, group)
        bounds = []
        for k, loop in enumerate(loops):
            edges = [oriented(a, b) for a, b in zip(loop, loop[1:] + loop[:1])]
            el = ents.add("EDGE_LOOP('',(" + ",".join(edges) + "))")
            kind = "FACE_OUTER_BOUND" if k == 0 else "FACE_BOUND"
            bounds.append(ents.add(f"{kind}('',{el},.T.)"))
        first = verts[loops[0][1]] - verts[loops[0][0]]
        ref = first - (first @ normal) * normal
        place = ents.add(f"AXIS2_PLACEMENT_3D('',{point[loops[0][0]]},{ents.direction(normal)},"
                         f"{ents.direction(ref / np.linalg.norm(ref))})")
        plane = ents.add(f"PLANE('',{place})")
        face_refs.append(ents.add("ADVANCED_FACE('',(" + ",".join(bounds) + f"),{plane},.T.)"))
    return face_refs


def step_bytes(verts: np.ndarray, faces: np.ndarray, name: str) -> bytes:
    """ISO 10303-21 (AP214) text of a closed polyhedral solid, lengths in mm.

    ``verts`` (n, 3) f8 mm, ``faces`` (m, 3) i8 outward winding, closed.
    Coplanar edge-connected triangles merge into one planar ADVANCED_FACE
    (PLANE; FACE_OUTER_BOUND plus a FACE_BOUND per hole; EDGE_LOOPs of
    ORIENTED_EDGEs on EDGE_CURVE/LINE), all in one MANIFOLD_SOLID_BREP /
    CLOSED_SHELL under an ADVANCED_BREP_SHAPE_REPRESENTATION. The header's
    time stamp is fixed (``STEP_TIME_STAMP``) so the bytes are reproducible.
    """
    ents = _Entities()
    ctx, shape = _step_context(ents, name)
    point = {}
    vertex = {}
    for v in sorted({int(i) for i in faces.ravel()}):
        point[v] = ents.add("CARTESIAN_POINT('',(" + ",".join(_real(x) for x in verts[v]) + "))")
        vertex[v] = ents.add(f"VERTEX_POINT('',{point[v]})")
    curve: dict[tuple[int, int], str] = {}

    def oriented(a: int, b: int) -> str:
        key = (min(a, b), max(a, b))
        if key not in curve:
            d = verts[key[1]] - verts[key[0]]
            vec = ents.add(f"VECTOR('',{ents.direction(d / np.linalg.norm(d))},{_real(np.linalg.norm(d))})")
            line = ents.add(f"LINE('',{point[key[0]]},{vec})")
            curve[key] = ents.add(f"EDGE_CURVE('',{vertex[key[0]]},{vertex[key[1]]},{line},.T.)")
        return ents.add(f"ORIENTED_EDGE('',*,*,{curve[key]},{'.T.' if a < b else '.F.'})")

    face_refs = _step_faces(ents, verts, faces, point, oriented)
    shell = ents.add("CLOSED_SHELL('',(" + ",".join(face_refs) + "))")
    brep = ents.add(f"MANIFOLD_SOLID_BREP('{name}',{shell})")
    origin = ents.add("AXIS2_PLACEMENT_3D('',{},{},{})".format(
        ents.add("CARTESIAN_POINT('',(0.,0.,0.))"), ents.direction(np.array([0.0, 0.0, 1.0])),
        ents.direction(np.array([1.0, 0.0, 0.0]))))
    rep = ents.add(f"ADVANCED_BREP_SHAPE_REPRESENTATION('{name}',({origin},{brep}),{ctx})")
    ents.add(f"SHAPE_DEFINITION_REPRESENTATION({shape},{rep})")
    header = _step_header(name)
    text = "\n".join(header + ents.lines + ["ENDSEC;", "END-ISO-10303-21;", ""])
    return text.encode("ascii")


# --------------------------------------------------------------------- main
def part_mesh(filename: str) -> Mesh:
    """The canonical mesh (vertices (n, 3) f8 mm, faces (m, 3) i8) of one part."""
    return canonical(*PARTS[filename]())


def render(filename: str) -> bytes:
    """The exact bytes of one shipped example file."""
    verts, faces = part_mesh(filename)
    stem = Path(filename).stem
    if filename.endswith(".step"):
        return step_bytes(verts, faces, stem)
    return stl_bytes(verts, faces, stem)


def generate(out_dir: Path | str = HERE) -> list[Path]:
    """Write every example file into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for filename in PARTS:
        path = out / filename
        path.write_bytes(render(filename))
        written.append(path)
    return written


def check(out_dir: Path | str = HERE) -> list[str]:
    """Names of the example files in ``out_dir`` that are missing or differ."""
    out = Path(out_dir)
    return [f for f in PARTS if not (out / f).is_file() or (out / f).read_bytes() != render(f)]


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring); returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if a shipped file differs")
    parser.add_argument("--out", type=Path, default=HERE, help="folder (default: this one)")
    args = parser.parse_args(argv)
    if args.check:
        stale = check(args.out)
        for name in stale:
            print(f"differs: {args.out / name}", file=sys.stderr)
        if stale:
            print("regenerate with: python examples/generate.py", file=sys.stderr)
        return 1 if stale else 0
    for path in generate(args.out):
        print(f"wrote {path} ({path.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
