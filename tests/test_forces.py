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


def _linprog_twin(cost, a_eq, b_eq, lower, upper):
    """scipy.optimize.linprog on the same problem as engine.forces.solve_lp: (x or None, optimum)."""
    from scipy.optimize import linprog

    bounds = [(lo, None if math.isinf(hi) else hi) for lo, hi in zip(lower, upper)]
    res = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
    return (res.x, float(res.fun)) if res.status == 0 else (None, None)


def _random_lp(rng, kind: str):
    """A random equality LP in solve_lp's form: feasible ('feasible', a known point), infeasible
    (a row contradicting another), degenerate (repeated rows, fixed variables, ties in cost)."""
    rows, cols = int(rng.integers(2, 12)), int(rng.integers(3, 30))
    a = rng.normal(0.0, 1.0, (rows, cols)) * (rng.random((rows, cols)) < 0.6)
    lower = np.where(rng.random(cols) < 0.8, 0.0, -rng.uniform(0.0, 5.0, cols))
    upper = np.where(rng.random(cols) < 0.5, np.inf, lower + rng.uniform(0.0, 10.0, cols))
    x0 = lower + rng.uniform(0.0, 1.0, cols) * np.where(np.isinf(upper), 3.0, upper - lower)
    b = a @ x0
    cost = rng.normal(0.0, 1.0, cols)
    if kind == "infeasible":
        a = np.vstack([a, a[:1]])
        b = np.r_[b, b[0] + 1.0]
    elif kind == "degenerate":
        a = np.vstack([a, a[:1], 2.0 * a[-1:]])
        b = np.r_[b, b[0], 2.0 * b[-1]]
        cost[: cols // 2] = 1.0  # ties: many optimal vertices
        upper[0] = lower[0]  # a fixed variable
        b = a @ np.r_[lower[0], x0[1:]]
    cost = np.abs(cost) * np.where(np.isinf(upper), 1.0, rng.choice([-1.0, 1.0], cols))  # bounded below
    return cost, a, b, lower, upper


@pytest.mark.parametrize("kind", ["feasible", "infeasible", "degenerate"])
def test_solve_lp_matches_scipy_linprog(kind):
    """HiGHS through highspy (the fast path) against scipy.optimize.linprog (method highs), 200
    seeded LPs of each kind: the same feasibility, the same optimum (1e-7 relative), and an x
    that satisfies every constraint (several optimal vertices may exist: x itself may differ)."""
    from gripdesign.engine.forces import solve_lp

    rng = np.random.default_rng({"feasible": 11, "infeasible": 12, "degenerate": 13}[kind])
    solved = 0
    for _ in range(200):
        cost, a, b, lower, upper = _random_lp(rng, kind)
        x = solve_lp(cost, a, b, lower, upper)
        twin, optimum = _linprog_twin(cost, a, b, lower, upper)
        assert (x is None) == (twin is None)
        if x is None:
            continue
        solved += 1
        scale = 1.0 + np.abs(a).sum(axis=1) * np.abs(x).max()
        assert (np.abs(a @ x - b) <= 1e-7 * scale).all()
        assert (x >= lower - 1e-9).all() and (x <= upper + 1e-9).all()
        assert cost @ x == pytest.approx(optimum, rel=1e-7, abs=1e-7)
    assert solved == 0 if kind == "infeasible" else solved >= 150


def test_balance_matches_a_scipy_linprog_twin(monkeypatch):
    """balance with HiGHS through highspy against the same LP through scipy.optimize.linprog,
    on 150 random three-finger grasps of one to three parts (equal and chosen forces, some
    with loads): the same verdict and failing parts, the same capacity (1e-6 N), and the fast
    path's forces hold every part with it (its contact forces certified)."""
    from gripdesign.engine import forces as fm

    rng = np.random.default_rng(21)
    seen = {True: 0, False: 0}
    for case in range(150):
        m = int(rng.integers(1, 4))
        pts, nrm = np.empty((m, 3, 3)), np.empty((m, 3, 3))
        base = rng.uniform(0.0, 2 * np.pi) + np.array([0.0, 2.0, 4.0]) * np.pi / 3 + rng.normal(0.0, 0.5, 3)
        d = -np.stack([np.cos(base), np.sin(base), np.zeros(3)], axis=1)
        for p in range(m):
            ang = base + rng.normal(0.0, 0.15, 3)
            radius = rng.uniform(5.0, 30.0, 3)
            pts[p] = np.stack([radius * np.cos(ang), radius * np.sin(ang), rng.uniform(-3, 3, 3)], axis=1)
            n = np.stack([np.cos(ang + rng.normal(0, 0.3, 3)), np.sin(ang + rng.normal(0, 0.3, 3)),
                          rng.normal(0.0, 0.2, 3)], axis=1)
            nrm[p] = n / np.linalg.norm(n, axis=1, keepdims=True)
        com = rng.uniform(-2, 2, (m, 3))
        required = np.where(rng.random(m) < 0.3, rng.uniform(0.0, 20.0, m), 0.0)
        equal = bool(case % 2)
        fast = balance(pts, nrm, d, com, MU, required, 5.0, 60.0, equal)
        with monkeypatch.context() as mp:
            mp.setattr(fm, "solve_lp", lambda *lp: _linprog_twin(*lp)[0])
            slow = balance(pts, nrm, d, com, MU, required, 5.0, 60.0, equal)
        assert fast.ok == slow.ok and fast.failing == slow.failing, case
        assert (fast.forces_n is None) == (slow.forces_n is None), case
        if fast.forces_n is not None:
            assert fast.capacity_n == pytest.approx(slow.capacity_n, abs=1e-6), case
            if fast.ok:
                _certify(fast, pts, nrm, d, com, required)
        seen[fast.ok] += 1
    assert seen[True] >= 20 and seen[False] >= 20
