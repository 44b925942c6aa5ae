"""Contact candidates on a part's surface: points, outward normals, tangents t1.

docs/design.md §2, "Contacts" (normative): contact i is a point p_i on the surface,
its outward unit normal n_i, and the unit tangent t1_i = the unit projection
onto the tangent plane of the first edge v1 - v0 of the mesh face the point
lies on (that face's vertices in stored order); the face normal is
n = unit((v1 - v0) x (v2 - v0)), outward because PartMesh winding is outward.
A part gets exactly the number of contacts asked for.

Sampling: M = max(20 n, 2000) area-weighted uniform surface points (face by
inverse CDF on cumulative areas, barycentric by the square-root rule of
Osada et al. 2002, "Shape distributions", sec. 4.2), then greedy farthest-point
selection down to n (Gonzalez 1985), starting from the first sample, with
Euclidean distances in mm. Everything is plain numpy on a seeded
``default_rng``: the same mesh, n and seed give bit-identical contacts, and
the sample commutes with rigid motions of the mesh (same faces, same
barycentric coordinates).
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from .errors import GripError
from .mesh import PartMesh

TIE_TOL_MM = 1e-9  # closest_surface: distances within this of the minimum tie -> lowest face id
CLOSEST_PAIRS = 1 << 18  # (query, face) pairs closest_surface handles at a time
_INDEX: "weakref.WeakKeyDictionary[PartMesh, tuple]" = weakref.WeakKeyDictionary()


@dataclass(frozen=True, eq=False)
class Contacts:
    """Contact candidates in the part frame (docs/design.md §2).

    points: (n, 3) float64 mm, on the surface.
    normals: (n, 3) float64 outward unit face normals.
    tangents: (n, 3) float64 unit t1 (the tangent rule), perpendicular to normals.
    face_ids: (n,) int64 index into PartMesh.faces of the face each point lies on.
    Arrays are read-only; equality is identity.
    """

    points: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    face_ids: np.ndarray

    def __len__(self) -> int:
        return len(self.face_ids)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit face normals unit((v1 - v0) x (v2 - v0)), (nf, 3) float64.

    vertices (nv, 3) f8 mm, faces (nf, 3) int. Zero-area faces get (0, 0, 0).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return _unit(cross)


def tangent_rule(vertices: np.ndarray, faces: np.ndarray, face_ids: np.ndarray,
                 normals: np.ndarray) -> np.ndarray:
    """t1 per contact: unit(e - (e . n) n), e = v1 - v0 of faces[face_ids] (docs/design.md §2).

    vertices (nv, 3) f8 mm; faces (nf, 3) int in stored order; face_ids (k,)
    int; normals (k, 3) unit. Returns (k, 3) float64 unit tangents. With the
    face's own normal e is already in-plane and t1 = unit(v1 - v0). Only if
    e is (numerically) parallel to a caller-given normal, the second edge
    v2 - v0 is projected instead.
    """
    v = np.asarray(vertices, dtype=np.float64)
    tri = np.asarray(faces, dtype=np.int64)[np.asarray(face_ids, dtype=np.int64)]
    n = np.asarray(normals, dtype=np.float64)
    e = v[tri[:, 1]] - v[tri[:, 0]]
    t = e - np.einsum("ij,ij->i", e, n)[:, None] * n
    bad = np.linalg.norm(t, axis=1) <= 1e-12 * np.linalg.norm(e, axis=1)
    if bad.any():
        e2 = v[tri[bad, 2]] - v[tri[bad, 0]]
        t[bad] = e2 - np.einsum("ij,ij->i", e2, n[bad])[:, None] * n[bad]
    return _unit(t)


def sample_contacts(mesh: PartMesh, n: int, seed: int) -> Contacts:
    """Exactly n evenly spread, seeded, deterministic contacts on the mesh surface.

    mesh: PartMesh (outward winding). n: number of contacts (>= 3). seed:
    numpy default_rng seed. Returns Contacts in farthest-point order (the
    first is the first raw sample). Works for any face count, including
    fewer faces than n. Raises GripError when n < 3.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
        raise GripError(f"contacts per part must be an integer >= 3, got {n!r}")
    n = int(n)
    points, face_ids = raw_sample(mesh, max(20 * n, 2000), seed)
    keep = farthest_points(points, n)
    return _contacts(mesh, points[keep], face_ids[keep])


