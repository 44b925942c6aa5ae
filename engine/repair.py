"""Mesh repair: validated arrays -> one closed, consistently and outward-wound solid and its mass properties.

What a CAD export usually gets wrong, repaired for engine/mesh.py (the loading) by
:func:`repair_solid`; a mesh whose volume or centre of mass cannot be trusted is refused
with a one-line :class:`GripError`.

Repair pipeline (each step that changes something adds a line to
``PartMesh.repairs``):

1. merge duplicate vertices (exact, then within 1e-6 of the bounding-box
   diagonal; STL and cascadio's per-B-rep-face GLB split every vertex);
2. drop faces that use a vertex twice (degenerate) and repeated faces;
3. make the winding consistent across every shared edge (spanning forest
   over the face adjacency, parity by pointer jumping);
4. fill small holes (a 3-edge hole, or up to 16 edges whose perimeter is at
   most 5 % of the bounding-box diagonal) with a fan of triangles;
5. orient every closed shell outward: positive signed volume, except shells
   nested inside an odd number of other shells (cavities), which face inward
   (inside test: generalized winding number, Jacobson et al. 2013).

Mass properties of the closed mesh use the signed-tetrahedron decomposition
(Eberly, "Polyhedral Mass Properties", 2002): V = sum det(a, b, c) / 6 and
com = sum V_f (a + b + c) / 4 / V, about the bounding-box centre.

Not checked: self-intersection (trimesh has no cheap exact test); a
self-intersecting closed mesh is accepted and its volume is the signed one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import GripError

MERGE_TOL_REL = 1e-6          # vertex merge radius / bounding-box diagonal
HOLE_MAX_EDGES = 16
HOLE_MAX_PERIMETER_REL = 0.05  # hole perimeter / bounding-box diagonal
VOLUME_EPS_REL = 1e-12         # volume below this * diag^3 counts as zero


@dataclass(frozen=True, eq=False)
class Solid:
    """A repaired mesh: vertices (nv, 3) float64 mm, faces (nf, 3) int64 outward wound, its
    volume (mm^3) and centre of mass com (3,) mm (the convex hull's when open), whether it is
    watertight, and n_bodies its edge-connected shells (orientable patches when open)."""

    vertices: np.ndarray
    faces: np.ndarray
    volume: float
    com: np.ndarray
    watertight: bool
    n_bodies: int


def repair_solid(v: np.ndarray, f: np.ndarray, source: str, allow_open: bool, repairs: list[str],
                 open_note: str) -> Solid:
    """Repair validated arrays (v (nv, 3) float64 mm, f (nf, 3) int64) into an outward-wound solid;
    see the module docstring for the steps. Each step that changes something appends a line to
    ``repairs``, ``open_note`` last when the mesh stays open (accepted only with ``allow_open``).
    GripError (naming ``source``) when fewer than 4 faces remain, the mesh is not orientable, not
    watertight without ``allow_open``, or encloses no volume."""
    v, f = _clean(v, f, repairs)
    if len(f) < 4:
        raise GripError(f"only {len(f)} usable faces after repair (a solid needs at least 4)",
                        path=source)
    diag = float(np.linalg.norm(v.max(0) - v.min(0)))
    f, flipped, patch = _orient(v, f, source)
    f, patch, flipped = _fill_holes(v, f, flipped, patch, diag, repairs, source)
    _, _, count, start = _edges(f)
    n_open, n_nonmanifold = int(np.sum(start & (count == 1))), int(np.sum(start & (count > 2)))
    watertight = n_open == 0 and n_nonmanifold == 0
    if not watertight and not allow_open:
        raise GripError(f"mesh is not watertight after repair ({n_open} open edges, "
                        f"{n_nonmanifold} non-manifold edges): close it in CAD, or pass "
                        "--allow-open to take the centre of mass from its convex hull",
                        path=source)
    out = _outward_closed(v, f, patch) if watertight else _outward_open(v, f, patch, source)
    f[out] = f[out][:, [0, 2, 1]]
    flipped[out] ^= True
    n_flip = int(np.count_nonzero(flipped))
    if n_flip:
        repairs.append(f"fixed winding of {n_flip} faces")
    if watertight:
        volume, com = _mass_properties(v, f)
    else:
        volume, com = _hull_properties(v, source)
        repairs.append(open_note)
    if not np.isfinite(volume) or volume <= VOLUME_EPS_REL * diag ** 3:
        raise GripError(f"mesh encloses zero or negative volume ({volume:.3g} mm^3)", path=source)
    return Solid(v, f, float(volume), com, watertight, int(patch.max()) + 1)


def _clean(v: np.ndarray, f: np.ndarray, repairs: list[str]):
    """Drop unused vertices, merge duplicates, drop degenerate and repeated faces."""
    n_in = len(v)
    v, f = _drop_unused(v, f)
    if len(v) < n_in:
        repairs.append(f"removed {n_in - len(v)} unused vertices")
    v, index = _merge_vertices(v)
    if len(v) < len(index):
        repairs.append(f"merged {len(index) - len(v)} duplicate vertices")
    f = index[f]
    degenerate = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    if degenerate.any():
        repairs.append(f"removed {int(degenerate.sum())} degenerate faces")
        f = f[~degenerate]
    if len(f):
        first, _ = _unique_rows(np.sort(f, axis=1))
        if len(first) < len(f):
            repairs.append(f"removed {len(f) - len(first)} duplicate faces")
            f = f[np.sort(first)]
    return _drop_unused(v, f)


def _drop_unused(v: np.ndarray, f: np.ndarray):
    """Keep only the vertices some face uses, in their order; re-index faces."""
    used = np.flatnonzero(np.bincount(f.reshape(-1), minlength=len(v)))
    if len(used) == len(v):
        return v, f
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return v[used], remap[f]


def _unique_rows(a: np.ndarray):
    """Exact unique rows of (n, 3) a by a stable lexsort.

    Returns (first (k,) lowest original index of each distinct row, in sorted
    row order; inverse (n,) group of every row).
    """
    order = np.lexsort((a[:, 2], a[:, 1], a[:, 0]))
    s = a[order]
    start = np.ones(len(a), dtype=bool)
    start[1:] = np.any(s[1:] != s[:-1], axis=1)
    inverse = np.empty(len(a), dtype=np.int64)
    inverse[order] = np.cumsum(start) - 1
    return order[start], inverse


def _merge_vertices(v: np.ndarray):
    """Merge vertices closer than MERGE_TOL_REL * diagonal (union of close pairs).

    Returns (merged (k,3): each the coordinates of its group's first vertex, in
    order of first appearance; index (nv,) new index of every input vertex).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    first, inverse = _unique_rows(v)
    uniq = v[first]
    tol = MERGE_TOL_REL * float(np.linalg.norm(v.max(0) - v.min(0)))
    pairs = cKDTree(uniq).query_pairs(tol, output_type="ndarray") if tol > 0 else []
    if len(pairs):
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                           shape=(len(uniq), len(uniq)))
        n_groups, label = connected_components(graph, directed=False)
    else:
        n_groups, label = len(uniq), np.arange(len(uniq))
    group_first = np.full(n_groups, len(v), dtype=np.int64)
    np.minimum.at(group_first, label, first)
    order = np.argsort(group_first, kind="stable")
    rank = np.empty(n_groups, dtype=np.int64)
    rank[order] = np.arange(n_groups)
    return v[group_first[order]], rank[label[inverse]]


