"""Collision checks of a gripper against the parts it holds (docs/gripper.md).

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
(apart: no overlap; farther than GAP_SEARCH: that cap). Before any boolean, the convex
pieces a solid is the union of (a finger's blocks, beams and pad, their sweeps, a slide's
box) are tested against the other solid's vertices by a separating plane (``Convex``,
``separation``): a face plane of a convex piece with every vertex of the other solid beyond
it by delta > SEPARATED proves the two apart by at least delta (the other solid lies in the
convex hull of its vertices), so the overlap is exactly 0 and the distance at least delta.
That is a conservative prefilter: when no plane separates, the exact boolean decides (the
tests compare both on random, adversarial and near-touching poses).
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from gripdesign.engine._proofs import gap_bound as _gap_bound, mesh_separation as _mesh_separation
from gripdesign.engine._proofs import separation as _separation
from gripdesign.engine.fingers import Finger, manifold_module
from gripdesign.engine.vectors import cross

VOLUME_TOL = 1e-2  # mm^3: intersection volumes below this count as touching, not colliding
GAP_SEARCH = 10.0  # mm: min_gap searches this far; larger gaps are reported as this value
GAP_TOL = 1e-6  # mm: a body gap this far below the clearance still keeps it (rounding)


SEPARATED = 1e-9  # mm: a separating plane must clear the other solid by more than this to count
GAP_ITERATIONS = 64  # Frank-Wolfe steps per triangle at most in gap_bound


class Convex:
    """A convex Manifold with its vertices (V,3) and outward face planes (F,3) normals, (F,)
    offsets (mm): the solid lies in n . x <= d for every face, d grown by the largest rounding
    excess of its own vertices so that the inclusion holds in floating point too."""

    __slots__ = ("solid", "verts", "normals", "offsets")

    def __init__(self, solid, planes: tuple | None = None):
        if planes is not None:  # a moved copy (Convex.moved): the arrays are given
            self.solid, (self.verts, self.normals, self.offsets) = solid, planes
            return
        mesh = solid.to_mesh64()
        verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
        tri = verts[np.asarray(mesh.tri_verts, dtype=np.int64)]
        n = cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(n, axis=1)
        keep = norm > 1e-12
        n = n[keep] / norm[keep, None]
        d = np.einsum("fc,fc->f", n, tri[keep, 0])
        first = _first_of_each(np.round(np.column_stack([n, d]), 9))
        n, d = n[first], d[first]  # coplanar triangles: one plane
        self.solid, self.verts, self.normals = solid, verts, n
        self.offsets = d + np.maximum(0.0, (verts @ n.T - d).max(axis=0)) if len(verts) else d

    def moved(self, shift: np.ndarray) -> "Convex":
        """The piece translated by shift (3,) mm (its arrays moved exactly, its solid lazily)."""
        shift = np.asarray(shift, dtype=np.float64)
        return Convex(self.solid.translate([float(v) for v in shift]),
                      (self.verts + shift, self.normals, self.offsets + self.normals @ shift))


def _first_of_each(rows: np.ndarray) -> list[int]:
    """Indices, ascending, of the first occurrence of each distinct row of rows (F,k) float64:
    np.sort(np.unique(rows, axis=0, return_index=True)[1]) (rows equal by value, -0.0 == 0.0,
    as numpy compares them) without numpy's structured sort, which costs more than the few
    dozen rows of a convex piece."""
    first = {}
    for i, row in enumerate(map(tuple, rows.tolist())):
        first.setdefault(row, i)
    return list(first.values())


class Swept:
    """A bound of a Convex piece swept along the segment from shift a to shift b (3,) mm,
    hull(piece + a, piece + b), without building that hull (proofs only: it has no solid).
    The sweep lies in n . x <= d + max(n . a, n . b) for every face plane (n, d) of the piece
    (each point x + t, t on the segment, and n . t is linear in t), and it is the convex hull
    of the piece's vertices moved by a and by b, so separation, mesh_separation and
    convex_apart read it like a Convex: a proof on it is a proof on the sweep. Its planes are
    a superset of the sweep (looser than the hull's own where the sweep's side faces are new),
    so a failed proof says nothing and the exact hull is built then."""

    __slots__ = ("verts", "normals", "offsets")

    def __init__(self, piece: Convex, a: np.ndarray, b: np.ndarray):
        self.verts = np.vstack([piece.verts + a, piece.verts + b])
        self.normals = piece.normals
        offsets = piece.offsets + np.maximum(piece.normals @ a, piece.normals @ b)
        # grown by any rounding excess of its own vertices, as Convex does
        self.offsets = np.maximum(offsets, (self.verts @ self.normals.T).max(axis=0)) if len(self.verts) else offsets


def swept_apart(pieces: list, a: np.ndarray, b: np.ndarray, verts: np.ndarray, tris=None) -> bool:
    """Whether pieces_apart proves the Convex pieces, each swept from shift a to shift b
    (Swept), apart from a solid in the hull of verts (tris: its mesh or None)."""
    return pieces_apart([Swept(p, a, b) for p in pieces], verts, tris) > 0.0


class Triangles:
    """A closed part mesh as triangles (T,3,3) mm with each triangle's bounding box (T,3) lo,
    hi and the whole mesh's (3,) lo, hi (computed once per posed part, moved exactly)."""

    __slots__ = ("tris", "lo", "hi", "box_lo", "box_hi")

    def __init__(self, tris: np.ndarray, boxes: tuple | None = None, box: tuple | None = None):
        self.tris = tris
        if boxes is None:  # the three vertices' elementwise least and largest (cheaper than min(axis=1))
            a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
            boxes = (np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c))
        self.lo, self.hi = boxes
        self.box_lo, self.box_hi = box if box is not None else (self.lo.min(axis=0), self.hi.max(axis=0))

    def moved(self, shift: np.ndarray) -> "Triangles":
        """The mesh translated by shift (3,) mm. The whole mesh's box is its box moved: rounding
        x + s is monotone in x, so the least (largest) of the moved values is the least
        (largest) value moved, bit for bit."""
        return Triangles(self.tris + shift, (self.lo + shift, self.hi + shift),
                         (self.box_lo + shift, self.box_hi + shift))