def raw_sample(mesh: PartMesh, m: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """m area-weighted uniform surface points: ((m, 3) f8 mm, (m,) i8 face ids).

    Draw order from default_rng(seed): m face uniforms, then (m, 2) barycentric
    uniforms; p = (1 - sqrt r1) v0 + sqrt r1 (1 - r2) v1 + sqrt r1 r2 v2
    (Osada et al. 2002). Zero-area faces are never chosen.
    """
    v, f = mesh.vertices, mesh.faces
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    cdf = np.cumsum(area)
    rng = np.random.default_rng(seed)
    u = rng.random(m) * cdf[-1]
    r = rng.random((m, 2))
    last = int(np.flatnonzero(area > 0)[-1])
    fid = np.minimum(np.searchsorted(cdf, u, side="right"), last).astype(np.int64)
    s = np.sqrt(r[:, :1])
    w0, w1, w2 = 1.0 - s, s * (1.0 - r[:, 1:]), s * r[:, 1:]
    return w0 * a[fid] + w1 * b[fid] + w2 * c[fid], fid


def farthest_points(points: np.ndarray, n: int) -> np.ndarray:
    """Greedy farthest-point selection (Gonzalez 1985) of n indices, first index 0.

    points (m, 3) f8 mm, n <= m. Each step takes the point with the largest
    distance to the chosen set (ties: lowest index). Returns (n,) int64.
    """
    m = len(points)
    if n > m:
        raise ValueError(f"cannot select {n} of {m} points")
    x, y, z = (np.ascontiguousarray(points[:, k]) for k in range(3))
    best = np.full(m, np.inf)
    d = np.empty(m)
    tmp = np.empty(m)
    chosen = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(n):
        chosen[i] = k
        np.subtract(x, x[k], out=d)
        np.multiply(d, d, out=d)
        for coord in (y, z):
            np.subtract(coord, coord[k], out=tmp)
            np.multiply(tmp, tmp, out=tmp)
            np.add(d, tmp, out=d)
        np.minimum(best, d, out=best)
        k = int(np.argmax(best))
    return chosen


def closest_surface(mesh: PartMesh, points: np.ndarray) -> Contacts:
    """Closest surface point of the mesh for each query point, as Contacts.

    points (m, 3) f8 mm, part frame. For each query the exact closest point
    over all faces of positive area (closest point on a triangle: Ericson,
    "Real-Time Collision Detection", 2005, sec. 5.1.5); faces whose distance
    is within TIE_TOL_MM of the minimum tie, and the lowest face id wins.
    Normals are that face's outward normal, tangents the tangent rule.
    Candidate faces are pruned exactly: a face whose bounding sphere lies
    farther than the nearest vertex cannot hold the closest point. The search
    structures are built once per mesh object and cached while it lives;
    batch the queries of one mesh into one call where possible.
    """
    q = np.asarray(points, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 3 or not np.isfinite(q).all():
        raise ValueError(f"query points must be a finite (m, 3) array, got shape {q.shape}")
    tri, live, centre, radius, vertex_tree, centre_tree = _surface_index(mesh)
    upper = vertex_tree.query(q)[0]
    balls = centre_tree.query_ball_point(q, upper + radius.max() + TIE_TOL_MM)
    sizes = np.fromiter((len(b) for b in balls), dtype=np.int64, count=len(q))
    out_p = np.empty_like(q)
    out_f = np.empty(len(q), dtype=np.int64)
    ends = np.cumsum(sizes)
    a = 0
    while a < len(q):  # queries in batches of about CLOSEST_PAIRS (query, face) pairs
        b = max(a + 1, int(np.searchsorted(ends, (ends[a - 1] if a else 0) + CLOSEST_PAIRS, side="right")))
        out_p[a:b], out_f[a:b] = _closest_batch(q, a, b, balls, sizes, tri, live, centre, radius, upper)
        a = b
    return _contacts(mesh, out_p, out_f)


def _closest_batch(q, a: int, b: int, balls, sizes, tri, live, centre, radius, upper):
    """closest_surface for queries a..b-1: every (query, candidate face) pair at once. Returns the
    points ``(b - a, 3)`` and face ids ``(b - a,)``: per query the closest of its faces whose bounding
    sphere is near enough, ties within TIE_TOL_MM to the lowest face id."""
    import itertools

    qi = np.repeat(np.arange(a, b), sizes[a:b])
    cand = np.fromiter(itertools.chain.from_iterable(balls[a:b]), dtype=np.int64, count=len(qi))
    near = np.linalg.norm(centre[cand] - q[qi], axis=1) - radius[cand] <= upper[qi] + TIE_TOL_MM
    qi, ids = qi[near], live[cand[near]]
    cp = closest_on_triangles(q[qi], tri[ids])
    dist = np.linalg.norm(cp - q[qi], axis=1)
    start = np.searchsorted(qi, np.arange(a, b))
    if len(qi) == 0 or (np.diff(np.append(start, len(qi))) == 0).any():
        raise ValueError("a query point has no candidate face (a mesh vertex on no face of positive area)")
    lowest = np.minimum.reduceat(dist, start)
    key = np.where(dist <= lowest[qi - a] + TIE_TOL_MM, ids, np.iinfo(np.int64).max)
    pick = np.lexsort((key, qi))[start]  # per query (sorted) its smallest key
    return cp[pick], ids[pick]


def _surface_index(mesh: PartMesh):
    """Per-mesh search structures for closest_surface, cached while the mesh lives.

    Returns (triangles (nf,3,3), live (k,) ids of faces with positive area,
    centre (k,3) and radius (k,) of their vertex-centroid bounding spheres,
    cKDTree of the vertices, cKDTree of the centres).
    """
    index = _INDEX.get(mesh)
    if index is None:
        from scipy.spatial import cKDTree

        tri = mesh.vertices[mesh.faces]
        live = np.flatnonzero(np.any(face_normals(mesh.vertices, mesh.faces) != 0.0, axis=1))
        centre = tri[live].mean(axis=1)
        radius = np.max(np.linalg.norm(tri[live] - centre[:, None, :], axis=2), axis=1)
        index = (tri, live, centre, radius, cKDTree(mesh.vertices), cKDTree(centre))
        _INDEX[mesh] = index
    return index


def closest_on_triangles(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Closest point of triangle k to point k (Ericson 2005, sec. 5.1.5), vectorised.

    p (k, 3) f8, tri (k, 3, 3) f8 (vertices a, b, c). Returns (k, 3) f8.
    """
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac = b - a, c - a
    dot = lambda x, y: np.einsum("ij,ij->i", x, y)  # noqa: E731
    ap, bp, cp = p - a, p - b, p - c
    d1, d2, d3 = dot(ab, ap), dot(ac, ap), dot(ab, bp)
    d4, d5, d6 = dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = 1.0 / (va + vb + vc)
    conditions = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
    ]
    choices = [a, b, a + t_ab[:, None] * ab, c, a + t_ac[:, None] * ac,
               b + t_bc[:, None] * (c - b)]
    inside = a + (vb * denom)[:, None] * ab + (vc * denom)[:, None] * ac
    region = np.select(conditions, list(range(6)), default=6)
    stack = np.stack(choices + [inside], axis=0)
    return stack[region, np.arange(len(p))]


def _contacts(mesh: PartMesh, points: np.ndarray, face_ids: np.ndarray) -> Contacts:
    """Assemble read-only Contacts: face normals and the tangent rule at face_ids."""
    normals = face_normals(mesh.vertices, mesh.faces[face_ids])
    tangents = tangent_rule(mesh.vertices, mesh.faces, face_ids, normals)
    arrays = [np.ascontiguousarray(x) for x in (points, normals, tangents, face_ids)]
    for x in arrays:
        x.setflags(write=False)
    return Contacts(*arrays)


def _unit(x: np.ndarray) -> np.ndarray:
    """Row-normalise (k, 3); zero rows stay zero."""
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    return np.divide(x, norm, out=np.zeros_like(x), where=norm > 0)
