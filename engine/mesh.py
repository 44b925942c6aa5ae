"""Part loading: mesh and STEP files -> one repaired, validated, outward-wound solid.

A part is a closed triangle mesh in its own frame, in millimetres (docs/design.md
§1, "Units and frames"). Everything downstream (contacts, wrenches, rho, the centre
of mass) trusts it, so :func:`load_part` and :func:`mesh_from_arrays` repair
what a CAD export usually gets wrong and refuse, with a one-line
:class:`GripError`, any mesh whose volume or centre of mass cannot be trusted.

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

import contextlib
import os
import re
import stat
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import GripError
from .scales import RHO, TorqueScale

UNITS_TO_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
MAX_FILE_BYTES = 512 * 1024 * 1024
MAX_FACES = 5_000_000
MAX_COORD_MM = 1e6             # |coordinate| limit after scaling to mm (1 km): beyond it, wrong units
MIN_SIZE_MM = 1e-3             # bounding-box diagonal limit (1 um): below it, wrong units
MERGE_TOL_REL = 1e-6          # vertex merge radius / bounding-box diagonal
HOLE_MAX_EDGES = 16
HOLE_MAX_PERIMETER_REL = 0.05  # hole perimeter / bounding-box diagonal
VOLUME_EPS_REL = 1e-12         # volume below this * diag^3 counts as zero
STEP_TOL_LINEAR_MM = 0.01      # cascadio linear deflection (OCC model units: mm)
STEP_TOL_ANGULAR_RAD = 0.5     # cascadio angular deflection
OPEN_NOTE = "open mesh: centre of mass from convex hull (--allow-open)"

_MESH_TYPES = {".stl": "stl", ".obj": "obj", ".ply": "ply", ".off": "off",
               ".glb": "glb", ".gltf": "gltf"}
_STEP_TYPES = {".step", ".stp"}


@dataclass(frozen=True, eq=False)
class PartMesh:
    """A repaired part mesh in the part's own frame (mm; docs/internals.md, "Conventions").

    vertices: (nv, 3) float64, mm, part frame; every vertex is used by a face.
    faces: (nf, 3) int64 vertex indices, winding consistent and outward
        (counter-clockwise seen from outside; the right-hand normal of
        (v1 - v0) x (v2 - v0) points out of the material).
    com: (3,) float64 mm, centre of mass of the uniform solid (convex hull's
        when the mesh is open and was accepted with ``allow_open``).
    rho: float mm, max distance from com to a vertex (the default torque scale, docs/torque-scales.md).
    volume: float mm^3 > 0 (the convex hull's when open).
    repairs: human-readable notes of what was changed, in order.
    watertight: every edge shared by exactly two faces with opposite directions.
    n_bodies: number of edge-connected shells (orientable patches when open).
    torque_scale: the engine.scales.TorqueScale of the part's wrenches ("rho" as loaded; a stored
        part's mesh carries the scale its FCGS was computed on, so verification rates it the same).
    Arrays are read-only; equality is identity (``eq=False``: arrays do not compare).
    """

    vertices: np.ndarray
    faces: np.ndarray
    com: np.ndarray
    rho: float
    volume: float
    repairs: tuple[str, ...]
    watertight: bool
    n_bodies: int
    torque_scale: TorqueScale = RHO


# ----------------------------------------------------------------------------- loading
def load_part(path, units: str = "mm", allow_open: bool = False) -> PartMesh:
    """Load a part file, scale it to mm, repair it and validate it.

    Formats (by extension, case-insensitive): STL (ASCII and binary), OBJ, PLY,
    OFF, GLB/GLTF through trimesh; STEP/STP through cascadio (OpenCASCADE).
    ``units`` (mm | cm | m | in) scales mesh formats to mm; STEP carries its
    own units (cascadio writes metres, converted to mm) and ``units`` is
    ignored for it. Every geometry of a multi-mesh scene is placed by its scene
    transform and concatenated.

    ``allow_open=True`` is the opt-in for meshes that stay open after repair:
    such a mesh is accepted with ``watertight=False``, and its ``volume`` and
    ``com`` are those of the convex hull of its vertices (a uniform solid
    filling the hull); ``repairs`` then says so. Closed meshes are unaffected.

    Raises GripError (message names the file) for: a missing file, a
    directory or other non-regular file (FIFO, device), an unreadable or empty
    file, a file over 512 MiB, an unknown extension, unknown units, a garbage
    or truncated file, more than 5,000,000 faces, NaN/inf coordinates, a
    coordinate beyond 1e6 mm or a part smaller than 1e-3 mm across (after
    units), fewer than 4 usable faces, a non-orientable or (without
    ``allow_open``) non-watertight mesh, zero or negative volume.
    """
    path = Path(path)
    ext = _check_file(path)
    if units not in UNITS_TO_MM:
        raise GripError(f"unknown units {units!r} (use one of {', '.join(UNITS_TO_MM)})",
                        path=path)
    notes = []
    if ext in _STEP_TYPES:
        vertices, faces = _read_step(path)
        if units != "mm":
            notes.append(f"units {units!r} ignored: STEP carries its own units")
    else:
        if ext == ".stl":
            _check_stl(path)
        elif ext == ".obj":
            _check_obj(path)
        vertices, faces = _read_trimesh(path, _MESH_TYPES[ext])
        vertices = vertices * UNITS_TO_MM[units]
    return _build(vertices, faces, str(path), allow_open, notes)


def mesh_from_arrays(vertices, faces, source: str = "<arrays>",
                     allow_open: bool = False) -> PartMesh:
    """Repair and validate in-memory arrays exactly as :func:`load_part` does.

    vertices: (nv, 3) float mm, part frame. faces: (nf, 3) integer indices.
    ``source`` names the mesh in error messages. Raises GripError like load_part.
    """
    try:
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise GripError(f"vertices/faces are not numeric arrays ({exc})", path=source) from None
    return _build(v, f, source, allow_open, [])


def _check_file(path: Path) -> str:
    """Existence, kind, size and extension checks; returns the lower-case extension."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise GripError("no such file", path=path) from None
    except OSError as exc:
        raise GripError(f"cannot read file ({exc.strerror or exc})", path=path) from None
    if stat.S_ISDIR(st.st_mode):
        raise GripError("is a directory, not a part file", path=path)
    if not stat.S_ISREG(st.st_mode):  # a FIFO would block the read, a device never ends
        raise GripError("is not a regular file (a pipe, socket or device)", path=path)
    ext = path.suffix.lower()
    if ext not in _MESH_TYPES and ext not in _STEP_TYPES:
        known = ", ".join(sorted({*_MESH_TYPES, *_STEP_TYPES}))
        raise GripError(f"unknown part format {ext or '(no extension)'!r} (known: {known})",
                        path=path)
    if st.st_size == 0:
        raise GripError("file is empty", path=path)
    if st.st_size > MAX_FILE_BYTES:
        raise GripError(f"file is {st.st_size / 2**20:.1f} MiB, over the "
                        f"{MAX_FILE_BYTES / 2**20:.0f} MiB limit", path=path)
    try:
        with open(path, "rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise GripError(f"cannot read file ({exc.strerror or exc})", path=path) from None
    return ext


def _check_stl(path: Path) -> None:
    """Tell binary from ASCII STL and refuse truncated or garbage files early."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        start = fh.read(4096)
    head = start[:84]
    declared = int(np.frombuffer(head[80:84], "<u4")[0]) if len(head) == 84 else -1
    if declared >= 0 and size == 84 + 50 * declared:
        if declared > MAX_FACES:
            raise GripError(f"{declared} triangles, over the {MAX_FACES:,} face limit", path=path)
        return
    if start.lstrip().lower().startswith(b"solid") and b"\x00" not in start:
        with open(path, "rb") as fh:
            fh.seek(max(0, size - 256))
            tail = fh.read().rstrip().lower()
        last = tail.splitlines()[-1].strip() if tail else b""
        if not last.startswith(b"endsolid"):
            raise GripError("ASCII STL is truncated (no closing 'endsolid')", path=path)
        return
    if declared < 0:
        raise GripError(f"not an STL file ({size} bytes, shorter than a binary STL header)",
                        path=path)
    raise GripError(f"binary STL is truncated or corrupt: it declares {declared} triangles "
                    f"({84 + 50 * declared} bytes) but the file has {size} bytes", path=path)


_OBJ_ZERO_INDEX = re.compile(rb"(?m)^[ \t]*f[ \t][^\n]*?(?<=[ \t])0(?=[/ \t\r\n]|$)")


def _check_obj(path: Path) -> None:
    """Refuse an OBJ face with vertex index 0: OBJ counts from 1 (negative = from the end), and
    a 0 would silently become the last vertex."""
    with open(path, "rb") as fh:
        data = fh.read()
    hit = _OBJ_ZERO_INDEX.search(data)
    if hit is not None:
        line = data.count(b"\n", 0, hit.start()) + 1
        raise GripError(f"OBJ face on line {line} uses vertex index 0 (OBJ indices start at 1)", path=path)


def _read_trimesh(path: Path, file_type: str, what: str | None = None):
    """Read every triangle geometry of a file through trimesh, scene transforms applied.

    Returns (vertices (nv,3) f8 in file units, faces (nf,3) i8).
    """
    import trimesh

    what = what or file_type.upper()
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            # NaN/inf and degenerate input is refused with a message below, not a numpy warning
            warnings.simplefilter("ignore", RuntimeWarning)
            scene = trimesh.load_scene(str(path), file_type=file_type, process=False)
        parts_v, parts_f, offset = [], [], 0
        for node in scene.graph.nodes_geometry:
            transform, name = scene.graph[node]
            geom = scene.geometry.get(name)
            if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
                continue
            t = np.asarray(transform, dtype=np.float64)
            with np.errstate(all="ignore"):  # NaN/inf vertices are refused (with a message) later
                v = np.asarray(geom.vertices, dtype=np.float64) @ t[:3, :3].T + t[:3, 3]
            f = np.asarray(geom.faces, dtype=np.int64)
            if np.linalg.det(t[:3, :3]) < 0:  # mirrored instance: keep the winding outward
                f = f[:, [0, 2, 1]]
            parts_v.append(v)
            parts_f.append(f + offset)
            offset += len(v)
    except GripError:
        raise
    except Exception as exc:  # noqa: BLE001 - any parser failure is a bad file for the user
        raise GripError(f"cannot read {what} file ({_one_line(exc)})", path=path) from None
    if not parts_f:
        raise GripError(f"{what} file contains no triangles", path=path)
    return np.concatenate(parts_v), np.concatenate(parts_f)


def _read_step(path: Path):
    """STEP -> GLB through cascadio in a temporary folder; returns mm arrays.

    OpenCASCADE's console messages are captured (file descriptors 1 and 2)
    and the first one is quoted when the translation fails.
    """
    try:
        import cascadio
    except ImportError:
        raise GripError("reading STEP needs cascadio: pip install cascadio", path=path) from None
    with tempfile.TemporaryDirectory(prefix="gripdesign-step-") as tmp:
        out, log = os.path.join(tmp, "part.glb"), os.path.join(tmp, "occ.log")
        try:
            with _captured_fds(log):
                rc = cascadio.step_to_glb(str(path), out, STEP_TOL_LINEAR_MM,
                                          STEP_TOL_ANGULAR_RAD)
        except Exception as exc:  # noqa: BLE001 - OpenCASCADE failures are bad input
            raise GripError(f"cannot read STEP file ({_one_line(exc)})", path=path) from None
        if rc != 0 or not os.path.isfile(out) or os.path.getsize(out) == 0:
            with open(log, "rb") as fh:
                text = re.sub(r"\x1b\[[0-9;]*m|\*+", " ", fh.read().decode("utf-8", "replace"))
            said = [" ".join(ln.split()) for ln in text.splitlines() if ln.strip()]
            detail = f": {said[0][:160]}" if said else ""
            raise GripError(f"cannot read STEP file (OpenCASCADE could not translate it{detail})",
                            path=path)
        try:
            vertices, faces = _read_trimesh(Path(out), "glb", what="STEP")
        except GripError as err:
            raise GripError(str(err)[len(err.path or "") + 2:], path=path) from None
    return vertices * 1000.0, faces


@contextlib.contextmanager
def _captured_fds(log_path: str):
    """Send the process's stdout/stderr file descriptors to log_path for the block."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no console descriptors to redirect: let OpenCASCADE talk
        yield
        return
    try:
        with open(log_path, "wb") as log:
            os.dup2(log.fileno(), 1)
            os.dup2(log.fileno(), 2)
            yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "no details"
    return f"{type(exc).__name__}: {text[:200]}"


# ----------------------------------------------------------------------------- pipeline
def _build(vertices: np.ndarray, faces: np.ndarray, source: str, allow_open: bool,
           notes: list[str]) -> PartMesh:
    """Validate, repair, orient and measure; see the module docstring for the steps."""
    repairs = list(notes)
    v, f = _validate_arrays(vertices, faces, source)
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
        repairs.append(OPEN_NOTE)
    if not np.isfinite(volume) or volume <= VOLUME_EPS_REL * diag ** 3:
        raise GripError(f"mesh encloses zero or negative volume ({volume:.3g} mm^3)", path=source)
    rho = float(np.sqrt(np.max(np.sum((v - com) ** 2, axis=1))))
    return PartMesh(_frozen(v), _frozen(f), _frozen(com), rho, float(volume), tuple(repairs),
                    watertight, int(patch.max()) + 1)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _validate_arrays(vertices: np.ndarray, faces: np.ndarray, source: str):
    """Shapes, dtypes, finiteness, index range and the face limit."""
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise GripError(f"vertices must be a non-empty (n, 3) array, got shape {vertices.shape}",
                        path=source)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise GripError(f"faces must be a non-empty (n, 3) array of triangles, got shape "
                        f"{faces.shape}", path=source)
    if len(faces) > MAX_FACES:
        raise GripError(f"{len(faces):,} faces, over the {MAX_FACES:,} face limit", path=source)
    if not np.issubdtype(faces.dtype, np.integer):
        if not (np.issubdtype(faces.dtype, np.floating) and np.all(np.mod(faces, 1) == 0)):
            raise GripError("face indices must be integers", path=source)
    faces = faces.astype(np.int64)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise GripError(f"face indices out of range 0..{len(vertices) - 1}", path=source)
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise GripError(f"{int(bad.sum())} vertices have NaN or infinite coordinates",
                        path=source)
    used = vertices[np.unique(faces)]
    far = float(np.max(np.abs(used)))
    if far > MAX_COORD_MM:
        raise GripError(f"a vertex lies {far:.3g} mm from the origin, beyond the {MAX_COORD_MM:.0e} mm "
                        "limit (wrong --units?)", path=source)
    size = float(np.linalg.norm(used.max(0) - used.min(0)))
    if size < MIN_SIZE_MM:
        raise GripError(f"the part is {size:.3g} mm across, under the {MIN_SIZE_MM:.0e} mm limit "
                        "(wrong --units?)", path=source)
    return vertices + 0.0, faces  # + 0.0 turns -0.0 into 0.0 and copies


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