def winding(point: np.ndarray, tris: np.ndarray) -> float:
    """Winding number of a closed, outward-wound triangle mesh (T,3,3) about a point (3,): 1
    inside, 0 outside (Van Oosterom and Strackee's solid angle of each triangle, IEEE Trans.
    Biomed. Eng. 30, 1983)."""
    r = tris - point
    a, b, c = r[:, 0], r[:, 1], r[:, 2]
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("tc,tc->t", a, cross(b, c))
    den = la * lb * lc + np.einsum("tc,tc->t", a, b) * lc + np.einsum("tc,tc->t", b, c) * la \
        + np.einsum("tc,tc->t", c, a) * lb
    return float(np.arctan2(num, den).sum() / (2.0 * np.pi))


def mesh_separation(piece: Convex, mesh: Triangles) -> float:
    """mm: a lower bound of the distance from a convex piece to a closed part mesh, given as
    its Triangles, or -inf when not proven apart.

    Every triangle must be shown apart from the piece: by their bounding boxes (their
    distance bounds it), else by a face plane of the piece with the triangle's three vertices
    beyond it, else by the triangle's own plane with every vertex of the piece behind it (a
    separating plane of two convex sets; its clearance bounds the distance). The part's
    surface then misses the piece, so the (connected) piece is wholly outside or wholly
    inside the part; any piece vertex outside the part's bounding box, or else the first
    vertex with winding number below 1/2, puts it outside. Compiled (engine/_proofs.c; its
    numpy twin is tests/proofs_twin.py)."""
    return _mesh_separation(_f8(piece.verts), _f8(piece.normals), _f8(piece.offsets), _f8(mesh.tris),
                            _f8(mesh.lo), _f8(mesh.hi), _f8(mesh.box_lo), _f8(mesh.box_hi), SEPARATED)


def separation(piece: Convex, verts: np.ndarray) -> float:
    """mm: the largest clearance by which one face plane of the convex piece has every point of
    `verts` (V,3) beyond it, a lower bound of the distance from the piece to any solid inside
    the hull of verts when positive (<= 0 proves nothing). Compiled (engine/_proofs.c)."""
    return _separation(_f8(verts), _f8(piece.normals), _f8(piece.offsets))


def _f8(a: np.ndarray) -> np.ndarray:
    """a as a C-contiguous float64 array (the compiled proofs read it in place)."""
    return np.ascontiguousarray(a, dtype=np.float64)