# ----------------------------------------------------------------------------- topology
def _edges(f: np.ndarray):
    """Half-edges (face k owns half-edges 3k, 3k+1, 3k+2) grouped by undirected edge.

    Returns (hedge (3nf,) half-edge ids sorted by edge key, forward (3nf,) bool
    u < v, count (3nf,) multiplicity of its edge, start (3nf,) bool first
    half-edge of its edge group), all in that sorted order.
    """
    he = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    lo, hi = np.minimum(he[:, 0], he[:, 1]), np.maximum(he[:, 0], he[:, 1])
    key = lo * (int(f.max()) + 1) + hi
    order = np.argsort(key, kind="stable")
    key = key[order]
    start = np.ones(len(key), dtype=bool)
    start[1:] = key[1:] != key[:-1]
    group = np.cumsum(start) - 1
    count = np.bincount(group)[group]
    return order, (he[order, 0] < he[order, 1]), count, start


def _orient(v: np.ndarray, f: np.ndarray, source: str):
    """Make the winding consistent across every manifold edge.

    Each edge-connected patch keeps the winding of its lowest-numbered face;
    a face's flip is the XOR of "same direction" labels along its path in a
    breadth-first spanning forest (pointer jumping, O(nf log nf)).
    Returns (faces (nf,3) re-wound copy, flipped (nf,) bool, patch (nf,) i8).
    Raises GripError when the surface is not orientable.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    nf = len(f)
    hedge, forward, count, start = _edges(f)
    face = hedge // 3
    pair = np.flatnonzero(start & (count == 2))
    fa, fb = face[pair], face[pair + 1]
    same = forward[pair] == forward[pair + 1]
    graph = coo_matrix((np.ones(len(pair)), (fa, fb)), shape=(nf, nf)).tocsr()
    n_patch, patch = connected_components(graph, directed=False)
    roots = np.full(n_patch, nf, dtype=np.int64)
    np.minimum.at(roots, patch, np.arange(nf))
    rows = np.concatenate([fa, np.full(n_patch, nf)])
    cols = np.concatenate([fb, roots])
    forest = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(nf + 1, nf + 1)).tocsr()
    _, pred = breadth_first_order(forest, nf, directed=False, return_predecessors=True)
    anc = pred[:nf].astype(np.int64)
    anc[roots] = roots
    lo, hi = np.minimum(fa, fb), np.maximum(fa, fb)
    keys = lo * nf + hi
    korder = np.argsort(keys, kind="stable")
    child = np.arange(nf)
    q = np.minimum(child, anc) * nf + np.maximum(child, anc)
    pos = np.clip(np.searchsorted(keys[korder], q), 0, max(len(keys) - 1, 0))
    parity = np.zeros(nf, dtype=bool) if len(keys) == 0 else same[korder][pos]
    parity[roots] = False
    while np.any(anc != anc[anc]):
        parity = parity ^ parity[anc]
        anc = anc[anc]
    parity = parity ^ parity[anc]
    if np.any(same ^ parity[fa] ^ parity[fb]):
        raise GripError("mesh is not orientable (a Moebius-like surface has no outside)",
                        path=source)
    out = f.copy()
    out[parity] = out[parity][:, [0, 2, 1]]
    return out, parity.copy(), patch.astype(np.int64)


def _boundary_loops(f: np.ndarray) -> list[list[int]]:
    """Simple boundary loops, each a vertex list in the direction of its faces' half-edges.

    Loops through a vertex with several outgoing boundary edges are skipped.
    """
    hedge, _, count, _ = _edges(f)
    bnd = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)[np.sort(hedge[count == 1])]
    if len(bnd) == 0 or len(bnd) > 100_000:
        return []
    nxt: dict[int, int] = {}
    pinched: set[int] = set()
    for a, b in bnd.tolist():
        if a in nxt:
            pinched.add(a)
        nxt[a] = b
    loops, seen = [], set()
    for a0 in sorted(nxt):
        if a0 in seen:
            continue
        loop, a, ok = [], a0, True
        while a not in seen:
            seen.add(a)
            loop.append(a)
            ok &= a not in pinched and a in nxt
            a = nxt.get(a, a0)
        if ok and a == a0 and len(loop) >= 3:
            loops.append(loop)
    return loops


def _fill_holes(v, f, flipped, patch, diag, repairs, source):
    """Fan-fill small simple boundary loops, then re-orient when anything was added."""
    new, sizes = [], []
    for loop in _boundary_loops(f):
        pts = v[loop]
        perimeter = float(np.sum(np.linalg.norm(pts - np.roll(pts, -1, axis=0), axis=1)))
        small = len(loop) <= HOLE_MAX_EDGES and perimeter <= HOLE_MAX_PERIMETER_REL * diag
        if len(loop) == 3 or small:
            new.extend([loop[0], loop[i + 1], loop[i]] for i in range(1, len(loop) - 1))
            sizes.append(len(loop))
    if sizes:
        repairs.append(f"filled {len(sizes)} small holes (up to {max(sizes)} edges)")
    if not new:
        return f, patch, flipped
    g = np.concatenate([f, np.asarray(new, dtype=np.int64)])
    g, again, patch = _orient(v, g, source)
    flipped = np.concatenate([flipped, np.zeros(len(new), dtype=bool)]) ^ again
    return g, patch, flipped


# ----------------------------------------------------------------------------- orientation
def _signed_volumes(v: np.ndarray, f: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(nf,) signed tetra volumes det(a-o, b-o, c-o)/6, mm^3 (Eberly 2002)."""
    a, b, c = v[f[:, 0]] - origin, v[f[:, 1]] - origin, v[f[:, 2]] - origin
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0


