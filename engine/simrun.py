"""The physics check's test sequence on a compiled model, and its measurements (docs/simulate.md).

Per part (engine.simmodel builds the model):

1. close: the fingers start open (q = q_open) around the part, held at its grasp pose, and
   close (electric: the servo target ramps closed at close_speed; pneumatic: the set force);
2. down: the part is released under gravity with the gripper pointing down (+z, the
   approach direction, along gravity);
3. the gripper turns (each turn 90 deg, smoothly over TURN_S, then held HOLD_S) so gravity
   points along +x, +y, -z (up), -x, -y of the gripper frame;
4. shake x, y, z: pointing down again, the gripper shakes with acceleration
   accel sin(2 pi f t) along each of its axes for SHAKE_CYCLES cycles.

The world frame is the gripper frame, so the gripper's motion enters as the inertial
acceleration of that frame: gravity minus the gripper's acceleration, a uniform field on
every body (exact for the translations of the shake; the turns are slow, and their
centrifugal terms are left out: docs/simulate.md).

Measured every SAMPLE_STEPS steps, from the release on, per part:
- slip: for finger k, the displacement of the part's material point at the design's contact
  k relative to the finger (the finger's travel along its slide taken out), max over k, mm;
  the part's rotation since the release, deg (the fingers only translate);
- force ratio: per finger, mu N / |T| of the resultant contact force split along the
  force-weighted mean contact normal (>= 1 sticks, 1 slips, 0 no contact); the least over
  the grasping fingers (those touching the part when it is released) and the phase's
  samples (capped at RATIO_CAP);
- held: at the end of the phase the part still touches every grasping finger, and at least
  two. A part that touches no finger for LOST_S is dropped; the remaining phases are not
  simulated (held False).
Pure computation on arrays and the MuJoCo model: no disk.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gripdesign.engine.errors import GripError
from gripdesign.engine.simmodel import MM, SimPart, SimScene, mujoco_module

G = 9.81  # m/s^2
TURN_S = 0.2
HOLD_S = 0.2
RELEASE_S = 0.3
SETTLE_S = 0.1
SHAKE_CYCLES = 2
SAMPLE_STEPS = 5
LOST_S = 0.05
RATIO_CAP = 100.0
MIN_FORCE_N = 1e-3  # a finger touches the part when its contact normal force exceeds this

DOWN, UP = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])
X, Y = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
WARNINGS = ("INERTIA", "CONTACTFULL", "CNSTRFULL", "BADQPOS", "BADQVEL", "BADQACC", "BADCTRL")
TURNS = (("side +x", X), ("side +y", Y), ("up", UP), ("side -x", -X), ("side -y", -Y))


@dataclass(frozen=True)
class Phase:
    """One step of the sequence: gravity turns through `path` (unit directions, gripper frame;
    one TURN_S per step), then holds; `shake` (3,) or None the shake axis."""

    name: str
    duration: float
    path: tuple
    shake: np.ndarray | None = None


@dataclass(frozen=True)
class PhaseResult:
    name: str
    held: bool
    slip_mm: float | None
    slip_deg: float | None
    min_force_ratio: float | None
    simulated: bool

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class PartRun:
    """A part's sequence: phases, and its final state (part pose (4,4) gripper mm, finger
    travel (3,) mm) for the picture; steps simulated; dropped_in: the phase where it was lost."""

    phases: tuple
    final_pose: np.ndarray
    final_q: np.ndarray
    steps: int
    dropped_in: str | None
    qpos: np.ndarray  # the model's final state (for offscreen pictures)
    grasping: tuple = (True, True, True)  # which fingers touched the part at its release
    warnings: tuple = ()  # (MuJoCo warning, times) raised during the run, e.g. ("BADQACC", 3): it diverged


def sequence(shake_hz: float) -> list[Phase]:
    """The phases after closing (module docstring)."""
    out = [Phase("down", RELEASE_S, (DOWN,))]
    prev = DOWN
    for name, g in TURNS:
        out.append(Phase(name, TURN_S + HOLD_S, (prev, g)))
        prev = g
    cycle = SHAKE_CYCLES / shake_hz
    out.append(Phase("shake x", TURN_S + cycle, (prev, DOWN), X))
    out += [Phase("shake y", cycle, (DOWN,), Y), Phase("shake z", cycle, (DOWN,), DOWN)]
    return out


def _slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Unit vector a fraction s (smoothstep-eased) of the way from unit a to unit b."""
    s = s * s * (3.0 - 2.0 * s)
    angle = math.acos(max(-1.0, min(1.0, float(a @ b))))
    if angle < 1e-12:
        return a.copy()
    return (math.sin((1 - s) * angle) * a + math.sin(s * angle) * b) / math.sin(angle)