def pieces_apart(pieces: list, verts: np.ndarray, tris: Triangles | None = None) -> float:
    """mm: a lower bound of the distance from the union of the convex pieces to a solid
    inside the hull of verts (V,3), or -inf when some piece is not proven apart from it.
    tris: the solid's closed mesh (Triangles), tried for a piece no plane separates from the hull
    (mesh_separation: concave parts that wrap around a finger)."""
    least = math.inf
    for piece in pieces:
        sep = separation(piece, verts)
        if sep <= SEPARATED and tris is not None:
            sep = mesh_separation(piece, tris)
        if sep <= SEPARATED:
            return -math.inf
        least = min(least, sep)
    return least


def convex_apart(a: list, b: list) -> bool:
    """Whether two unions of convex pieces (lists of Convex) are proven apart: every pair of
    pieces separated by a face plane of one of the two."""
    return all(separation(p, q.verts) > SEPARATED or separation(q, p.verts) > SEPARATED for p in a for q in b)


def vertices(solid) -> np.ndarray:
    """(V,3) mm the vertices of a Manifold (the solid lies in their convex hull)."""
    return np.asarray(solid.to_mesh64().vert_properties, dtype=np.float64)[:, :3]


def union(pieces: list):
    """The union of Convex pieces as one Manifold (lazy: evaluated on first use)."""
    m3 = manifold_module()
    return m3.Manifold.batch_boolean([p.solid for p in pieces], m3.OpType.Add)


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
    return union(swept_hulls(pieces, opening, stroke, depth))


def swept_hulls(pieces, opening: np.ndarray, stroke: float, depth: float) -> list:
    """[Convex hull(c, c - depth ez)] of the convex pieces (Manifolds), each opened by the stroke."""
    m3 = manifold_module()
    hulls = []
    for piece in pieces:
        c = opened(piece, opening, stroke)
        hulls.append(Convex(m3.Manifold.batch_hull([c, c.translate([0.0, 0.0, -float(depth)])])))
    return hulls


def pieces_overlap(pieces: list, part, verts: np.ndarray, whole=None, tris: Triangles | None = None) -> float:
    """overlap(union of the Convex pieces, part) (verts: the part's vertices or its hull's;
    tris: its mesh (Triangles) or None), exactly 0 without a boolean when pieces_apart proves
    every piece apart from the part; whole: that union if built."""
    if pieces_apart(pieces, verts, tris) > 0.0:
        return 0.0
    return overlap(union(pieces) if whole is None else whole, part)


def check_closed(fingers: list[Finger], parts: list, tol: float = VOLUME_TOL, travel=None,
                 clearance: float = 0.0, report: bool = True, depth: bool = True, verts: list | None = None,
                 tris: list | None = None, convex: list | None = None) -> dict:
    """Closed pose: body overlaps must vanish and the body keep `clearance` mm from every
    part. parts: as the fingers see them (each finger closed onto it); travel: (m,) mm, how
    far the finger opens from there to its open pose (None: the closing path is not
    checked). Returns {ok, worst_body_overlap_mm3, body_overlap_mm3 (m,3),
    closing_path_overlap_mm3 (m,3), pad_overlap_mm3 (m,3), pad_depth_mm (m,3), body_gap_mm
    (m,3), clearance_mm} as lists. report=False leaves out (NaN) what decides nothing: the
    pad overlaps, and the pad depths unless depth (an uncarved pad's check needs them); a gap
    a separating plane proves to keep the clearance is then that plane's lower bound. verts:
    per part points (V,3) whose convex hull holds it (default: its vertices); tris: per part
    its closed mesh (Triangles, or None) for the pieces no plane separates from that hull;
    convex: per finger [Convex] of its pieces (made when None). The closing path is first
    tried on the Swept bounds of the body pieces, then on their exact hulls."""
    verts = verts or [vertices(p) for p in parts]
    tris = tris or [None] * len(parts)
    bodies = [c[:-1] for c in convex] if convex else [[Convex(q) for q in f.pieces[:-1]] for f in fingers]
    apart = np.array([[pieces_apart(b, v, t) for b in bodies] for v, t in zip(verts, tris)])  # lower bounds, -inf: unknown
    body = np.array([[0.0 if apart[i, k] > 0.0 else overlap(f.body, p) for k, f in enumerate(fingers)]
                     for i, p in enumerate(parts)])
    pad = np.array([[overlap(f.pad, p) if report else np.nan for f in fingers] for p in parts])
    depth = np.array([[pad_depth(f, p) if report or depth else np.nan for f in fingers] for p in parts])
    gaps = np.array([[_body_gap(f, p, bodies[k], apart[i, k], verts[i], tris[i], clearance, report)
                      for k, f in enumerate(fingers)] for i, p in enumerate(parts)])
    path = np.zeros_like(body)
    if travel is not None:
        for i, (p, t) in enumerate(zip(parts, travel)):
            path[i] = [0.0 if swept_apart(b, np.zeros(3), float(t) * f.opening, verts[i], tris[i]) else
                       pieces_overlap(closing_hulls(f, float(t)), p, verts[i], tris=tris[i])
                       for f, b in zip(fingers, bodies)]
    ok = (body <= tol).all() and (path <= tol).all() and (gaps >= clearance - GAP_TOL).all()
    return {"ok": bool(ok), "tolerance_mm3": tol, "clearance_mm": clearance,
            "worst_body_overlap_mm3": float(max(body.max(), path.max())), "body_overlap_mm3": body.tolist(),
            "closing_path_overlap_mm3": path.tolist(), "pad_overlap_mm3": pad.tolist(),
            "pad_depth_mm": depth.tolist(), "body_gap_mm": gaps.tolist()}


