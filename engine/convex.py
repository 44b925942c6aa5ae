"""Convex pieces of a closed mesh for the physics check, and the mass properties of a solid.

MuJoCo collides a mesh geom as its convex hull, so a non-convex part or finger must be
given as a union of convex pieces (docs/simulate.md, "Convex pieces"). Two decomposers:

- "cuts" (the default): exact plane cuts with manifold3d. The mesh is split by planes,
  always the piece of largest concavity first, until every piece's concavity is at most
  ``tol_mm`` or ``max_pieces`` pieces exist. The pieces partition the solid exactly (their
  volumes sum to its volume), and each piece's hull exceeds it by at most its concavity.
  A piece's split plane is the best, by the larger concavity of the two halves, of the
  planes through its deepest point normal to the coordinate and principal axes and of its
  principal mid-planes (the cut-at-the-deepest-point rule of approximate convex
  decomposition: Lien and Amato, "Approximate convex decomposition of polyhedra", 2007).
- "coacd": CoACD (Wei et al., "Approximate Convex Decomposition for 3D Meshes with
  Collision-Aware Concavity and Tree Search", SIGGRAPH 2022) at a concavity threshold, with
  a fixed seed. Measured slower by 5-50x on exported fingers and without a bound in mm
  (docs/simulate.md); kept for comparison.

Concavity of a piece (``concavity``): the largest depth of a point of its surface
(vertices, face centroids, edge midpoints) below the boundary of its convex hull, mm: how far
the hull, which MuJoCo collides, reaches beyond the real surface. ``surface_depth`` measures
the same for the whole mesh against all the pieces' hulls (each piece's hull may also reach
over a neighbour's surface); both are sampled, not exact maxima (docs/simulate.md). ``mass_properties``: the
volume, centre of mass and inertia of a closed mesh (signed tetrahedra: Tonon, J. Math.
Stat. 2005, via trimesh.triangles.mass_properties). Pure computation: arrays in, arrays out.
"""
from __future__ import annotations

import dataclasses
import heapq
from dataclasses import dataclass

import numpy as np

from gripdesign.engine.errors import GripError

INSTALL_HINT = "pip install 'gripdesign[sim]'"
MIN_PIECE_MM3 = 1e-3  # a cut leaving a piece smaller than this is not taken
_AXES = np.eye(3)


@dataclass(frozen=True)
class Pieces:
    """Convex pieces of a mesh: hulls [(k,3) vertices, mm, the mesh's frame]; concavity: the
    largest piece concavity, mm (what "cuts" bounds); method "hull" | "cuts" | "coacd"; exact: the
    pieces partition the solid; depth: ``surface_depth`` of the mesh in the hulls, mm (measured)."""

    hulls: tuple
    concavity: float
    method: str
    exact: bool
    depth: float = 0.0


def hull_equations(points: np.ndarray) -> np.ndarray:
    """(h,4) outward facet planes (n, d), n unit, n.x + d <= 0 inside, of the hull of (n,3) points."""
    from scipy.spatial import ConvexHull

    return ConvexHull(np.asarray(points, dtype=np.float64)).equations


def _samples(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Surface points of a triangle mesh: its vertices, face centroids and edge midpoints."""
    tri = vertices[faces]
    mid = 0.5 * (tri + np.roll(tri, -1, axis=1)).reshape(-1, 3)
    return np.vstack([vertices, tri.mean(axis=1), mid])


def concavity(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, np.ndarray]:
    """(depth mm, the deepest point (3,)) of a closed mesh's surface below its hull boundary."""
    eq = hull_equations(vertices)
    pts = _samples(vertices, faces)
    depth = -(pts @ eq[:, :3].T + eq[:, 3]).max(axis=1)
    i = int(np.argmax(depth))
    return max(0.0, float(depth[i])), pts[i]


def _arrays(solid) -> tuple[np.ndarray, np.ndarray]:
    mesh = solid.to_mesh64()
    return np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3], np.asarray(mesh.tri_verts, dtype=np.int64)


