"""The bad-input corpus of tests/test_bad_inputs.py: part files and gripdesign.toml texts.

Every case is a few hundred bytes at most, generated deterministically (no
randomness without a fixed seed), so the corpus lives here as code rather than
as committed binary files. ``python tests/bad_inputs/make_corpus.py OUTDIR``
writes the part files to OUTDIR for a look by hand (FIFO, symlink and folder
cases included); the tests build them under tmp_path.

Part cases (``PART_CASES``): a file (or folder, FIFO, link) given to
``gripdesign add-part``, with extra arguments. ``outcome`` is "refused" (exit 2,
one ``error:`` line naming the file and holding ``words``, project
byte-identical) or "stored" (a documented success: the input is legitimate but
odd; ``note`` says why).

Settings cases (``TOML_CASES``): the text of gripdesign.toml; every one is
refused by every command that opens the project, naming gripdesign.toml.
"""
from __future__ import annotations

import os
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# ----------------------------------------------------------------------------- geometry
# A 20 mm cube [0, 20]^3, outward winding (right-hand normals point out).
_CUBE_V = np.array([[0, 0, 0], [20, 0, 0], [20, 20, 0], [0, 20, 0],
                    [0, 0, 20], [20, 0, 20], [20, 20, 20], [0, 20, 20]], dtype=np.float64)
_CUBE_F = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                    [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]], dtype=np.int64)


