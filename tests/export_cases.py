"""Synthetic designs for the export tests: parts with known grasps (no solve needed).

Each case is a list of (name, PartMesh, points (3,3), normals (3,3)) in the part's own
frame; `design_of` wraps them in a DesignRecord-shaped object (docs/internals.md).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import manifold3d as m3
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from gripdesign.engine import fingers
from gripdesign.engine.mesh import mesh_from_arrays

FEATURES = ("gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3")
ANGLES = np.radians([0.0, 120.0, 240.0])


@dataclass(frozen=True)
class Grasp:
    """PartGrasp-shaped: finger k takes contact k."""

    part: str
    part_id: int
    grasp_id: int
    contacts: tuple
    points: np.ndarray
    normals: np.ndarray
    q: float
    verified_q: float


@dataclass(frozen=True)
class Design:
    """DesignRecord-shaped."""

    id: int
    worst_q: float
    features: dict = field(default_factory=dict)
    parts: list = field(default_factory=list)


def radial(radius: float, z: float = 0.0, lat: float = 0.0, angles=ANGLES) -> tuple[np.ndarray, np.ndarray]:
    """Contacts at `angles` (rad) on a circle of `radius` at height z, normals tilted `lat` rad up."""
    pts = np.stack([radius * np.cos(angles), radius * np.sin(angles), np.full(3, z)], axis=1)
    nrm = np.stack([np.cos(lat) * np.cos(angles), np.cos(lat) * np.sin(angles), np.full(3, np.sin(lat))], axis=1)
    return pts, nrm


def _mesh(solid: trimesh.Trimesh | m3.Manifold):
    if isinstance(solid, m3.Manifold):
        mesh = solid.to_mesh64()
        return mesh_from_arrays(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts, dtype=np.int64))
    return mesh_from_arrays(np.asarray(solid.vertices), np.asarray(solid.faces))


def cylinder(name="cyl", radius=20.0, height=60.0, sections=64):
    """A cylinder about z, grasped on its mid circle by three radial contacts."""
    pts, nrm = radial(radius)
    return name, _mesh(trimesh.creation.cylinder(radius=radius, height=height, sections=sections)), pts, nrm


def sphere(name="ball", radius=15.0, lat_deg=10.0):
    """An icosphere grasped at latitude lat_deg (normals tilted out of the contact plane)."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    lat = np.radians(lat_deg)
    pts, nrm = radial(radius * np.cos(lat), radius * np.sin(lat), lat)
    return name, _mesh(mesh), pts, nrm


def prism(name="prism", inradius=12.0, height=40.0):
    """An equilateral triangular prism grasped at its three side-face centres."""
    corners = ANGLES + np.pi / 3  # face normals point at ANGLES
    circ = 2 * inradius
    ring = np.stack([circ * np.cos(corners), circ * np.sin(corners)], axis=1)
    solid = m3.Manifold.extrude(m3.CrossSection([ring.tolist()]), height).translate([0, 0, -height / 2])
    pts, nrm = radial(inradius)
    return name, _mesh(solid), pts, nrm


def spool(name="spool", core=20.0, flange=30.0, height=60.0, flange_t=5.0):
    """A cylinder with end flanges: grasped on its core, the near flange must pass the open pads."""
    body = fingers.cylinder(height, core, 64).translate([0, 0, -height / 2])
    for z in (-height / 2, height / 2 - flange_t):
        body += fingers.cylinder(flange_t, flange, 64).translate([0, 0, z])
    pts, nrm = radial(core)
    return name, _mesh(body), pts, nrm


def mushroom(name="mushroom", stem=10.0, cap=22.0, gap=1.5):
    """A stem under a wide cap, grasped `gap` mm below the cap: the neck of the finger cuts the cap."""
    body = fingers.cylinder(40.0, stem, 64).translate([0, 0, -20.0])
    body += fingers.cylinder(10.0, cap, 64).translate([0, 0, 20.0])
    pts, nrm = radial(stem, 20.0 - gap)
    return name, _mesh(body), pts, nrm


def moved(case, seed: int, scale: float = 1.0):
    """The same part and grasp in another frame (a seeded rigid motion), optionally scaled."""
    name, mesh, pts, nrm = case
    rot = Rotation.random(random_state=seed).as_matrix()
    shift = np.random.default_rng(seed).uniform(-50, 50, 3)
    v = np.asarray(mesh.vertices) * scale @ rot.T + shift
    return name, mesh_from_arrays(v, np.asarray(mesh.faces)), pts * scale @ rot.T + shift, nrm @ rot.T


def design_of(cases, design_id: int = 1, q: float = 0.2):
    """(Design, {name: PartMesh}) of a list of cases."""
    parts = [Grasp(part=name, part_id=i + 1, grasp_id=10 * (i + 1), contacts=(3 * i, 3 * i + 1, 3 * i + 2),
                   points=np.asarray(p, float), normals=np.asarray(n, float), q=q + 0.01 * i,
                   verified_q=q + 0.005 * i)
             for i, (name, _, p, n) in enumerate(cases)]
    features = {k: 0.1 * (j + 1) for j, k in enumerate(FEATURES)}
    return Design(id=design_id, worst_q=q, features=features, parts=parts), {c[0]: c[1] for c in cases}