def _planes(vertices: np.ndarray, deep: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """Candidate cut planes (unit normal, offset) of a piece (module docstring)."""
    c = vertices.mean(axis=0)
    axes = np.linalg.svd(vertices - c, full_matrices=False)[2]
    out = [(n, float(n @ deep)) for n in np.vstack([_AXES, axes])]
    for n in axes:
        h = vertices @ n
        out.append((n, float(0.5 * (h.min() + h.max()))))
    return out


def _bodies(solid) -> list:
    """The connected bodies of a solid, without the zero-volume sheets a cut can leave."""
    return [b for b in solid.decompose() if b.volume() > MIN_PIECE_MM3]


def _split(solid, vertices: np.ndarray, deep: np.ndarray):
    """The best cut of a piece: [(body, concavity, deepest point, vertices)] of the bodies on both
    sides of it (a half may fall apart into several), or None when no plane cuts it."""
    best = None
    for n, off in _planes(vertices, deep):
        a, b = solid.split_by_plane([float(x) for x in n], off)
        if a.is_empty() or b.is_empty() or min(a.volume(), b.volume()) < MIN_PIECE_MM3:
            continue
        bodies = []
        for s in _bodies(a) + _bodies(b):
            v, f = _arrays(s)
            bodies.append((s, *concavity(v, f), v))
        cost = max(x[1] for x in bodies)
        if best is None or cost < best[0] - 1e-12:
            best = (cost, bodies)
    return None if best is None else best[1]


def cut_pieces(vertices: np.ndarray, faces: np.ndarray, tol_mm: float, max_pieces: int) -> Pieces:
    """Exact plane-cut decomposition of a closed, outward-wound mesh (module docstring)."""
    from gripdesign.engine.fingers import to_manifold

    heap, done, order = [], [], 0
    for solid in _bodies(to_manifold(vertices, faces)):
        v, f = _arrays(solid)
        heap.append((-concavity(v, f)[0], order, solid, concavity(v, f)[1], v))
        order += 1
    heapq.heapify(heap)
    while heap:
        neg, _, piece, deep, v = heapq.heappop(heap)
        if -neg <= tol_mm or len(done) + len(heap) + 1 >= max_pieces:
            done.append((-neg, v))
            continue
        halves = _split(piece, v, deep)
        if halves is None:
            done.append((-neg, v))
            continue
        for s, d, p, hv in halves:
            heapq.heappush(heap, (-d, order, s, p, hv))
            order += 1
    return _pieces([v for _, v in done], max(d for d, _ in done), "cuts" if len(done) > 1 else "hull", True)


def _pieces(hulls: list[np.ndarray], worst: float, method: str, exact: bool) -> Pieces:
    """Pieces with each hull reduced to its hull vertices, in a stable order (by centroid)."""
    from scipy.spatial import ConvexHull

    reduced = [np.ascontiguousarray(h[ConvexHull(h).vertices]) for h in hulls]
    reduced.sort(key=lambda h: tuple(np.round(h.mean(axis=0), 6)) + (len(h),))
    return Pieces(tuple(reduced), float(worst), method, exact)


def coacd_module():
    """The coacd module, or GripError with the install hint."""
    try:
        import coacd
    except ImportError:
        raise GripError(f"the coacd decomposer is not installed: {INSTALL_HINT}") from None
    return coacd


def coacd_pieces(vertices: np.ndarray, faces: np.ndarray, threshold: float, max_pieces: int,
                 seed: int = 0) -> Pieces:
    """CoACD's pieces of a closed mesh at a concavity threshold (relative to its bounding box)."""
    coacd = coacd_module()
    coacd.set_log_level("error")
    found = coacd.run_coacd(coacd.Mesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)),
                            threshold=float(threshold), max_convex_hull=int(max_pieces), seed=int(seed))
    hulls = [np.asarray(v, dtype=np.float64) for v, _ in found]
    depth = surface_depth(vertices, faces, hulls)
    return _pieces(hulls, depth, "coacd", False)


def surface_depth(vertices: np.ndarray, faces: np.ndarray, hulls: list[np.ndarray]) -> float:
    """Largest depth (mm) of a point of the mesh's surface (its samples) inside some piece's
    hull, below that hull's boundary: how far the pieces' hulls reach beyond the surface."""
    pts = _samples(np.asarray(vertices, dtype=np.float64), np.asarray(faces))
    worst = 0.0
    for h in hulls:
        eq = hull_equations(h)
        worst = max(worst, float((-(pts @ eq[:, :3].T + eq[:, 3]).max(axis=1)).max()))
    return worst


def convex_pieces(vertices: np.ndarray, faces: np.ndarray, tol_mm: float, max_pieces: int = 64,
                  method: str = "cuts") -> Pieces:
    """Convex pieces of a closed mesh (mm): its own hull when its concavity is at most tol_mm,
    else the chosen decomposer ("cuts": tol_mm is the bound; "coacd": threshold tol_mm / the
    bounding-box diagonal)."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    depth, _ = concavity(v, f)
    if depth <= tol_mm:
        found = _pieces([v], depth, "hull", True)
    elif method == "coacd":
        diag = float(np.linalg.norm(np.ptp(v, axis=0)))
        found = coacd_pieces(v, f, min(1.0, max(0.01, tol_mm / diag)), max_pieces)
    else:
        try:
            found = cut_pieces(v, f, tol_mm, max_pieces)
        except GripError:  # not a closed manifold (an open part accepted with --allow-open): its hull stands in
            found = _pieces([v], depth, "hull", False)
    return dataclasses.replace(found, depth=surface_depth(v, f, list(found.hulls)))


def mass_properties(vertices: np.ndarray, faces: np.ndarray, density: float) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, centre of mass (3,), inertia tensor (3,3) about the centre of mass) of a closed,
    outward-wound mesh of uniform `density` (mass per unit volume, in the mesh's units)."""
    from trimesh.triangles import mass_properties as props

    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    p = props(tri, density=float(density), skip_inertia=False)
    return float(p.mass), np.asarray(p.center_mass, dtype=np.float64), np.asarray(p.inertia, dtype=np.float64)