def cube_triangles(scale: float = 1.0, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(12, 3, 3) float64 triangles of the 20 mm cube, scaled then shifted (file units)."""
    return _CUBE_V[_CUBE_F] * scale + np.asarray(offset, dtype=np.float64)


def cube_files(folder, specs) -> dict:
    """Binary STL files ``folder/NAME.stl`` of the 20 mm cube scaled by ``scale`` and its z by ``squash``,
    for ``specs`` of (NAME, scale, squash); returns {NAME: path}."""
    out = {}
    for name, scale, squash in specs:
        tris = cube_triangles(scale)
        tris[..., 2] *= squash
        out[name] = folder / f"{name}.stl"
        out[name].write_bytes(stl_binary(tris))
    return out


def stl_binary(tris: np.ndarray, declared: int | None = None, header: bytes = b"gripdesign bad-input corpus") -> bytes:
    """Binary STL of (n, 3, 3) triangles; ``declared`` overrides the triangle count field."""
    tris = np.asarray(tris, dtype=np.float64)
    out = [header.ljust(80, b"\0")[:80], struct.pack("<I", len(tris) if declared is None else declared)]
    for t in tris:
        with np.errstate(all="ignore"):  # the inf case has no normal
            n = np.cross(t[1] - t[0], t[2] - t[0])
            norm = np.linalg.norm(n)
            n = n / norm if np.isfinite(norm) and norm > 0 else np.zeros(3)
        out.append(struct.pack("<12fH", *n, *t.reshape(-1), 0))
    return b"".join(out)


def stl_ascii(tris: np.ndarray, close: bool = True) -> bytes:
    lines = ["solid corpus"]
    for t in tris:
        lines += ["  facet normal 0 0 0", "    outer loop"]
        lines += [f"      vertex {x:.6f} {y:.6f} {z:.6f}" for x, y, z in t]
        lines += ["    endloop", "  endfacet"]
    if close:
        lines.append("endsolid corpus")
    return ("\n".join(lines) + "\n").encode()


def obj_text(vertices, faces_1based) -> bytes:
    lines = [f"v {x} {y} {z}" for x, y, z in vertices]
    lines += ["f " + " ".join(str(i) for i in f) for f in faces_1based]
    return ("\n".join(lines) + "\n").encode()


def _cube_obj(**edit) -> bytes:
    faces = (_CUBE_F + 1).tolist()
    verts = _CUBE_V.tolist()
    if "face0" in edit:
        faces[0] = edit["face0"]
    if "vertex0" in edit:
        verts[0] = edit["vertex0"]
    return obj_text(verts, faces)


def _noise(n: int, seed: int) -> bytes:
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


def _open_cube() -> np.ndarray:
    return cube_triangles()[4:]  # the z = 0 face (2 triangles) and the z = 20 face are gone


def _two_cubes() -> np.ndarray:
    return np.concatenate([cube_triangles(), cube_triangles(0.5, (60.0, 0.0, 0.0))])


def _fin_cube() -> np.ndarray:
    """The cube plus one triangle hanging off its edge (0,0,0)-(20,0,0): a non-manifold edge."""
    fin = np.array([[[0, 0, 0], [20, 0, 0], [10, -15, -15]]], dtype=np.float64)
    return np.concatenate([cube_triangles(), fin])


def _degenerate() -> np.ndarray:
    t = cube_triangles()
    t[:, 2] = t[:, 1]  # every triangle uses one vertex twice
    return t


def _flat() -> np.ndarray:
    """A closed but flat 'tetrahedron': four faces over four coplanar corners (zero volume)."""
    v = np.array([[0, 0, 0], [20, 0, 0], [20, 20, 0], [0, 20, 0]], dtype=np.float64)
    return v[np.array([[0, 1, 2], [0, 2, 3], [1, 0, 3], [1, 3, 2]])]


def _inf_cube() -> bytes:
    t = cube_triangles()
    t[0, 0, 0] = np.inf
    return stl_binary(t)


# ----------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class PartCase:
    id: str
    filename: str
    data: bytes | None = None  # file contents; None for the kinds that are not plain files
    kind: str = "file"  # file | dir | missing | fifo | broken-link
    words: tuple[str, ...] = ()  # the error line must hold each of these
    args: tuple[str, ...] = ()  # extra add-part arguments
    outcome: str = "refused"  # or "stored" (documented success)
    note: str = ""
    patch: dict = field(default_factory=dict)  # engine.mesh limits lowered for this case (in-process)


_CUBE = stl_binary(cube_triangles())

PART_CASES: list[PartCase] = [
    # -- empty, garbage, truncated
    PartCase("empty-stl", "empty.stl", b"", words=("empty",)),
    PartCase("empty-obj", "empty.obj", b"", words=("empty",)),
    PartCase("garbage-stl", "noise.stl", _noise(1000, 1), words=("STL",)),
    PartCase("garbage-obj", "noise.obj", _noise(1000, 2), words=("OBJ",)),
    PartCase("garbage-ply", "noise.ply", _noise(1000, 3), words=("PLY",)),
    PartCase("garbage-off", "noise.off", _noise(1000, 4), words=("OFF",)),
    PartCase("garbage-glb", "noise.glb", _noise(1000, 5), words=("GLB",)),
    PartCase("garbage-step", "noise.step", _noise(1000, 6), words=("STEP",)),
    PartCase("empty-step-model", "nothing.stp",
             b"ISO-10303-21;\nHEADER;\nENDSEC;\nDATA;\nENDSEC;\nEND-ISO-10303-21;\n", words=("STEP",)),
    PartCase("stl-shorter-than-header", "short.stl", b"\x01" * 40, words=("shorter than a binary STL header",)),
    PartCase("binary-stl-truncated", "cut.stl", _CUBE[:-30], words=("truncated", "declares 12 triangles")),
    PartCase("binary-stl-count-too-high", "count100.stl", stl_binary(cube_triangles(), declared=100),
             words=("declares 100 triangles",)),
    PartCase("binary-stl-count-too-low", "count5.stl", stl_binary(cube_triangles(), declared=5),
             words=("declares 5 triangles",)),
    PartCase("binary-stl-count-huge", "count4g.stl", stl_binary(cube_triangles(), declared=2**32 - 1),
             words=("declares 4294967295 triangles",)),
    PartCase("ascii-stl-truncated", "cut_ascii.stl", stl_ascii(cube_triangles(), close=False)[:-40],
             words=("ASCII STL is truncated",)),
    PartCase("ascii-stl-garbage", "words.stl", b"solid x\n  this is not a facet\nendsolid x\n", words=("STL",)),
    PartCase("binary-stl-named-obj", "cube_really_stl.obj", _CUBE, words=("OBJ",)),
    # -- broken indices and coordinates
    PartCase("obj-missing-index", "missing_index.obj", _cube_obj(face0=[1, 3, 99]), words=("OBJ",)),
    PartCase("obj-zero-index", "zero_index.obj", _cube_obj(face0=[0, 3, 2]), words=("vertex index 0",)),
    PartCase("obj-no-faces", "points.obj", obj_text(_CUBE_V.tolist(), []), words=("no triangles",)),
    PartCase("obj-text-coordinates", "words.obj", _cube_obj(vertex0=["a", "b", "c"]), words=("OBJ",)),
    PartCase("obj-nan-vertex", "nan.obj", _cube_obj(vertex0=["nan", 0, 0]), words=("NaN or infinite",)),
    PartCase("stl-inf-vertex", "inf.stl", _inf_cube(), words=("NaN or infinite",)),
    # -- degenerate solids
    PartCase("single-triangle", "one.stl", stl_binary(cube_triangles()[:1]), words=("only 1 usable faces",)),
    PartCase("all-faces-degenerate", "degenerate.stl", stl_binary(_degenerate()), words=("0 usable faces",)),
    PartCase("zero-volume", "flat.stl", stl_binary(_flat()), words=("zero or negative volume",)),
    PartCase("open-mesh", "open.stl", stl_binary(_open_cube()), words=("not watertight", "--allow-open")),
    PartCase("non-manifold-edge", "fin.stl", stl_binary(_fin_cube()), words=("not watertight", "non-manifold")),
    PartCase("open-mesh-allowed", "open_ok.stl", stl_binary(_open_cube()), args=("--allow-open",),
             outcome="stored", note="the user opted in: centre of mass and volume come from the convex hull"),
    PartCase("two-disjoint-bodies", "two_bodies.stl", stl_binary(_two_cubes()), outcome="stored",
             note="several closed bodies are one rigid part (e.g. a part and its insert exported together); "
                  "its centre of mass is the union's"),
    # -- scale and units
    PartCase("absurdly-large", "huge.stl", stl_binary(cube_triangles(1e9)), words=("wrong --units",)),
    PartCase("absurdly-small", "tiny.stl", stl_binary(cube_triangles(1e-6)), words=("wrong --units",)),
    PartCase("units-make-it-absurd", "metres.stl", stl_binary(cube_triangles(1e4)), args=("--units", "m"),
             words=("wrong --units",)),
    PartCase("unknown-units", "cube_units.stl", _CUBE, args=("--units", "furlong"), words=("furlong",)),
    PartCase("small-but-fine", "small.stl", stl_binary(cube_triangles(0.01)), outcome="stored",
             note="a 0.2 mm part (a micro-gripper's) is odd but real: only below 1e-3 mm is it refused"),
    # -- not a part file at all
    PartCase("directory", "folder.stl", kind="dir", words=("is a directory",)),
    PartCase("missing", "nowhere.stl", kind="missing", words=("no such file",)),
    PartCase("broken-symlink", "dangling.stl", kind="broken-link", words=("no such file",)),
    PartCase("fifo", "pipe.stl", kind="fifo", words=("not a regular file",)),
    PartCase("unknown-extension", "cube.xyz", _CUBE, words=("unknown part format",)),
    PartCase("no-extension", "cube", _CUBE, words=("no extension",)),
    # -- limits (lowered for the test: a real 512 MiB file has no place in a test run)
    PartCase("over-file-size-limit", "big.stl", _CUBE, words=("MiB limit",), patch={"MAX_FILE_BYTES": 100}),
    PartCase("over-face-limit", "many.stl", _CUBE, words=("face limit",), patch={"MAX_FACES": 10}),
    # -- bad options
    PartCase("contacts-out-of-range", "cube_c.stl", _CUBE, args=("--contacts", "1000000"), words=("5000",)),
    PartCase("negative-mass", "cube_m.stl", _CUBE, args=("--mass", "-1"), words=("--mass",)),
    PartCase("nan-mass", "cube_nan.stl", _CUBE, args=("--mass", "nan"), words=("--mass",)),
    PartCase("infinite-accel", "cube_a.stl", _CUBE, args=("--mass", "1", "--accel", "inf"), words=("--accel",)),
    PartCase("negative-workers", "cube_w.stl", _CUBE, args=("--workers", "-1"), words=("--workers",)),
]

# -- hostile part names (--name): each is refused; names never become paths (files use part_id)
HOSTILE_NAMES = ["it's", 'say "hi"', "a;b", "x'; DROP TABLE parts; --", "a/b", "../evil", "..", "a\\b",
                 "name\n", "tab\there", " lead", "-rf", "a" * 65, "", "nul\0byte", "x/../../etc"]


# ----------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class TomlCase:
    id: str
    text: bytes
    words: tuple[str, ...]


TOML_CASES: list[TomlCase] = [
    TomlCase("wrong-type-string", b'[grasp]\nmu = "high"\n', ("grasp.mu", "must be a number")),
    TomlCase("wrong-type-float-for-int", b"[grasp]\ncontacts_per_part = 40.5\n", ("integer",)),
    TomlCase("wrong-type-quoted-int", b'[grasp]\ncone_sides = "5"\n', ("grasp.cone_sides",)),
    TomlCase("wrong-type-bool", b"[grasp]\nseed = true\n", ("grasp.seed",)),
    TomlCase("wrong-type-array", b"[gripper]\nmax_span_mm = [1, 2]\n", ("gripper.max_span_mm",)),
    TomlCase("wrong-type-auto-spelling", b'[tolerances]\neps_phi_deg = "Auto"\n', ("tolerances.eps_phi_deg",)),
    TomlCase("empty-template-name", b'[gripper]\ntemplate = ""\n', ("non-empty string",)),
    TomlCase("out-of-range-negative-mu", b"[grasp]\nmu = -0.5\n", ("grasp.mu", "out of range")),
    TomlCase("out-of-range-zero-mu", b"[grasp]\nmu = 0.0\n", ("grasp.mu", "out of range")),
    TomlCase("out-of-range-q-min", b"[grasp]\nq_min = 50.0\n", ("grasp.q_min", "out of range")),
    TomlCase("out-of-range-contacts", b"[grasp]\ncontacts_per_part = 2\n", ("contacts_per_part", "out of range")),
    TomlCase("out-of-range-huge-int", b"[grasp]\nseed = 100000000000000000000000000000\n", ("grasp.seed",)),
    TomlCase("out-of-range-nan", b"[grasp]\nmu = nan\n", ("grasp.mu", "out of range")),
    TomlCase("out-of-range-inf", b"[tolerances]\neps_d_pct = inf\n", ("tolerances.eps_d_pct", "out of range")),
    TomlCase("out-of-range-tiny-tolerance", b"[tolerances]\neps_gamma_deg = 1e-9\n",
             ("tolerances.eps_gamma_deg", "out of range")),
    TomlCase("label-margin-below-eps-d", b"[tolerances]\nlabel_margin_pct = 1.0\n", ("label_margin_pct",)),
    TomlCase("unknown-key", b"[grasp]\nfrobnicate = 1\n", ("unknown setting grasp.frobnicate",)),
    TomlCase("unknown-section", b"[magic]\nx = 1\n", ("unknown section [magic]",)),
    TomlCase("unknown-top-level-key", b"mu = 0.6\n", ("unknown top-level setting 'mu'",)),
    TomlCase("section-not-a-table", b"grasp = 5\n", ("[grasp] must be a table",)),
    TomlCase("template-overrides-not-tables", b"[template]\ncentric3 = 5\n", ("[template.NAME]",)),
    TomlCase("not-toml", b"this is = = not toml\n", ("not valid TOML",)),
    TomlCase("duplicate-key", b"[grasp]\nmu = 0.5\nmu = 0.6\n", ("not valid TOML",)),
    TomlCase("not-utf8", b"[grasp]\n# caf\xe9\nmu = 0.6\n", ("cannot read settings",)),
]


# ----------------------------------------------------------------------------- writing
def build(case: PartCase, folder: Path) -> Path:
    """Create the case's input under folder; returns the path to give add-part."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / case.filename
    if case.kind == "file":
        path.write_bytes(case.data)
    elif case.kind == "dir":
        path.mkdir()
    elif case.kind == "fifo":
        os.mkfifo(path)
    elif case.kind == "broken-link":
        path.symlink_to(folder / "no-such-target.stl")
    elif case.kind != "missing":
        raise ValueError(case.kind)
    return path


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: make_corpus.py OUTDIR", file=sys.stderr)
        return 2
    out = Path(argv[0])
    for case in PART_CASES:
        sub = out / "parts" / case.id
        build(case, sub)
    for case in TOML_CASES:
        p = out / "settings" / case.id / "gripdesign.toml"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(case.text)
    print(f"wrote {len(PART_CASES)} part cases and {len(TOML_CASES)} settings cases under {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