def _body_gap(finger: Finger, part, pieces: list, apart: float, verts: np.ndarray, mesh, clearance: float,
              report: bool) -> float:
    """check_closed's gap (mm) of the finger's body to the part: min_gap, except in a solve
    (report=False) where a lower bound shows the clearance kept (less GAP_TOL): the pieces'
    separating-plane bound `apart`, or, the pieces being proven outside the part (apart > 0),
    for every piece the larger of its plane bound over the part's points verts and its
    gap_bound to the part's mesh (Triangles or None): the body lies in the pieces' union."""
    need = clearance - GAP_TOL
    if not report and apart >= need:
        return min(apart, GAP_SEARCH)
    if not report and apart > 0.0 and mesh is not None:
        least = math.inf
        for piece in pieces:
            least = min(least, max(separation(piece, verts), gap_bound(piece, mesh, need)))
            if least < need:
                break
        if least >= need:
            return min(least, GAP_SEARCH)
    return gap(finger.body, part)


def gap_bound(piece, mesh: Triangles, need: float = -math.inf) -> float:
    """mm: a lower bound, at least `need`, of the distance from a convex piece (Convex or Swept:
    its vertices' hull) to the triangles of a mesh (Triangles), or -inf where GAP_ITERATIONS
    Frank-Wolfe steps per triangle do not show `need` (engine/_proofs.c: each step's
    direction bounds the distance, so the bound is valid however tight; need -inf: the full
    bound). For a piece outside the part it bounds the piece's distance to the part."""
    return _gap_bound(_f8(piece.verts), _f8(mesh.tris), _f8(mesh.lo), _f8(mesh.hi), float(need), GAP_ITERATIONS)


def closing_sweep(finger: Finger, travel: float):
    """The finger's body pieces (all but the pad) swept from where it stands to `travel` mm
    back along its opening direction: what the body passes through while closing."""
    return union(closing_hulls(finger, travel))


def closing_hulls(finger: Finger, travel: float) -> list:
    """[Convex] the pieces of closing_sweep."""
    m3 = manifold_module()
    return [Convex(m3.Manifold.batch_hull([p, opened(p, finger.opening, travel)])) for p in finger.pieces[:-1]]


def pad_depth(finger: Finger, part) -> float:
    """How deep (mm) the part reaches into the uncarved pad, measured from the pad's front
    face along its normal (0 when they do not meet)."""
    return depth_into(finger.pad, part, finger.centre, finger.normal)


def depth_into(solid, part, centre: np.ndarray, normal: np.ndarray) -> float:
    """How far (mm) the part's intersection with `solid` reaches beyond the plane through
    centre (3,) along the unit normal (3,); 0 when they do not meet."""
    if box_distance(solid, part) > 0.0:  # bounding boxes apart: they do not meet
        return 0.0
    cut = solid ^ part
    if cut.is_empty():
        return 0.0
    verts = np.asarray(cut.to_mesh64().vert_properties)[:, :3]
    return float(max(0.0, ((verts - centre) @ normal).max()))


