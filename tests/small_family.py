"""A family of three small, dissimilar, real-looking parts about 45 mm across.

- ``can``: a 24.4 x 45 mm can (a real 66 x 122 mm food can scaled down), rolled rims;
- ``bottle``: an 18 x 45 mm bottle (round body, shoulder, neck and a capped lip);
- ``soap``: a 45 x 30 x 18 mm soap bar with 5 mm round edges.

Each is a closed, outward-wound mesh in mm built with trimesh / manifold3d, written as
binary STL by ``write_family(folder)``. At 250 contacts each (seed 0, default settings) the
three share designs that the blind search ranks two-against-one first (no 120-deg centric
gripper can hold them), and a few that a palm with one slide per finger builds.
ROUND_NAMES (the bottle, a 32 x 45 mm egg, a 20 x 20 x 45 mm carton) share designs a
centric gripper builds too.
"""
from __future__ import annotations

from pathlib import Path

import manifold3d as m3
import numpy as np
import trimesh

NAMES = ("can", "bottle", "soap")
ROUND_NAMES = ("bottle", "egg", "carton")  # a second family: designs a centric gripper builds
CONTACTS = 250


def _revolve(profile, sections: int) -> trimesh.Trimesh:
    return trimesh.creation.revolve(np.asarray(profile, dtype=np.float64), sections=sections)


def can(height: float = 45.0, radius: float = 12.2) -> trimesh.Trimesh:
    r, h = radius, height
    return _revolve([[0, 0], [r - 1.2, 0], [r - 0.4, 0.5], [r, 1.2], [r, h - 1.2], [r - 0.4, h - 0.5],
                     [r - 1.2, h], [0, h]], 48)


def bottle(height: float = 45.0, radius: float = 9.0) -> trimesh.Trimesh:
    r, h = radius, height
    return _revolve([[0, 0], [r - 0.8, 0], [r, 0.8], [r, 0.55 * h], [0.55 * r, 0.75 * h], [0.4 * r, 0.8 * h],
                     [0.4 * r, h - 1.0], [0.45 * r, h - 0.5], [0.4 * r, h], [0, h]], 40)


def soap(size=(45.0, 30.0, 18.0), edge: float = 5.0) -> trimesh.Trimesh:
    a, b, c = size
    ball = m3.Manifold.sphere(edge, 16)
    corners = [ball.translate([sx * (a / 2 - edge), sy * (b / 2 - edge), sz * (c / 2 - edge)])
               for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    mesh = m3.Manifold.batch_hull(corners).to_mesh()
    return trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts))


def egg(length: float = 45.0, radius: float = 16.0) -> trimesh.Trimesh:
    """A 32 x 45 mm egg: a revolved profile, blunter at one end."""
    s = np.linspace(0.0, np.pi, 31)
    r = radius * np.sin(s) * (1.0 + 0.12 * np.cos(s))
    r[0] = r[-1] = 0.0
    return _revolve(np.column_stack([r, length / 2 * (1.0 - np.cos(s))]), 40)


def carton(size=(20.0, 20.0, 45.0), edge: float = 1.5) -> trimesh.Trimesh:
    """A 20 x 20 x 45 mm carton with 1.5 mm round edges."""
    return soap(size, edge)


SHAPES = {"can": can, "bottle": bottle, "soap": soap, "egg": egg, "carton": carton}


def write_family(folder: Path, names=NAMES) -> list[Path]:
    """The parts `names` (default NAMES) as binary STL files in folder (created), in order."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name in names:
        path = folder / f"{name}.stl"
        SHAPES[name]().export(path)
        out.append(path)
    return out
