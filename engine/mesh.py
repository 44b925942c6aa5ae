"""Part loading: mesh and STEP files -> one repaired, validated, outward-wound solid.

A part is a closed triangle mesh in its own frame, in millimetres (docs/design.md
§1, "Units and frames"). Everything downstream (contacts, wrenches, rho, the centre
of mass) trusts it, so :func:`load_part` and :func:`mesh_from_arrays` read the file
(trimesh; STEP through cascadio), check its size, units and arrays, and hand it to the
repair pipeline (engine/repair.py: merge, clean, orient, fill small holes, orient outward,
mass properties), refusing with a one-line :class:`GripError` any mesh whose volume or
centre of mass cannot be trusted.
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
from .repair import repair_solid
from .scales import RHO, TorqueScale

UNITS_TO_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
MAX_FILE_BYTES = 512 * 1024 * 1024
MAX_FACES = 5_000_000
MAX_COORD_MM = 1e6             # |coordinate| limit after scaling to mm (1 km): beyond it, wrong units
MIN_SIZE_MM = 1e-3             # bounding-box diagonal limit (1 um): below it, wrong units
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
    """Validate, then repair, orient and measure (engine.repair.repair_solid)."""
    repairs = list(notes)
    v, f = _validate_arrays(vertices, faces, source)
    s = repair_solid(v, f, source, allow_open, repairs, OPEN_NOTE)
    rho = float(np.sqrt(np.max(np.sum((s.vertices - s.com) ** 2, axis=1))))
    return PartMesh(_frozen(s.vertices), _frozen(s.faces), _frozen(s.com), rho, s.volume, tuple(repairs),
                    s.watertight, s.n_bodies)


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