def depth_bound(mesh: Triangles, hull: np.ndarray, centre: np.ndarray, normal: np.ndarray, radius: float,
                length: float) -> float:
    """mm: an upper bound of depth_into(probe, part, centre, normal) for a probe inside the
    cylinder of `radius` mm about the ray from centre (3,) along the unit normal (3,), `length`
    mm long, and a part with the closed mesh `mesh` and hull vertices hull (V,3); inf when the
    part reaches that far along the normal.

    The largest height (x - centre) . normal over the part's intersection with the probe is
    reached on the part's surface inside the probe, or at a point inside the part where it
    is the probe's own largest height (a linear function's local maximum on a convex set is
    its maximum), i.e. at `length`, which the part does not reach when every hull vertex is
    lower. On the surface it is at most the highest vertex of a triangle that meets the
    cylinder (a triangle misses it when its centroid lies farther from the axis than the
    radius plus the triangle's largest centroid distance) within the probe's height range."""
    if float(((hull - centre) @ normal).max(initial=-math.inf)) >= length:
        return math.inf
    h = mesh.tris @ normal - float(centre @ normal)  # (T,3)
    top = h.max(axis=1)
    high = np.flatnonzero((top > 0.0) & (h.min(axis=1) <= length))  # only these can raise the bound above 0
    rel = mesh.tris[high] - centre
    mid = rel.mean(axis=1)
    rho = np.linalg.norm(rel - mid[:, None], axis=2).max(axis=1)
    perp = np.linalg.norm(mid - (mid @ normal)[:, None] * normal, axis=1)
    return max(0.0, float(top[high][perp <= radius + rho].max(initial=0.0))) + 1e-9  # + the cut's rounding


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
                   report: bool = True, verts: list | None = None, tris: list | None = None,
                   convex: list | None = None) -> dict:
    """Open fingers (backed off by the stroke) clear every part along the approach.
    Returns {ok, overlap_mm3 (m,3), gap_mm (m,3) (NaN unless report), ...}; verts, convex as
    check_closed (the Swept bounds are tried before the exact swept hulls are built)."""
    depth = _sweep_depth(parts)
    convex = convex or [[Convex(q) for q in f.pieces] for f in fingers]
    ends = [(stroke * f.opening, stroke * f.opening - np.array([0.0, 0.0, depth])) for f in fingers]
    hulls = _Lazy(lambda k: swept_hulls(fingers[k].pieces, fingers[k].opening, stroke, depth))
    sweeps = _Lazy(lambda k: union(hulls[k]))  # evaluated only where a boolean is needed
    verts = verts or [vertices(p) for p in parts]
    tris = tris or [None] * len(parts)
    vol = np.array([[0.0 if swept_apart(convex[k], *ends[k], v, t) else pieces_overlap(hulls[k], p, v, sweeps[k], t)
                     for k in range(len(fingers))] for p, v, t in zip(parts, verts, tris)])
    gaps = np.array([[gap(sweeps[k], p) if report else np.nan for k in range(len(fingers))] for p in parts])
    return {"ok": bool((vol <= tol).all()), "stroke_mm": stroke, "tolerance_mm3": tol, "overlap_mm3": vol.tolist(),
            "gap_mm": gaps.tolist(), "worst_overlap_mm3": float(vol.max()), "min_gap_mm": float(gaps.min())}


class _Lazy:
    """[make(k)] for k = 0, 1, ..., each made on first use."""

    def __init__(self, make):
        self.make, self.done = make, {}

    def __getitem__(self, k: int):
        if k not in self.done:
            self.done[k] = self.make(k)
        return self.done[k]


def check_fixed(parts: list, fixed: list, tol: float = VOLUME_TOL, verts: list | None = None) -> dict:
    """Fixed convex solids (a palm's hull, slide bodies) clear every part along the approach
    (each swept down like a finger piece). Returns {ok, overlap_mm3 (m, len(fixed))}; verts
    as check_closed. Each solid's Swept bound is tried before its exact swept hull is built."""
    depth = _sweep_depth(parts)
    down = np.array([0.0, 0.0, -depth])
    convex = _Lazy(lambda j: Convex(fixed[j]))
    hulls = _Lazy(lambda j: swept_hulls([fixed[j]], np.zeros(3), 0.0, depth))
    verts = verts or [vertices(p) for p in parts]
    vol = np.array([[0.0 if swept_apart([convex[j]], np.zeros(3), down, v) else pieces_overlap(hulls[j], p, v)
                     for j in range(len(fixed))] for p, v in zip(parts, verts)]).reshape(len(parts), len(fixed))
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
    pieces = [[Convex(p) for p in f.pieces] for f in fingers]  # each finger's solid lies in their union

    def at(k, shift):
        return (opened(fingers[k].solid, fingers[k].opening, shift),
                [p.moved(shift * fingers[k].opening) for p in pieces[k]])

    def apart(x, y):
        return 0.0 if convex_apart(x[1], y[1]) else overlap(x[0], y[0])

    for i, j in itertools.combinations(range(len(fingers)), 2):
        a, b = at(i, closed_shift), at(j, closed_shift)
        ao, bo = at(i, stroke), at(j, stroke)
        rows.append({"fingers": [i + 1, j + 1], "closed_overlap_mm3": apart(a, b),
                     "closed_gap_mm": gap(a[0], b[0]) if report else math.nan,
                     "open_overlap_mm3": apart(ao, bo), "open_gap_mm": gap(ao[0], bo[0]) if report else math.nan})
    ok = all(r["closed_overlap_mm3"] <= tol and r["open_overlap_mm3"] <= tol for r in rows)
    return {"ok": ok, "tolerance_mm3": tol, "pairs": rows,
            "worst_overlap_mm3": max(max(r["closed_overlap_mm3"], r["open_overlap_mm3"]) for r in rows),
            "min_gap_mm": min(min(r["closed_gap_mm"], r["open_gap_mm"]) for r in rows)}


