"""Shared pytest fixtures: small part meshes, contact sets, projects, the CLI runner.

Meshes are engine PartMesh objects in mm, built with trimesh's primitives and
repaired/validated by ``mesh_from_arrays`` exactly as a loaded file would be.
Every fixture is deterministic (fixed sizes, seeded sampling). Fixtures with a
``_mesh`` suffix are session-scoped and read-only (PartMesh arrays are frozen).

Helpers exposed as fixtures (so that test modules need not import conftest):
``write_part(mesh, path)`` writes a PartMesh to a part file (format by suffix),
``tree_digest(dir)`` hashes every file under a folder (byte-identity checks),
``run_cli(*args)`` invokes the typer app in-process and returns click's Result.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from gripdesign.engine.contacts import Contacts, closest_surface, sample_contacts
from gripdesign.engine.mesh import PartMesh, mesh_from_arrays

# (radius mm, height mm) profile of the bottle-like revolved solid, closed on the z axis
BOTTLE_PROFILE = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 100.0], [26.0, 115.0], [12.0, 135.0],
                           [10.0, 140.0], [10.0, 170.0], [0.0, 170.0]])
CAD_BOX_HALF = 10.0  # the CAD-symmetric box is the cube [-10, 10]^3 mm
CAD_BOX_GRID = (-5.0, 0.0, 5.0)  # face-grid coordinates of its contacts, mm


def _part(tm: trimesh.Trimesh, source: str) -> PartMesh:
    return mesh_from_arrays(tm.vertices, tm.faces, source=source)


# ----------------------------------------------------------------------------- meshes
@pytest.fixture(scope="session")
def icosphere_mesh() -> PartMesh:
    """Sphere-like: icosphere, radius 10 mm, 320 faces, centred at the origin."""
    return _part(trimesh.creation.icosphere(subdivisions=2, radius=10.0), "<icosphere>")


@pytest.fixture(scope="session")
def box_mesh() -> PartMesh:
    """Box-like: 10 x 20 x 30 mm box (12 faces) centred at (1, 2, 3) mm."""
    b = trimesh.creation.box((10.0, 20.0, 30.0))
    b.apply_translation([1.0, 2.0, 3.0])
    return _part(b, "<box>")


@pytest.fixture(scope="session")
def cylinder_mesh() -> PartMesh:
    """Cylinder, radius 8 mm, height 30 mm along z, 24 sections, centred at the origin."""
    return _part(trimesh.creation.cylinder(radius=8.0, height=30.0, sections=24), "<cylinder>")


@pytest.fixture(scope="session")
def bottle_mesh() -> PartMesh:
    """Bottle-like solid of revolution about z (BOTTLE_PROFILE, 32 sections), 170 mm tall."""
    return _part(trimesh.creation.revolve(BOTTLE_PROFILE, sections=32), "<bottle>")


@pytest.fixture(scope="session")
def lumpy_mesh() -> PartMesh:
    """A non-convex, asymmetric closed mesh: icosphere with radii 8..12 mm (no symmetry ties)."""
    s = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    v = s.vertices
    r = 10.0 + 2.0 * np.sin(3.0 * v[:, 0] + 1.0) * np.cos(2.0 * v[:, 1])
    return mesh_from_arrays(v * r[:, None], s.faces, source="<lumpy>")


@pytest.fixture(scope="session")
def cad_box_mesh() -> PartMesh:
    """The cube [-10, 10]^3 mm (com exactly at the origin): a CAD-symmetric part."""
    h = CAD_BOX_HALF
    return _part(trimesh.creation.box((2 * h, 2 * h, 2 * h)), "<cad-box>")


@pytest.fixture(scope="session")
def cad_box_contacts(cad_box_mesh) -> Contacts:
    """54 contacts on a 3 x 3 grid of every cube face (face centres, edge midpoints of a
    centred square): exactly symmetric, many share a normal, many grasps have the origin
    exactly on the wrench-hull boundary. Normals and tangents follow the tangent rule
    (engine.contacts.closest_surface)."""
    h = CAD_BOX_HALF
    pts = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            for a in CAD_BOX_GRID:
                for b in CAD_BOX_GRID:
                    p = [0.0, 0.0, 0.0]
                    others = [k for k in range(3) if k != axis]
                    p[axis], p[others[0]], p[others[1]] = sign * h, a, b
                    pts.append(p)
    return closest_surface(cad_box_mesh, np.array(pts))


@pytest.fixture(scope="session")
def part_meshes(icosphere_mesh, box_mesh, cylinder_mesh, bottle_mesh, lumpy_mesh) -> dict[str, PartMesh]:
    """The generic meshes by name (sphere-, box-, cylinder-, bottle-like, lumpy)."""
    return {"sphere": icosphere_mesh, "box": box_mesh, "cylinder": cylinder_mesh, "bottle": bottle_mesh,
            "lumpy": lumpy_mesh}


@pytest.fixture(scope="session")
def sampled_contacts():
    """sample(mesh, n, seed=0) -> Contacts, memoised per (mesh, n, seed)."""
    cache: dict = {}

    def sample(mesh: PartMesh, n: int, seed: int = 0) -> Contacts:
        key = (id(mesh), n, seed)
        if key not in cache:
            cache[key] = (mesh, sample_contacts(mesh, n, seed))  # keep mesh alive: id stays unique
        return cache[key][1]

    return sample


# ----------------------------------------------------------------------------- files
def _write_part(mesh: PartMesh, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tm = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=False)
    tm.export(str(path))
    return path


@pytest.fixture(scope="session")
def write_part():
    """write_part(mesh, path) -> path: export a PartMesh with trimesh (format from the suffix)."""
    return _write_part


@pytest.fixture(scope="session")
def cube_parts(tmp_path_factory) -> dict[str, Path]:
    """Binary STL files of the 20 mm cube (bad_inputs.make_corpus.cube_files): ``cube``, ``cube2``
    (2 % larger), ``brick`` (1.7 x, half as tall) and ``big`` (1.5 x); read them, never write them."""
    from bad_inputs.make_corpus import cube_files

    specs = (("cube", 1.0, 1.0), ("cube2", 1.02, 1.0), ("brick", 1.7, 0.5), ("big", 1.5, 1.0))
    return cube_files(tmp_path_factory.mktemp("cube-parts"), specs)


@pytest.fixture(scope="session")
def part_files(tmp_path_factory, icosphere_mesh, box_mesh, bottle_mesh) -> dict[str, Path]:
    """Binary STL files of the sphere, box and bottle meshes (read them, never write them)."""
    d = tmp_path_factory.mktemp("parts")
    return {"sphere": _write_part(icosphere_mesh, d / "sphere.stl"),
            "box": _write_part(box_mesh, d / "box.stl"),
            "bottle": _write_part(bottle_mesh, d / "bottle.stl")}


def _tree_digest(root: Path) -> dict[str, str]:
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        rel = os.path.relpath(dirpath, root)
        out[rel + "/"] = "dir"
        for name in sorted(filenames):
            p = Path(dirpath) / name
            out[os.path.join(rel, name)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="session")
def tree_digest():
    """tree_digest(dir) -> {relative path: sha256 (or 'dir')} of every file and folder under dir."""
    return _tree_digest


# ----------------------------------------------------------------------------- projects and CLI
@pytest.fixture
def project(tmp_path) -> Path:
    """A fresh project folder made by Project.init (default settings); yields its path."""
    from gripdesign.store.catalog import Project

    pr = Project.init(tmp_path / "proj")
    path = pr.path
    pr.close()
    return path


@pytest.fixture
def cli_runner(monkeypatch):
    """typer CliRunner with stdout and stderr kept apart and progress bars off."""
    from typer.testing import CliRunner

    monkeypatch.setenv("GRIPDESIGN_PROGRESS", "0")
    monkeypatch.setenv("COLUMNS", "200")
    return CliRunner()


@pytest.fixture
def run_cli(cli_runner):
    """run_cli(*args) -> click Result of `gripdesign ARGS` (exceptions are caught, see .exception)."""
    from gripdesign.plugin.cli import app

    def run(*args):
        return cli_runner.invoke(app, [str(a) for a in args], catch_exceptions=True)

    return run

