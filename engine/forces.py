"""Force balance of set-force (pneumatic) fingers: can the actuators hold each part?

A pneumatic slide pushes its finger along the finger's closing direction d_k with a set
force F_k (a pressure regulator per slide, or one for all three) and nothing else: the
slide's guide takes every force across d_k and every moment. With the part held at its
three contacts (point contacts with Coulomb friction, as in the grasp model of
docs/grasp-rules.md), finger k's equilibrium along its slide is ``f_k . d_k = F_k`` for
the contact force f_k the finger applies, and the part's equilibrium under an external
load w = (force g, torque about the centre of mass c) is

    sum_k f_k + g = 0,    sum_k (p_k - c) x f_k = 0   (load through c),

with every f_k inside the friction cone of contact k. Position-controlled actuators
(electric slides, a centric gripper's coupled jaws) hold their position instead and need
no such balance; set forces do: three fingers closing along directions that do not
balance (two pushing along +y, one along -y) push the part out of the grasp.

``balance`` writes this as one linear program (HiGHS, through highspy: ``solve_lp``) over every
part of a design: the cone is the inscribed pyramid of CONE_SIDES unit edges
``cos(alpha) u + sin(alpha) (cos(2 pi j/s) t1 + sin(2 pi j/s) t2)``, alpha = atan(mu)
(inside the Coulomb cone, so a solution of the LP is a solution with the real cone); the
loads are a force of gamma newtons along each of +-x, +-y, +-z of the gripper frame (six
cases, each with its own contact forces, the set forces shared: a held part must also stay
held when the robot turns); the unknowns are the set forces F (3, or 1 when the three
slides share one regulator) in [f_min, f_max] and gamma >= 0, and the LP maximises gamma,
the load every part withstands along every axis direction. gamma = 0 is exactly static
equilibrium without a load (a pair of opposite load cases averages to it). With the set
forces fixed the loads a part withstands form a convex set holding the six axis loads, so
it holds every load of at most gamma / sqrt(3) in any direction (the cross-polytope of
radius gamma holds that ball). The design balances when the LP is feasible and
gamma / sqrt(3) reaches each part's required load (its weight times (g + extra
acceleration), 0 when its mass is unknown).

Arrays float64; lengths mm, forces N, gripper frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gripdesign.engine.vectors import cross

CONE_SIDES = 8  # edges of the inscribed friction pyramid of the force balance (conservative)
LOADS = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]])
LOAD_TOL = 1e-6  # N: gamma may fall this far below a required load (LP rounding)


@dataclass(frozen=True)
class Balance:
    """The force balance of one design. ok: every part held; forces_n: (3,) the chosen set
    forces (None when infeasible); capacity_n: gamma, the load each part withstands along
    every gripper axis with those forces (None when infeasible); required_n: (m,) each
    part's load; unbalanced: |sum_k d_k|, the net push of the closing directions with equal
    forces, as a fraction of one finger's force (0 for three jaws 120 deg apart); failing: indices of
    the parts that no set forces hold on their own (empty when each part alone balances)."""

    ok: bool
    forces_n: np.ndarray | None
    capacity_n: float | None
    required_n: np.ndarray
    unbalanced: float
    failing: tuple
    equal_forces: bool
    force_range_n: tuple
    contact_forces: np.ndarray | None = None  # (m,6,3,3) N: each load case's contact forces f_k (feasible only)


def highs_module():
    """highspy, HiGHS's own Python binding (a dependency: the solver scipy.optimize.linprog
    runs, imported in about 10 ms where scipy.optimize takes 75-115 ms in every solve)."""
    try:
        import highspy
    except ImportError as exc:  # a dependency: only a broken install lacks it
        raise ImportError("the force balance needs highspy: pip install highspy") from exc
    return highspy


def solve_lp(cost: np.ndarray, a_eq: np.ndarray, b_eq: np.ndarray, lower: np.ndarray, upper: np.ndarray):
    """min cost . x subject to a_eq x = b_eq and lower <= x <= upper (inf: no bound) with
    HiGHS; cost, lower, upper (n,), a_eq (r, n) dense, b_eq (r,). Returns x (n,) at an optimum,
    or None when HiGHS does not report one (infeasible, unbounded or failed). The same problem
    as scipy.optimize.linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=..., method="highs") (twin in
    tests/test_forces.py)."""
    hs = highs_module()
    cols, rows = np.nonzero(a_eq.T)  # column-major: by column, then row
    lp = hs.HighsLp()
    lp.num_col_, lp.num_row_ = a_eq.shape[1], a_eq.shape[0]
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = cost, lower, upper
    lp.row_lower_ = lp.row_upper_ = b_eq
    lp.a_matrix_.format_ = hs.MatrixFormat.kColwise
    lp.a_matrix_.start_ = np.searchsorted(cols, np.arange(a_eq.shape[1] + 1)).astype(np.int32)
    lp.a_matrix_.index_ = rows.astype(np.int32)
    lp.a_matrix_.value_ = a_eq[rows, cols]
    highs = hs.Highs()
    highs.setOptionValue("output_flag", False)
    highs.passModel(lp)
    highs.run()
    if highs.getModelStatus() != hs.HighsModelStatus.kOptimal:
        return None
    return np.array(highs.getSolution().col_value, dtype=np.float64)


def pyramid_edges(normals: np.ndarray, mu: float, sides: int = CONE_SIDES) -> np.ndarray:
    """(n,sides,3) unit edges of the friction pyramid inscribed in each contact's Coulomb
    cone about the inward normal u = -n (normals (n,3) outward unit); t1 is the unit
    projection of the gripper z axis on the tangent plane (x where z is nearly normal)."""
    u = -np.asarray(normals, dtype=np.float64)
    ref = np.where(np.abs(u[:, 2:3]) > 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]))
    t1 = ref - np.sum(ref * u, axis=1, keepdims=True) * u
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = cross(u, t1)
    alpha = math.atan(mu)
    ang = 2.0 * np.pi * np.arange(sides) / sides
    return (math.cos(alpha) * u[:, None, :] + math.sin(alpha) * (
        np.cos(ang)[None, :, None] * t1[:, None, :] + np.sin(ang)[None, :, None] * t2[:, None, :]))


def _part_rows(points, normals, directions, com, mu, n_force):
    """Equality rows of one part for one load case: (A_lambda (9, 3s), A_F (9, n_force))
    with rows 0-2 force balance, 3-5 torque balance / scale (the largest lever, mm, for
    conditioning), 6-8 f_k . d_k - F_k."""
    edges = pyramid_edges(normals, mu)  # (3,s,3)
    s = edges.shape[1]
    arm = points - com  # (3,3)
    scale = max(float(np.linalg.norm(arm, axis=1).max()), 1e-9)
    torque = cross(arm[:, None, :], edges) / scale  # (3,s,3)
    a_lam = np.zeros((9, 3 * s))
    a_force = np.zeros((9, n_force))
    for k in range(3):
        cols = slice(k * s, (k + 1) * s)
        a_lam[0:3, cols] = edges[k].T
        a_lam[3:6, cols] = torque[k].T
        a_lam[6 + k, cols] = edges[k] @ directions[k]
        a_force[6 + k, 0 if n_force == 1 else k] = -1.0
    return a_lam, a_force


def _solve(points, normals, directions, coms, mu, required, equal, f_range):
    """The LP of `balance` over the given parts; returns (forces (3,), gamma, contact forces
    (m,6,3,3)), or (None, None, None) when no set forces hold them."""
    m = points.shape[0]
    n_force = 1 if equal else 3
    blocks = [_part_rows(points[p], normals[p], directions, coms[p], mu, n_force) for p in range(m)]
    n_lam = blocks[0][0].shape[1]
    n_cases = LOADS.shape[0]
    n_var = n_force + 1 + m * n_cases * n_lam  # F, gamma, lambdas
    rows, rhs = [], []
    for p, (a_lam, a_force) in enumerate(blocks):
        for c in range(n_cases):
            a = np.zeros((9, n_var))
            a[:, :n_force] = a_force
            a[0:3, n_force] = LOADS[c]  # + gamma * load direction: sum f + g = 0
            start = n_force + 1 + (p * n_cases + c) * n_lam
            a[:, start:start + n_lam] = a_lam
            rows.append(a)
            rhs.append(np.zeros(9))
    cost = np.zeros(n_var)
    cost[n_force] = -1.0  # maximise gamma
    lower, upper = np.zeros(n_var), np.full(n_var, np.inf)
    lower[:n_force], upper[:n_force] = f_range
    lower[n_force] = math.sqrt(3.0) * float(max(required, default=0.0))
    x = solve_lp(cost, np.vstack(rows), np.concatenate(rhs), lower, upper)
    if x is None:
        return None, None, None
    forces = np.repeat(x[:1], 3) if equal else x[:3].copy()
    lam = x[n_force + 1:].reshape(m, n_cases, 3, -1)  # (m,6,3,s)
    edges = np.stack([pyramid_edges(normals[p], mu) for p in range(m)])  # (m,3,s,3)
    return forces, float(x[n_force]), np.einsum("pckj,pkjx->pckx", lam, edges)


def balance(points: np.ndarray, normals: np.ndarray, directions: np.ndarray, coms: np.ndarray, mu: float,
            required: np.ndarray, f_min: float, f_max: float, equal: bool) -> Balance:
    """Set forces that hold every part (module docstring).

    points, normals: (m,3,3) each part's contacts and outward unit normals (gripper frame,
    mm); directions: (3,3) unit closing directions d_k; coms: (m,3) the parts' centres of
    mass (gripper frame, mm); mu: friction coefficient; required: (m,) N, the load each
    part must withstand; f_min, f_max: N, the range a finger's set force may take; equal:
    one set force for all three fingers.
    """
    points, normals = np.asarray(points, dtype=np.float64), np.asarray(normals, dtype=np.float64)
    directions, coms = np.asarray(directions, dtype=np.float64), np.asarray(coms, dtype=np.float64)
    required = np.asarray(required, dtype=np.float64)
    f_range = (float(f_min), float(f_max))
    forces, gamma, contact = _solve(points, normals, directions, coms, mu, required.tolist(), equal, f_range)
    ok = forces is not None and gamma + LOAD_TOL >= math.sqrt(3.0) * float(required.max(initial=0.0))
    failing = ()
    if forces is None:
        failing = tuple(p for p in range(points.shape[0])
                        if _solve(points[p:p + 1], normals[p:p + 1], directions, coms[p:p + 1], mu,
                                  [float(required[p])], equal, f_range)[0] is None)
    return Balance(ok=bool(ok), forces_n=forces, capacity_n=gamma, required_n=required,
                   unbalanced=float(np.linalg.norm(directions.sum(axis=0))),
                   failing=failing, equal_forces=bool(equal), force_range_n=f_range, contact_forces=contact)