def _winding_number(v: np.ndarray, f: np.ndarray, p: np.ndarray) -> float:
    """Generalized winding number of the closed surface (v, f) at point p (3,).

    Solid angle per triangle by Van Oosterom & Strackee (1983); Jacobson et al. 2013.
    """
    a, b, c = v[f[:, 0]] - p, v[f[:, 1]] - p, v[f[:, 2]] - p
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc
           + np.einsum("ij,ij->i", a, c) * lb + np.einsum("ij,ij->i", b, c) * la)
    return float(np.sum(2.0 * np.arctan2(num, den)) / (4.0 * np.pi))


def _outward_closed(v: np.ndarray, f: np.ndarray, patch: np.ndarray) -> np.ndarray:
    """Faces to flip so each shell faces out of the material.

    A shell inside an odd number of other shells (a cavity) gets negative
    signed volume, every other shell positive. Returns (nf,) bool.
    """
    origin = 0.5 * (v.min(0) + v.max(0))
    vol = np.bincount(patch, weights=_signed_volumes(v, f, origin))
    n = len(vol)
    depth = np.zeros(n, dtype=np.int64)
    if n > 1:
        lo = np.full((n, 3), np.inf)
        hi = np.full((n, 3), -np.inf)
        fv = v[f]
        np.minimum.at(lo, patch, fv.min(axis=1))
        np.maximum.at(hi, patch, fv.max(axis=1))
        probe = fv.mean(axis=1)
        first = np.full(n, len(f), dtype=np.int64)
        np.minimum.at(first, patch, np.arange(len(f)))
        for a in range(n):
            inside = np.all(lo <= lo[a], axis=1) & np.all(hi >= hi[a], axis=1)
            inside[a] = False
            for b in np.flatnonzero(inside):
                w = _winding_number(v, f[patch == b], probe[first[a]])
                depth[a] += abs(w) > 0.5
    want = np.where(depth % 2 == 0, 1.0, -1.0)
    return (np.sign(vol) != want)[patch]


