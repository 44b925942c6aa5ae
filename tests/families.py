"""Part families a user brings, for the solve tests and benchmarks (issue 14).

- The CAD trio: a 40 x 30 x 20 mm block with a 12 mm through bore (along its 20 mm
  axis), a cylinder r 15 x 50 mm and a sphere r 18 mm, built with manifold3d and
  written as STL (and, where FreeCAD is installed, as STEP: ``write_trio_step``).
- The lemon pair: a lemon (a prolate solid of revolution with pointed ends, 70 mm
  long, 56 mm across) and a 3 % larger copy of it, turned and moved.

``build_project(root, kind, contacts)`` makes a project holding one family, added with
the real add_part; ``cached_project(kind, contacts)`` keeps one under
$TMPDIR/gripdesign-bench/ (projects are only read after that, so tests may share one).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import manifold3d as m3
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

SEGMENTS = 96  # circular segments of the round solids (0.2 mm chord error at r 18)
TRIO = ("block", "cylinder", "sphere")
LEMON = ("lemon", "lemon103")
LEMON_SCALE = 1.03


def _mesh(man: "m3.Manifold") -> trimesh.Trimesh:
    m = man.to_mesh()
    return trimesh.Trimesh(np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts), process=True)


def block() -> trimesh.Trimesh:
    """40 x 30 x 20 mm, centred, with a 12 mm bore along z through its middle."""
    box = m3.Manifold.cube([40.0, 30.0, 20.0], center=True)
    bore = m3.Manifold.cylinder(30.0, 6.0, 6.0, SEGMENTS, center=True)
    return _mesh(box - bore)


def cylinder() -> trimesh.Trimesh:
    """r 15 mm, 50 mm long along z, centred."""
    return _mesh(m3.Manifold.cylinder(50.0, 15.0, 15.0, SEGMENTS, center=True))


def sphere() -> trimesh.Trimesh:
    """r 18 mm, centred."""
    return _mesh(m3.Manifold.sphere(18.0, SEGMENTS))


def lemon(scale: float = 1.0, turn: int | None = None) -> trimesh.Trimesh:
    """The lemon: revolved profile r(z) = 28 sqrt(1 - (z/33)^2) with 2 mm tips (70 mm long, 56 mm across),
    scaled by ``scale``; ``turn``: a seeded random rotation and a shift of up to 40 mm."""
    z = np.linspace(-33.0, 33.0, 81)
    r = 28.0 * np.sqrt(np.clip(1.0 - (z / 33.0) ** 2, 0.0, None))
    prof = np.concatenate([[[0.0, -35.0]], np.stack([r, z], axis=1)[1:-1], [[0.0, 35.0]]])
    tm = trimesh.creation.revolve(prof, sections=SEGMENTS)
    tm.apply_scale(scale)
    if turn is not None:
        m = np.eye(4)
        m[:3, :3] = Rotation.random(random_state=turn).as_matrix()
        m[:3, 3] = np.random.default_rng(turn).uniform(-40.0, 40.0, 3)
        tm.apply_transform(m)
    return tm


def meshes(kind: str) -> dict[str, trimesh.Trimesh]:
    """{part name: mesh} of a family ("trio" or "lemon")."""
    if kind == "trio":
        return {"block": block(), "cylinder": cylinder(), "sphere": sphere()}
    if kind == "lemon":
        return {"lemon": lemon(), "lemon103": lemon(LEMON_SCALE, turn=7)}
    raise ValueError(kind)


_STEP_SCRIPT = """
import sys, Part, FreeCAD
out = sys.argv[-1]
box = Part.makeBox(40, 30, 20, FreeCAD.Vector(-20, -15, -10))
bore = Part.makeCylinder(6, 30, FreeCAD.Vector(0, 0, -15))
box.cut(bore).exportStep(out + "/block.step")
Part.makeCylinder(15, 50, FreeCAD.Vector(0, 0, -25)).exportStep(out + "/cylinder.step")
Part.makeSphere(18).exportStep(out + "/sphere.step")
import os; os._exit(0)
"""


def write_trio_step(folder: Path) -> dict[str, Path] | None:
    """The CAD trio as STEP files made by FreeCAD's Part module; None when freecadcmd is absent."""
    exe = shutil.which("freecadcmd")
    if exe is None:
        return None
    folder.mkdir(parents=True, exist_ok=True)
    script = folder / "make_trio.py"
    script.write_text(_STEP_SCRIPT)
    subprocess.run([exe, str(script), str(folder)], check=False, capture_output=True, timeout=300)
    files = {n: folder / f"{n}.step" for n in TRIO}
    return files if all(f.is_file() for f in files.values()) else None


def write_parts(folder: Path, kind: str) -> dict[str, Path]:
    """The family's parts as STL files in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, tm in meshes(kind).items():
        out[name] = folder / f"{name}.stl"
        tm.export(str(out[name]))
    return out


def build_project(root: Path, kind: str, contacts: int, files: dict[str, Path] | None = None,
                  progress=None) -> Path:
    """A project at ``root`` holding the family ``kind`` (STL, or the given ``files``) at ``contacts``."""
    from gripdesign.store.catalog import Project
    from gripdesign.workflows.parts import AddRequest, add_part

    files = files or write_parts(root.parent / f"{kind}-files", kind)
    Project.init(root).close()
    for name, f in files.items():
        add_part(root, AddRequest(file=f, name=name, contacts=contacts))
        if progress:
            progress(name)
    return root


def cached_project(kind: str, contacts: int, step: bool = False, progress=None) -> Path:
    """build_project under $TMPDIR/gripdesign-bench/<kind>-<contacts>[-step]/proj, built once."""
    base = Path(os.environ.get("TMPDIR", tempfile.gettempdir())) / "gripdesign-bench" / \
        f"{kind}-{contacts}{'-step' if step else ''}"
    proj = base / "proj"
    done = base / "complete"
    if not done.exists():
        shutil.rmtree(base, ignore_errors=True)
        base.mkdir(parents=True)
        files = write_trio_step(base / "step") if step else None
        if step and files is None:
            raise RuntimeError("freecadcmd could not write the STEP trio")
        build_project(proj, kind, contacts, files, progress)
        done.write_text("ok")
    return proj