def travel_sweep(finger: Finger, lo: float, hi: float):
    """Union over the finger's convex pieces of hull(piece at lo, piece at hi): everything the
    finger occupies while it moves between lo and hi mm along its opening direction."""
    return union(travel_hulls(finger, lo, hi))


def travel_hulls(finger: Finger, lo: float, hi: float) -> list:
    """[Convex] the pieces of travel_sweep."""
    m3 = manifold_module()
    return [Convex(m3.Manifold.batch_hull([opened(p, finger.opening, lo), opened(p, finger.opening, hi)]))
            for p in finger.pieces]


def check_apart_travel(fingers: list[Finger], ranges: list[tuple[float, float]], fixed: list,
                       tol: float = VOLUME_TOL, report: bool = True, convex: list | None = None) -> dict:
    """Fingers on their own slides never meet: ranges[k] = (lo, hi) mm of finger k's travel
    along its opening direction (lo < 0: closed past nominal, hi = the open stroke); fixed[k]
    the k-th finger's slide body (or []). Checks every pair of travel sweeps, each sweep
    against the other fingers' slide bodies, and every pair of slide bodies; convex as
    check_closed (the sweeps' Swept bounds are tried before their exact hulls are built)."""
    convex = convex or [[Convex(q) for q in f.pieces] for f in fingers]
    bounds = [[Swept(c, lo * f.opening, hi * f.opening) for c in cs] for f, cs, (lo, hi) in zip(fingers, convex, ranges)]
    hulls = _Lazy(lambda k: travel_hulls(fingers[k], *ranges[k]))
    sweeps = _Lazy(lambda k: union(hulls[k]))  # evaluated only where a boolean is needed
    boxes = [[Convex(e)] for e in fixed]

    def meet(a, b, pa, pb):
        return 0.0 if convex_apart(pa, pb) else overlap(a, b)

    def meet_sweep(i, b, pb):  # finger i's travel sweep against b (a sweep's index or a solid)
        if convex_apart(bounds[i], bounds[b] if isinstance(b, int) else pb):
            return 0.0
        return meet(sweeps[i], sweeps[b] if isinstance(b, int) else b, hulls[i], hulls[b] if isinstance(b, int) else pb)

    rows = []
    for i, j in itertools.combinations(range(len(fingers)), 2):
        row = {"fingers": [i + 1, j + 1], "travel_overlap_mm3": meet_sweep(i, j, None),
               "travel_gap_mm": gap(sweeps[i], sweeps[j]) if report else math.nan}
        if fixed:
            row["slide_overlap_mm3"] = max(meet_sweep(i, fixed[j], boxes[j]), meet_sweep(j, fixed[i], boxes[i]),
                                           meet(fixed[i], fixed[j], boxes[i], boxes[j]))
            row["slide_gap_mm"] = (min(gap(sweeps[i], fixed[j]), gap(sweeps[j], fixed[i]), gap(fixed[i], fixed[j]))
                                   if report else math.nan)
        rows.append(row)
    ok = all(r["travel_overlap_mm3"] <= tol and r.get("slide_overlap_mm3", 0.0) <= tol for r in rows)
    return {"ok": ok, "tolerance_mm3": tol, "pairs": rows, "travel_mm": [list(map(float, r)) for r in ranges],
            "worst_overlap_mm3": max(max(r["travel_overlap_mm3"], r.get("slide_overlap_mm3", 0.0)) for r in rows),
            "min_gap_mm": min(min(r["travel_gap_mm"], r.get("slide_gap_mm", math.inf)) for r in rows)}
