"""Small physics-check scenes built from arrays (no export): box fingers, a cylinder, a block.

Lengths mm in the gripper frame (+z from the gripper toward the part). Each finger is a box
whose flat face touches its contact at q = 0 and closes along the inward direction.
"""
from __future__ import annotations

import numpy as np
import trimesh

from gripdesign.engine.simmodel import Actuation, SimFinger, SimParams, SimPart, SimScene


def box_finger(outward, contact, size=(10.0, 10.0, 10.0), q_open=-6.0, q_far=4.0) -> SimFinger:
    """A box finger outside `contact` (3,) whose face touches it, closing along -outward (in the xy plane)."""
    out = np.asarray(outward, dtype=np.float64)
    out = out / np.linalg.norm(out)
    b = trimesh.creation.box(size)
    ang = np.arctan2(out[1], out[0])
    rot = np.array([[np.cos(ang), -np.sin(ang), 0.0], [np.sin(ang), np.cos(ang), 0.0], [0.0, 0.0, 1.0]])
    centre = np.asarray(contact, dtype=np.float64) + out * size[0] / 2
    v = np.asarray(b.vertices) @ rot.T + centre
    return SimFinger((v,), v, np.asarray(b.faces), -out, q_open, q_far)


def part_of(name: str, mesh: trimesh.Trimesh, contacts: np.ndarray, z: float, mass: float | None = None,
            density: float = 1000.0, accel: float = 9.81) -> SimPart:
    """A part centred on the gripper axis at height z (no rotation); contacts (3,3) in its frame."""
    t = np.eye(4)
    t[2, 3] = z
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    m = density * mesh.volume * 1e-9 if mass is None else mass
    return SimPart(name, (v,), v, f, t, m, np.asarray(contacts, dtype=np.float64), np.zeros(3), accel)


def cylinder_scene(kind: str = "electric", synchronized: bool = True, force: float = 100 / 3, mu: float = 0.6,
                   params: SimParams = SimParams()) -> tuple[SimScene, SimPart]:
    """A 40 mm x 60 mm cylinder held on its mid circle by three box fingers 120 deg apart."""
    ang = np.radians([90.0, 210.0, 330.0])
    contacts = np.stack([20.0 * np.cos(ang), 20.0 * np.sin(ang), np.zeros(3)], axis=1)
    part = part_of("cylinder", trimesh.creation.cylinder(radius=20.0, height=60.0, sections=64), contacts, 60.0)
    fingers = tuple(box_finger(c * [1, 1, 0], c + [0, 0, 60.0]) for c in contacts)
    return SimScene(fingers, (), (), Actuation(kind, (force,) * 3, synchronized, 1.0), mu, params), part


def two_finger_block(mu: float, force: float, mass: float = 0.1) -> tuple[SimScene, SimPart]:
    """A 40 mm cube squeezed along x between two flat box fingers with `force` each (pneumatic); the
    third finger stands 150 mm away and never touches. Gravity along the faces needs mu >= m g / (2 F)."""
    contacts = np.array([[20.0, 0.0, 0.0], [-20.0, 0.0, 0.0], [0.0, 20.0, 0.0]])
    part = part_of("block", trimesh.creation.box((40.0, 40.0, 40.0)), contacts, 60.0, mass=mass)
    fingers = (box_finger([1, 0, 0], [20.0, 0.0, 60.0], size=(10.0, 30.0, 30.0)),
               box_finger([-1, 0, 0], [-20.0, 0.0, 60.0], size=(10.0, 30.0, 30.0)),
               box_finger([0, 1, 0], [0.0, 150.0, 60.0], q_open=0.0, q_far=1.0))
    return SimScene(fingers, (), (), Actuation("pneumatic", (force, force, force), False, 1.0), mu), part


def no_finger_scene() -> tuple[SimScene, SimPart]:
    """The cylinder with every finger 100 mm out of reach."""
    scene, part = cylinder_scene()
    far = tuple(box_finger(f.axis * -1, -f.axis * 120.0 + [0, 0, 60.0], q_open=0.0, q_far=1.0) for f in scene.fingers)
    return SimScene(far, (), (), scene.actuation, scene.mu, scene.params), part


def planted_project(root, cases, extra: dict | None = None):
    """A project holding the parts of export_cases `cases` [(name, PartMesh, points, normals)] (added with
    12 contacts; extra: {name: {"mass": kg, "accel": m/s^2}}) and a stored solve whose design 1 grasps each
    part at its case's contacts, finger k on contact k. Returns the project path."""
    from gripdesign.store.catalog import Project
    from gripdesign.engine.features import FEATURE_NAMES as FEATURES
    from gripdesign.store.designs import DESIGN_COLUMNS, PART_COLUMNS, SOLVE_COLUMNS, write_solve
    from gripdesign.workflows.parts import AddRequest, add_part

    proj = root / "proj"
    Project.init(proj).close()
    for name, mesh, _, _ in cases:
        path = root / f"{name.replace(' ', '_')}.stl"
        trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=False).export(str(path))
        opts = (extra or {}).get(name, {})
        add_part(proj, AddRequest(file=path, name=name, contacts=12, workers=1, mass=opts.get("mass"),
                                  accel=opts.get("accel", 0.0)))
    with Project.open(proj) as pr:
        ids = [pr.part(name)["part_id"] for name, *_ in cases]
        solve = {c: None for c, _ in SOLVE_COLUMNS}
        solve.update(parts=[c[0] for c in cases], part_ids=ids, cover=[1], n_designs=1, n_complete=1, n_taking=1,
                     seconds=0.0)
        design = {c: 0.0 for c, _ in DESIGN_COLUMNS}
        design.update(design_id=1, complete=True, n_covered=len(cases), worst_q=0.2, searched=ids,
                      **{f: 0.1 for f in FEATURES})
        rows = []
        for (name, _, pts, nrm), pid in zip(cases, ids):
            row = {c: 0 for c, _ in PART_COLUMNS}
            row.update(design_id=1, part_id=pid, part=name, grasp_id=10 * pid, q=0.3, verified_q=0.2, covered=True,
                       **{f"{a}{k + 1}": float(pts[k, i]) for k in range(3) for i, a in enumerate("xyz")},
                       **{f"n{a}{k + 1}": float(nrm[k, i]) for k in range(3) for i, a in enumerate("xyz")})
            rows.append(row)
        write_solve(pr.con, solve, [design], rows)
    return proj