def gravity(phase: Phase, t: float, accel: float, shake_hz: float) -> np.ndarray:
    """Gravity vector (3,) m/s^2 in the gripper frame at time t (s) into the phase."""
    path = phase.path
    steps = len(path) - 1
    if steps and t < steps * TURN_S:
        i = min(int(t / TURN_S), steps - 1)
        g = _slerp(path[i], path[i + 1], (t - i * TURN_S) / TURN_S) * G
    else:
        g = path[-1] * G
    if phase.shake is not None:
        ts = t - steps * TURN_S
        if ts > 0:
            g = g - accel * math.sin(2 * math.pi * shake_hz * ts) * phase.shake
    return g


class _Probe:
    """Indices of the model the measurements read (bodies, joints, geoms)."""

    def __init__(self, model, mujoco):
        body = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        self.part = body("part")
        self.fingers = [body(f"finger_{k}") for k in (1, 2, 3)]
        jnt = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"slide_{k}") for k in (1, 2, 3)]
        self.qadr = np.array([model.jnt_qposadr[j] for j in jnt])
        self.part_q = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "part")]
        self.part_v = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "part")]
        owner = np.full(model.nbody, -1)
        owner[self.fingers] = [0, 1, 2]
        self.geom_finger = owner[model.geom_bodyid]
        self.geom_part = model.geom_bodyid == self.part


def finger_forces(model, data, probe: _Probe, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """(normal force (3,) N, force ratio (3,)) of each finger's contacts with the part
    (module docstring; ratio 0 where a finger does not touch)."""
    n = data.ncon
    normal, ratio = np.zeros(3), np.zeros(3)
    if n == 0:
        return normal, ratio
    con = data.contact
    geom = np.asarray(con.geom[:n])
    addr = np.asarray(con.efc_address[:n])
    fk = np.where(probe.geom_part[geom[:, 0]], probe.geom_finger[geom[:, 1]],
                  np.where(probe.geom_part[geom[:, 1]], probe.geom_finger[geom[:, 0]], -1))
    keep = (fk >= 0) & (addr >= 0)
    if not keep.any():
        return normal, ratio
    addr, fk = addr[keep], fk[keep]
    frame = np.asarray(con.frame[:n])[keep].reshape(-1, 3, 3)
    local = np.stack([data.efc_force[addr], data.efc_force[addr + 1], data.efc_force[addr + 2]], axis=1)
    world = np.einsum("ci,cij->cj", local, frame)  # force on geom 2 ... sign irrelevant per finger below
    sign = np.where(probe.geom_part[geom[keep][:, 1]], 1.0, -1.0)[:, None]
    world, nrm = world * sign, frame[:, 0] * sign
    for k in range(3):
        sel = fk == k
        fn = local[sel, 0]
        if fn.sum() <= MIN_FORCE_N:
            continue
        mean_n = (fn[:, None] * nrm[sel]).sum(axis=0)
        mean_n /= max(np.linalg.norm(mean_n), 1e-300)
        total = world[sel].sum(axis=0)
        along = float(total @ mean_n)
        tang = float(np.linalg.norm(total - along * mean_n))
        normal[k] = fn.sum()
        ratio[k] = min(RATIO_CAP, mu * abs(along) / tang) if tang > 1e-12 else RATIO_CAP
    return normal, ratio


def _pose(data, probe: _Probe) -> tuple[np.ndarray, np.ndarray]:
    return data.xmat[probe.part].reshape(3, 3).copy(), data.xpos[probe.part].copy()


def _slip(rot, pos, ref, q) -> tuple[float, float]:
    """(translational slip mm, rotation deg) since the release (module docstring): the part at
    (rot, pos), the fingers at travel q (3,) m, against the _Release ref."""
    now = ref.contacts @ rot.T + pos
    fingers = ref.points0 + ((q - ref.q0)[:, None] * ref.axes)
    mm = float(np.linalg.norm(now - fingers, axis=1).max()) / MM
    rel = rot @ ref.rot0.T
    deg = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(rel) - 1.0) / 2.0))))
    return mm, deg


def _close(model, data, scene: SimScene, part: SimPart, probe: _Probe, mujoco) -> int:
    """Open the fingers around the held part and close them; returns the steps taken."""
    act, p = scene.actuation, scene.params
    q_open = np.array([f.q_open for f in scene.fingers]) * MM
    q_far = np.array([f.q_far for f in scene.fingers]) * MM
    data.qpos[probe.qadr] = q_open
    mujoco.mj_forward(model, data)
    hold_q = data.qpos[probe.part_q:probe.part_q + 7].copy()
    reach = float((np.asarray(part.grasp_q) * MM - q_open).max()) + 2 * act.reserve_mm * MM
    speed = p.pneumatic_speed if act.kind == "pneumatic" else p.close_speed
    steps = int(round((reach / speed + SETTLE_S) / p.timestep))
    model.opt.gravity[:] = DOWN * G
    for i in range(steps):
        t = i * p.timestep
        if act.kind == "pneumatic":
            data.ctrl[:] = [float(sum(act.forces_n))] if act.synchronized else list(act.forces_n)
        else:
            target = np.minimum(q_open + p.close_speed * t, q_far)
            data.ctrl[:] = target[:1] if act.synchronized else target
        mujoco.mj_step(model, data)
        data.qpos[probe.part_q:probe.part_q + 7] = hold_q
        data.qvel[probe.part_v:probe.part_v + 6] = 0.0
    return steps


