"""The MuJoCo model of a gripper holding one part: MJCF built from arrays (docs/simulate.md).

Inputs are the exported geometry as arrays in the gripper frame (mm): each finger's convex
pieces at its nominal closed pose and the line it slides along, the fixed palm and slide
bodies, and one part (convex pieces in its own frame, its grasp pose, its mass). The model
is in SI units (m, kg, N, s); the world frame is the gripper frame, so a robot turning or
shaking the gripper is applied as a changing gravity vector (engine.simrun).

- Each finger is a body on a slide joint along its closing direction d_k; joint position
  q_k (m) is its travel past the exported pose (q = 0), its range [q_open, q_far] the
  actuator's travel. A centric gripper couples the three jaws by joint equalities
  (q_2 = q_1, q_3 = q_1: one drive, self-centring).
- Actuators (``Actuation``): "electric" is force-limited position control (a position servo
  whose target ramps closed at ``close_speed`` and whose force is clamped to the set force:
  kp = F / grip reserve, kv critical); "pneumatic" is a set force per finger (a motor at
  constant force, throttled by joint damping F / pneumatic_speed, as a flow-control valve does).
- The part is a free body with its mass, centre of mass and inertia from its closed mesh.
- Collisions: only part-gripper pairs (contype/conaffinity), elliptic cones, condim 4
  (torsional friction), friction (mu, 2/3 mu a, 0) with a the contact patch radius.
Pure computation: no disk.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gripdesign.engine.convex import INSTALL_HINT, mass_properties
from gripdesign.engine.errors import GripError

MM = 1e-3  # m per mm
ARENA = "128M"  # MuJoCo's per-MjData arena (contacts and constraints): a fingers' pad on a curved part makes hundreds
FINGER_RGB = ((0.90, 0.55, 0.16), (0.35, 0.70, 0.35), (0.67, 0.39, 0.78))
PART_RGB, PALM_RGB = (0.47, 0.63, 0.82), (0.55, 0.55, 0.57)


@dataclass(frozen=True)
class SimParams:
    """The physics of the check (values and their reasons: docs/simulate.md)."""

    timestep: float = 0.001  # s
    integrator: str = "implicitfast"
    solref: tuple = (0.004, 1.0)  # contact time constant s, damping ratio
    solimp: tuple = (0.95, 0.99, 0.001, 0.5, 2.0)
    condim: int = 4
    patch_radius_mm: float = 1.0  # contact patch radius a of a printed pad: torsional coefficient 2/3 mu a
    impratio: float = 10.0
    noslip_iterations: int = 3  # friction-only post-pass: removes the soft-friction creep of a static grasp
    finger_density: float = 1240.0  # kg/m^3, PLA
    carriage_kg: float = 0.1  # the slide's carriage or the base jaw moving with each finger (joint armature)
    close_speed: float = 0.1  # m/s, an electric drive's closing speed (the servo target's ramp)
    pneumatic_speed: float = 0.5  # m/s, a pneumatic finger's free closing speed (its throttle: damping F / speed)
    equality_solref: tuple = (0.002, 1.0)  # centric jaw coupling (a stiff mechanism)
    equality_solimp: tuple = (0.99, 0.999, 0.001, 0.5, 2.0)
    multiccd: bool = True  # several contact points per pair of convex pieces (flat pads on flat faces)

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class Actuation:
    """How the fingers are driven: kind "electric" | "pneumatic"; forces_n (3,) the set force
    per finger (N; a centric drive's force limit is their sum); synchronized: centric jaws;
    reserve_mm: travel kept past the grasp (sets the servo gain kp = F / reserve)."""

    kind: str
    forces_n: tuple
    synchronized: bool
    reserve_mm: float = 1.0


@dataclass(frozen=True)
class SimFinger:
    """One finger: convex pieces [(k,3) mm gripper frame at q = 0]; the finished mesh
    (vertices (nv,3) mm, faces (nf,3)) for its mass and the pictures; axis (3,) unit closing
    direction; q_open, q_far: its travel range (mm, along axis, from the exported pose)."""

    pieces: tuple
    vertices: np.ndarray
    faces: np.ndarray
    axis: np.ndarray
    q_open: float
    q_far: float


@dataclass(frozen=True)
class SimPart:
    """One part: convex pieces [(k,3) mm part frame]; its mesh (part frame); transform (4,4)
    part mm -> gripper mm at the grasp; mass_kg; contacts (3,3) the fingertip points, part
    frame mm, finger order; grasp_q (3,) mm each finger's travel at the grasp; accel_ms2: the
    shake amplitude (m/s^2)."""

    name: str
    pieces: tuple
    vertices: np.ndarray
    faces: np.ndarray
    transform: np.ndarray
    mass_kg: float
    contacts: np.ndarray
    grasp_q: np.ndarray
    accel_ms2: float


@dataclass(frozen=True)
class SimScene:
    """The gripper: three SimFinger, the fixed pieces [(k,3) mm gripper frame] (palm, slide
    bodies) and their meshes [(vertices, faces)] for pictures, the Actuation, friction mu."""

    fingers: tuple
    fixed: tuple
    fixed_meshes: tuple
    actuation: Actuation
    mu: float
    params: SimParams = field(default_factory=SimParams)


def mujoco_module():
    """The mujoco module, or GripError with the install hint."""
    try:
        import mujoco
    except ImportError:
        raise GripError(f"the physics check needs MuJoCo: {INSTALL_HINT}") from None
    return mujoco


def _num(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.ravel(values))


def _quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (3,3)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(rot).as_quat()
    return np.array([w, x, y, z])


def _inertial(vertices: np.ndarray, faces: np.ndarray, density: float | None, mass: float | None) -> str:
    """<inertial> of a closed mesh (mm) as a uniform solid: density kg/m^3, or its mass kg."""
    vol, com, inertia = mass_properties(np.asarray(vertices) * MM, faces, 1.0)
    rho = density if mass is None else mass / vol
    i = inertia * rho
    full = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
    return f'<inertial pos="{_num(com)}" mass="{vol * rho:.9g}" fullinertia="{_num(full)}"/>'


def _assets(prefix: str, pieces, mesh) -> list[str]:
    """Mesh assets: the convex pieces (collision) and the finished mesh (visual), in m."""
    rows = [f'<mesh name="{prefix}_c{i}" vertex="{_num(np.asarray(p) * MM)}"/>' for i, p in enumerate(pieces)]
    tri = np.asarray(mesh[0], dtype=np.float64)[np.asarray(mesh[1])].reshape(-1, 3)  # unshared: flat shading
    rows.append(f'<mesh name="{prefix}_v" vertex="{_num(tri * MM)}" face="{_num(np.arange(len(tri)))}"/>')
    return rows


def _geoms(prefix: str, n: int, rgb, collide: str) -> list[str]:
    """Collision geoms (group 3, hidden in pictures) and one visual geom (group 2, no contact)."""
    rows = [f'<geom name="{prefix}_c{i}" type="mesh" mesh="{prefix}_c{i}" group="3" {collide} rgba="{_num(rgb)} 1"/>'
            for i in range(n)]
    rows.append(f'<geom name="{prefix}_v" type="mesh" mesh="{prefix}_v" group="2" contype="0" conaffinity="0" '
                f'rgba="{_num(rgb)} 1" density="0"/>')
    return rows


GRIPPER_COLLIDE = 'contype="1" conaffinity="2"'
PART_COLLIDE = 'contype="2" conaffinity="1"'


def finger_mass(finger: SimFinger, params: SimParams) -> float:
    """kg moving along finger k's slide: the printed finger plus the carriage (armature)."""
    return mass_properties(finger.vertices * MM, finger.faces, params.finger_density)[0] + params.carriage_kg


def _finger_body(k: int, finger: SimFinger, act: Actuation, params: SimParams) -> list[str]:
    damping = act.forces_n[k] / params.pneumatic_speed if act.kind == "pneumatic" else 0.0
    rows = [f'<body name="finger_{k + 1}">',
            f'<joint name="slide_{k + 1}" type="slide" axis="{_num(finger.axis)}" '
            f'range="{finger.q_open * MM:.9g} {finger.q_far * MM:.9g}" limited="true" damping="{damping:.9g}" '
            f'armature="{params.carriage_kg:.9g}" ref="0"/>',
            _inertial(finger.vertices, finger.faces, params.finger_density, None)]
    rows += _geoms(f"f{k + 1}", len(finger.pieces), FINGER_RGB[k], GRIPPER_COLLIDE)
    return rows + ["</body>"]


def _part_body(part: SimPart) -> list[str]:
    t = np.asarray(part.transform, dtype=np.float64)
    rows = [f'<body name="part" pos="{_num(t[:3, 3] * MM)}" quat="{_num(_quat(t[:3, :3]))}">',
            '<freejoint name="part"/>', _inertial(part.vertices, part.faces, None, part.mass_kg)]
    rows += _geoms("p", len(part.pieces), PART_RGB, PART_COLLIDE)
    return rows + ["</body>"]


def _actuators(scene: SimScene) -> list[str]:
    """<actuator> rows: one per finger, or one drive for coupled (centric) jaws."""
    act, p = scene.actuation, scene.params
    drives = [0] if act.synchronized else [0, 1, 2]
    rows = []
    for k in drives:
        force = float(sum(act.forces_n)) if act.synchronized else float(act.forces_n[k])
        f = scene.fingers[k]
        if act.kind == "pneumatic":
            rows.append(f'<motor name="drive_{k + 1}" joint="slide_{k + 1}" gear="1" '
                        f'ctrlrange="{-force:.9g} {force:.9g}"/>')
            continue
        mass = sum(finger_mass(x, p) for x in scene.fingers) if act.synchronized else finger_mass(f, p)
        kp = force / (act.reserve_mm * MM)
        kv = 2.0 * math.sqrt(kp * mass)
        rows.append(f'<position name="drive_{k + 1}" joint="slide_{k + 1}" kp="{kp:.9g}" kv="{kv:.9g}" '
                    f'ctrlrange="{f.q_open * MM:.9g} {f.q_far * MM:.9g}" forcerange="{-force:.9g} {force:.9g}"/>')
    return rows


def build_mjcf(scene: SimScene, part: SimPart) -> str:
    """The MJCF text of the gripper holding `part` (module docstring)."""
    p = scene.params
    torsional = 2.0 / 3.0 * scene.mu * p.patch_radius_mm * MM
    assets, bodies = [], []
    for i, (pieces, mesh) in enumerate(zip(scene.fixed, scene.fixed_meshes)):
        assets += _assets(f"s{i}", pieces, mesh)
        bodies += _geoms(f"s{i}", len(pieces), PALM_RGB, GRIPPER_COLLIDE)
    for k, f in enumerate(scene.fingers):
        assets += _assets(f"f{k + 1}", f.pieces, (f.vertices, f.faces))
        bodies += _finger_body(k, f, scene.actuation, p)
    assets += _assets("p", part.pieces, (part.vertices, part.faces))
    bodies += _part_body(part)
    equality = []
    if scene.actuation.synchronized:
        equality = [f'<joint joint1="slide_{k}" joint2="slide_1" polycoef="0 1 0 0 0" '
                    f'solref="{_num(p.equality_solref)}" solimp="{_num(p.equality_solimp)}"/>' for k in (2, 3)]
    return "\n".join([
        '<mujoco model="gripdesign">',
        '<compiler angle="radian" autolimits="true" boundmass="1e-6" boundinertia="1e-12"/>',
        f'<size memory="{ARENA}"/>',
        f'<option timestep="{p.timestep:.9g}" integrator="{p.integrator}" cone="elliptic" '
        f'impratio="{p.impratio:.9g}" noslip_iterations="{int(p.noslip_iterations)}" gravity="0 0 0">'
        f'<flag multiccd="{"enable" if p.multiccd else "disable"}"/></option>',
        '<visual><global offwidth="800" offheight="600"/><quality shadowsize="2048"/>'
        '<headlight ambient="0.35 0.35 0.35" diffuse="0.55 0.55 0.55" specular="0.1 0.1 0.1"/></visual>',
        f'<default><geom condim="{int(p.condim)}" friction="{scene.mu:.9g} {torsional:.9g} 0" '
        f'solref="{_num(p.solref)}" solimp="{_num(p.solimp)}"/></default>',
        "<asset>", '<texture name="sky" type="skybox" builtin="gradient" rgb1="1 1 1" rgb2="0.86 0.89 0.93" '
        'width="32" height="32"/>', *assets, "</asset>",
        '<worldbody>', '<light name="top" directional="true" pos="0 0 1" dir="0 0 -1" castshadow="false"/>', *bodies,
        "</worldbody>",
        "<equality>", *equality, "</equality>",
        "<actuator>", *_actuators(scene), "</actuator>",
        "</mujoco>",
    ])


def compile_model(xml: str):
    """MjModel of an MJCF text (GripError naming MuJoCo's message when it refuses)."""
    mujoco = mujoco_module()
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise GripError(f"MuJoCo refused the model: {str(exc).splitlines()[0]}") from None
