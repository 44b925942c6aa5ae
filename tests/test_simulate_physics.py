"""The physics check's engine on scenes built from arrays: falls, slips, holds, determinism, stability.

engine.simmodel builds the MuJoCo model, engine.simrun runs the sequence (docs/simulate.md).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the sim extra (pip install 'gripdesign[sim]') is not installed")

from gripdesign.engine.simmodel import SimParams, build_mjcf, compile_model  # noqa: E402
from gripdesign.engine.simrun import G, gravity, run_part, sequence  # noqa: E402
from sim_cases import cylinder_scene, no_finger_scene, two_finger_block  # noqa: E402

SHAKE_HZ = 4.0


def _run(scene, part):
    return run_part(compile_model(build_mjcf(scene, part)), scene, part, SHAKE_HZ)


def test_a_part_with_no_fingers_falls():
    scene, part = no_finger_scene()
    run = _run(scene, part)
    assert run.dropped_in == "down"
    assert [p.held for p in run.phases] == [False] * len(run.phases)
    assert [p.simulated for p in run.phases] == [True] + [False] * (len(run.phases) - 1)
    # it fell along gravity (+z, away from the gripper) for the lost time at least: z = g t^2 / 2
    fall = run.final_pose[2, 3] - part.transform[2, 3]
    assert fall > 0.5 * G * 0.05 ** 2 * 1000 * 0.9
    assert abs(run.final_pose[0, 3]) < 1e-6 and abs(run.final_pose[1, 3]) < 1e-6


@pytest.mark.parametrize("mu, slips", [(0.15, True), (0.6, False)])
def test_two_flat_fingers_slip_when_mu_is_below_the_needed_value(mu, slips):
    # mass 0.1 kg, 1 N per finger: gravity along the faces needs mu >= m g / (2 F) = 0.49
    scene, part = two_finger_block(mu=mu, force=1.0)
    need = part.mass_kg * G / 2.0
    assert (mu < need) == slips
    run = _run(scene, part)
    assert run.grasping == (True, True, False)  # the third finger stands away
    down = run.phases[0]
    if slips:
        assert not down.held or down.slip_mm > 2.0
    else:
        assert down.held and down.slip_mm < 0.5 and down.slip_deg < 1.0 and down.min_force_ratio >= 1.0


@pytest.mark.parametrize("kind, synchronized", [("electric", True), ("electric", False), ("pneumatic", False)])
def test_a_well_held_cylinder_stays(kind, synchronized):
    scene, part = cylinder_scene(kind, synchronized)
    run = _run(scene, part)
    assert run.dropped_in is None
    assert [p.name for p in run.phases] == [p.name for p in sequence(SHAKE_HZ)]
    for p in run.phases:
        assert p.simulated and p.held, p
        assert p.slip_mm < 2.0 and p.slip_deg < 5.0, p
        assert p.min_force_ratio > 1.0, p
    assert np.isfinite(run.qpos).all()


def test_the_same_model_gives_the_same_result():
    scene, part = cylinder_scene("pneumatic", False)
    model = compile_model(build_mjcf(scene, part))
    a = run_part(model, scene, part, SHAKE_HZ)
    b = run_part(model, scene, part, SHAKE_HZ)
    c = run_part(compile_model(build_mjcf(scene, part)), scene, part, SHAKE_HZ)
    for other in (b, c):
        assert other.phases == a.phases
        assert np.array_equal(other.qpos, a.qpos) and other.steps == a.steps


def test_explicit_euler_lets_a_light_servo_run_away_where_implicitfast_holds():
    # a 1 g carriage: the servo's damping kv h / m is about 8 at 1 ms, beyond explicit Euler's limit of 2
    light = SimParams(carriage_kg=0.001)
    runs = {}
    for integrator in ("implicitfast", "Euler"):
        scene, part = cylinder_scene("electric", False, params=dataclasses.replace(light, integrator=integrator))
        runs[integrator] = _run(scene, part)
    travel_end = 4.0  # q_far of the box fingers, mm
    assert (runs["implicitfast"].final_q <= travel_end + 0.5).all()
    assert (runs["Euler"].final_q > 10 * travel_end).any()


def test_gravity_turns_smoothly_and_the_shake_adds_along_its_axis():
    phases = {p.name: p for p in sequence(SHAKE_HZ)}
    side = phases["side +x"]
    assert np.allclose(gravity(side, 0.0, 9.81, SHAKE_HZ), [0, 0, G])
    assert np.allclose(gravity(side, 0.1, 9.81, SHAKE_HZ), G * np.array([math.sqrt(0.5), 0, math.sqrt(0.5)]))
    assert np.allclose(gravity(side, side.duration, 9.81, SHAKE_HZ), [G, 0, 0])
    shake = phases["shake y"]
    quarter = 0.25 / SHAKE_HZ
    assert np.allclose(gravity(shake, quarter, 5.0, SHAKE_HZ), [0, -5.0, G])
    for p in phases.values():  # |g| stays g through every turn
        for t in np.linspace(0, 0.2, 9):
            if p.shake is None:
                assert np.linalg.norm(gravity(p, t, 9.81, SHAKE_HZ)) == pytest.approx(G)