def _servo_targets(scene: SimScene, t_total: float) -> np.ndarray:
    """Electric servo targets (m) at time t_total since closing began (the ramp keeps going)."""
    q_open = np.array([f.q_open for f in scene.fingers]) * MM
    q_far = np.array([f.q_far for f in scene.fingers]) * MM
    return np.minimum(q_open + scene.params.close_speed * t_total, q_far)


def run_part(model, scene: SimScene, part: SimPart, shake_hz: float) -> PartRun:
    """The test sequence for one part (module docstring); deterministic for a given model."""
    mujoco = mujoco_module()
    try:
        return _run(mujoco, model, scene, part, shake_hz)
    except mujoco.FatalError as exc:
        raise GripError(f"part {part.name}: MuJoCo stopped ({str(exc).splitlines()[0]})") from None


@dataclass(frozen=True)
class _Release:
    """What slip is measured against: the part's pose (rot0 (3,3), pos0 (3,) m), the fingers' travel
    q0 (3,) m and the design's contact points (part frame, and in the world at the release, m) at
    the release; axes (3,3) the closing directions; grasp (3,) the fingers touching the part then."""

    rot0: np.ndarray
    pos0: np.ndarray
    q0: np.ndarray
    contacts: np.ndarray
    points0: np.ndarray
    axes: np.ndarray
    grasp: np.ndarray


def _run(mujoco, model, scene: SimScene, part: SimPart, shake_hz: float) -> PartRun:
    data = mujoco.MjData(model)
    probe = _Probe(model, mujoco)
    steps = _close(model, data, scene, part, probe, mujoco)
    contacts = np.asarray(part.contacts, dtype=np.float64) * MM
    rot0, pos0 = _pose(data, probe)
    ref = _Release(rot0, pos0, data.qpos[probe.qadr].copy(), contacts, contacts @ rot0.T + pos0,
                   np.array([f.axis for f in scene.fingers], dtype=np.float64),
                   finger_forces(model, data, probe, scene.mu)[0] > MIN_FORCE_N)
    results, dropped_in, t_run = [], None, steps * scene.params.timestep
    for phase in sequence(shake_hz):
        if dropped_in is not None:
            results.append(PhaseResult(phase.name, False, None, None, None, False))
            continue
        result, lost, n = _phase(mujoco, model, data, probe, scene, part, phase, ref, t_run, shake_hz)
        results.append(result)
        steps, t_run = steps + n, t_run + phase.duration
        dropped_in = phase.name if lost else None
    rot, pos = _pose(data, probe)
    final = np.eye(4)
    final[:3, :3], final[:3, 3] = rot, pos / MM
    warned = tuple((name, int(data.warning[int(getattr(mujoco.mjtWarning, f"mjWARN_{name}"))].number))
                   for name in WARNINGS)
    return PartRun(tuple(results), final, data.qpos[probe.qadr].copy() / MM, steps, dropped_in, data.qpos.copy(),
                   tuple(bool(x) for x in ref.grasp), tuple(w for w in warned if w[1] > 0))


def _phase(mujoco, model, data, probe, scene, part, phase: Phase, ref: _Release, t_run: float,
           shake_hz: float) -> tuple[PhaseResult, bool, int]:
    """Simulate one phase, sampling every SAMPLE_STEPS steps: (its result, whether the part was
    lost, steps taken). t_run: seconds since closing began (the servo ramp's clock)."""
    p, act = scene.params, scene.actuation
    worst_mm = worst_deg = lost_for = 0.0
    least, normal, steps = RATIO_CAP, np.zeros(3), 0
    for i in range(int(round(phase.duration / p.timestep / SAMPLE_STEPS))):
        t = i * SAMPLE_STEPS * p.timestep
        model.opt.gravity[:] = gravity(phase, t, part.accel_ms2, shake_hz)
        if act.kind == "electric":
            target = _servo_targets(scene, t_run + t)
            data.ctrl[:] = target[:1] if act.synchronized else target
        mujoco.mj_step(model, data, SAMPLE_STEPS)
        steps += SAMPLE_STEPS
        rot, pos = _pose(data, probe)
        mm, deg = _slip(rot, pos, ref, data.qpos[probe.qadr])
        normal, ratio = finger_forces(model, data, probe, scene.mu)
        worst_mm, worst_deg = max(worst_mm, mm), max(worst_deg, deg)
        least = min(least, float(ratio[ref.grasp].min(initial=RATIO_CAP)) if ref.grasp.any() else 0.0)
        lost_for = lost_for + SAMPLE_STEPS * p.timestep if normal.max() <= MIN_FORCE_N else 0.0
        if lost_for >= LOST_S:
            return PhaseResult(phase.name, False, worst_mm, worst_deg, least, True), True, steps
    touch = normal > MIN_FORCE_N
    held = bool(touch[ref.grasp].all()) and int(touch.sum()) >= 2
    return PhaseResult(phase.name, held, worst_mm, worst_deg, least, True), False, steps
