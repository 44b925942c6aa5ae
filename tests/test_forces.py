"""The force balance of set-force fingers (engine/forces.py), against a non-negative least-squares twin."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import nnls

from gripdesign.engine.forces import CONE_SIDES, LOADS, balance, pyramid_edges

MU = 0.6


def _radial(angles_deg, radius=20.0):
    ang = np.radians(angles_deg)
    pts = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(3)], axis=1)
    nrm = np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], axis=1)
    return pts[None], nrm[None], -nrm


def _two_against_one():
    """Two fingers push along +y at x = -+8, one along -y opposite them (a flat-sided part)."""
    pts = np.array([[[-8.0, -10.0, 0.0], [8.0, -10.0, 0.0], [0.0, 10.0, 0.0]]])
    nrm = np.array([[[0.0, -1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 1.0, 0.0]]])
    return pts, nrm, -nrm[0]


def _certify(res, pts, nrm, d, com, required):
    """The LP's contact forces satisfy every constraint it was given (an independent check)."""
    f = res.contact_forces  # (m,6,3,3)
    alpha = math.atan(MU)
    for p in range(pts.shape[0]):
        for c in range(LOADS.shape[0]):
            load = res.capacity_n * LOADS[c]
            fk = f[p, c]
            assert np.allclose(fk.sum(axis=0) + load, 0.0, atol=1e-6 * max(1.0, res.forces_n.max()))
            assert np.allclose(np.cross(pts[p] - com[p], fk).sum(axis=0), 0.0, atol=1e-5 * max(1.0, res.forces_n.max()))
            assert np.allclose(np.einsum("kc,kc->k", fk, d), res.forces_n, atol=1e-6 * max(1.0, res.forces_n.max()))
            u = -nrm[p]
            cos = np.einsum("kc,kc->k", fk, u) / np.maximum(np.linalg.norm(fk, axis=1), 1e-12)
            assert (np.arccos(np.clip(cos, -1, 1)) <= alpha + 1e-7).all()
    assert res.capacity_n + 1e-6 >= math.sqrt(3.0) * float(np.max(required, initial=0.0))


def test_three_jaws_120_deg_apart_balance_with_equal_forces():
    pts, nrm, d = _radial([0.0, 120.0, 240.0])
    res = balance(pts, nrm, d, np.zeros((1, 3)), MU, np.zeros(1), 5.0, 60.0, equal=True)
    assert res.ok and res.unbalanced < 1e-12 and np.allclose(res.forces_n, 60.0)
    assert res.capacity_n > 10.0  # friction holds a load in every direction
    _certify(res, pts, nrm, d, np.zeros((1, 3)), np.zeros(1))


def test_two_against_one_fails_with_equal_forces_and_balances_with_chosen_ones():
    pts, nrm, d = _two_against_one()
    equal = balance(pts, nrm, d, np.zeros((1, 3)), MU, np.zeros(1), 5.0, 60.0, equal=True)
    assert not equal.ok and equal.forces_n is None and equal.failing == (0,)
    assert equal.unbalanced == pytest.approx(1.0)  # the net push is one finger's force
    chosen = balance(pts, nrm, d, np.zeros((1, 3)), MU, np.zeros(1), 5.0, 60.0, equal=False)
    assert chosen.ok
    f1, f2, f3 = chosen.forces_n
    assert f3 == pytest.approx(f1 + f2, abs=1e-6)  # the lone finger pushes as hard as the pair
    _certify(chosen, pts, nrm, d, np.zeros((1, 3)), np.zeros(1))
    # but nothing holds a load along the closing axis: set forces along y fix the y balance
    assert chosen.capacity_n == pytest.approx(0.0, abs=1e-9)
    assert not balance(pts, nrm, d, np.zeros((1, 3)), MU, np.array([1.0]), 5.0, 60.0, equal=False).ok


def test_a_known_weight_needs_the_friction_to_hold_it():
    pts, nrm, d = _radial([0.0, 120.0, 240.0])
    light = balance(pts, nrm, d, np.zeros((1, 3)), MU, np.array([5.0]), 5.0, 60.0, equal=False)
    assert light.ok and light.capacity_n / math.sqrt(3.0) >= 5.0
    _certify(light, pts, nrm, d, np.zeros((1, 3)), np.array([5.0]))
    heavy = balance(pts, nrm, d, np.zeros((1, 3)), MU, np.array([500.0]), 5.0, 60.0, equal=False)
    assert not heavy.ok


def test_pyramid_edges_lie_on_the_cone():
    nrm = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.6, 0.8, 0.0]])
    e = pyramid_edges(nrm, MU)
    assert e.shape == (3, CONE_SIDES, 3) and np.allclose(np.linalg.norm(e, axis=2), 1.0)
    cos = np.einsum("kjc,kc->kj", e, -nrm)
    assert np.allclose(cos, math.cos(math.atan(MU)))


def _nnls_feasible(pts, nrm, d, com) -> float:
    """Residual of the zero-load balance with all three set forces 1 N, by non-negative
    least squares on the pyramid weights (a twin of the LP's feasibility)."""
    edges = pyramid_edges(nrm[0], MU)
    s = edges.shape[1]
    arm = pts[0] - com[0]
    scale = np.linalg.norm(arm, axis=1).max()
    a = np.zeros((9, 3 * s))
    for k in range(3):
        a[0:3, k * s:(k + 1) * s] = edges[k].T
        a[3:6, k * s:(k + 1) * s] = (np.cross(arm[k], edges[k]) / scale).T
        a[6 + k, k * s:(k + 1) * s] = edges[k] @ d[k]
    b = np.r_[np.zeros(6), np.ones(3)]
    return nnls(a, b)[1]


def test_equal_force_feasibility_matches_a_least_squares_twin():
    rng = np.random.default_rng(3)
    agree, decided, feasible = 0, 0, 0
    for _ in range(300):
        ang = rng.uniform(0.0, 2 * np.pi) + np.array([0.0, 2.0, 4.0]) * np.pi / 3 + rng.normal(0.0, 0.6, 3)
        radius = rng.uniform(5.0, 30.0, 3)
        pts = np.stack([radius * np.cos(ang), radius * np.sin(ang), rng.uniform(-3, 3, 3)], axis=1)[None]
        tilt = rng.normal(0.0, 0.3, 3)
        nrm = np.stack([np.cos(ang + tilt), np.sin(ang + tilt), rng.normal(0.0, 0.2, 3)], axis=1)
        nrm = (nrm / np.linalg.norm(nrm, axis=1, keepdims=True))[None]
        d = -nrm[0] * np.array([1.0, 1.0, 0.0])
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        com = rng.uniform(-2, 2, (1, 3))
        residual = _nnls_feasible(pts, nrm, d, com)
        res = balance(pts, nrm, d, com, MU, np.zeros(1), 1.0, 1.0, equal=True)
        if residual < 1e-9 or residual > 1e-5:  # clear on both sides
            decided += 1
            agree += res.ok == (residual < 1e-9)
        if res.ok:
            feasible += 1
            _certify(res, pts, nrm, d, com, np.zeros(1))
    assert decided >= 250 and agree == decided
    assert 50 <= feasible <= 250  # both answers are well represented