def _outward_open(v: np.ndarray, f: np.ndarray, patch: np.ndarray, source: str) -> np.ndarray:
    """Faces to flip so each open patch faces away from its vertices' hull centre."""
    centre = _hull_properties(v, source)[1]
    vol = np.bincount(patch, weights=_signed_volumes(v, f, centre))
    return (vol < 0)[patch]


# ----------------------------------------------------------------------------- mass properties
def _mass_properties(v: np.ndarray, f: np.ndarray) -> tuple[float, np.ndarray]:
    """Volume (mm^3) and centre of mass (3,) mm of the closed mesh (Eberly 2002)."""
    origin = 0.5 * (v.min(0) + v.max(0))
    vol = _signed_volumes(v, f, origin)
    total = float(vol.sum())
    if total == 0.0:
        return 0.0, origin
    centroids = (v[f[:, 0]] + v[f[:, 1]] + v[f[:, 2]] - 3.0 * origin) / 4.0
    return total, origin + (vol @ centroids) / total


def _hull_properties(v: np.ndarray, source: str) -> tuple[float, np.ndarray]:
    """Volume and centre of mass of the convex hull of the vertices (allow_open rule)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(v)
    except QhullError:
        raise GripError("open mesh is flat: its convex hull has no volume", path=source) from None
    apex = v[hull.vertices].mean(axis=0)
    tri = v[hull.simplices] - apex
    vol = np.abs(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))) / 6.0
    total = float(vol.sum())
    return total, apex + (vol @ (tri.sum(axis=1) / 4.0)) / total
