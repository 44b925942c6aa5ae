"""engine/match.py: solution boxes, their centre, the brute force, non-maximum suppression, set cover."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gripdesign.engine.match import (
    PartLabels, brute_force, covers, hull_add, hull_centre, normalize_theta, pivot_index, shortest_arc,
    smallest_cover, suppress, within,
)
from gripdesign.store.settings import Tolerances

TOL = Tolerances(eps_d=0.04, eps_gamma=math.radians(4.0), eps_phi=math.radians(17.5), eps_theta=math.radians(17.5))
EPS = np.array([TOL.eps_gamma] * 2 + [math.log1p(TOL.eps_d)] + [TOL.eps_phi] * 3 + [TOL.eps_theta] * 3)
BASE = np.array([1.0, 0.7, 40.0, 1.5, 1.6, 1.7, 0.3, -2.0, 3.1])


def grow(points: np.ndarray):
    """Hull of ``points (k, 9)`` grown one by one; ok is False once it stops fitting."""
    lo = hi = points[:1]
    ok = True
    for p in points[1:]:
        lo, hi, good = hull_add(lo, hi, p[None], TOL)
        ok &= bool(good[0])
    return lo, hi, ok


def cloud(rng, k: int, spread: float) -> np.ndarray:
    """k vectors around BASE, each coordinate within +-spread tolerances of it (d in ln space)."""
    off = rng.uniform(-spread, spread, (k, 9)) * EPS
    pts = BASE + off
    pts[:, 2] = BASE[2] * np.exp(off[:, 2])
    pts[:, 6:] = np.mod(pts[:, 6:] + math.pi, 2 * math.pi) - math.pi  # theta3 = 3.1 straddles the seam
    return normalize_theta(pts)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1), k=st.integers(2, 6))
def test_hull_is_min_max_and_shortest_arc(seed, k):
    rng = np.random.default_rng(seed)
    pts = cloud(rng, k, 1.0)  # every pair within 2 eps: always fits
    lo, hi, ok = grow(pts)
    assert ok
    lin = [0, 1, 2, 3, 4, 5]
    np.testing.assert_array_equal(lo[0, lin], pts[:, lin].min(axis=0))
    np.testing.assert_array_equal(hi[0, lin], pts[:, lin].max(axis=0))
    arc = np.mod(hi[0, 6:] - lo[0, 6:], 2 * math.pi)
    np.testing.assert_allclose(arc, shortest_arc(pts[:, 6:].T), atol=1e-12)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1), k=st.integers(2, 6))
def test_hull_fits_iff_every_dimension_spans_at_most_two_eps(seed, k):
    rng = np.random.default_rng(seed)
    pts = cloud(rng, k, 1.6)
    _, _, ok = grow(pts)
    span = pts.max(axis=0) - pts.min(axis=0)
    span[2] = math.log(pts[:, 2].max() / pts[:, 2].min())
    span[6:] = shortest_arc(pts[:, 6:].T)
    margin = 2 * EPS - span
    if np.all(margin > 1e-12):
        assert ok
    if np.any(margin < -1e-12):
        assert not ok


@settings(max_examples=200, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1), k=st.integers(1, 6))
def test_centre_covers_every_point_of_a_fitting_hull(seed, k):
    rng = np.random.default_rng(seed)
    pts = cloud(rng, k, 1.0)
    lo, hi, ok = grow(pts)
    assert ok
    v = hull_centre(lo, hi)
    assert np.all(covers(np.repeat(v, k, 0), pts, TOL, slack=1e-12))
    assert -math.pi < v[0, 6:].min() and v[0, 6:].max() <= math.pi


def test_centre_is_not_one_of_the_vectors():
    """Three parts spread by 1.8 eps in gamma1: only the middle of the box covers all three."""
    pts = np.stack([BASE, BASE, BASE])
    pts[:, 0] += np.array([-0.9, 0.9, 0.2]) * EPS[0]
    lo, hi, ok = grow(pts)
    v = hull_centre(lo, hi)[0]
    assert ok and v[0] == pytest.approx(BASE[0], abs=1e-15)
    for p in pts:  # no part's own vector covers the other two
        assert not np.all(covers(np.repeat(p[None], 3, 0), pts, TOL))
    assert np.all(covers(np.repeat(v[None], 3, 0), pts, TOL, slack=1e-12))


def test_theta_seam():
    a, b = BASE.copy(), BASE.copy()
    a[6], b[6] = math.pi - 0.1, -math.pi + 0.1  # 0.2 rad apart across the seam
    lo, hi, ok = hull_add(a[None], a[None], b[None], TOL)
    assert ok[0]
    assert abs(abs(hull_centre(lo, hi)[0, 6]) - math.pi) < 1e-12
    assert within(a[None], b[None], TOL)[0]
    c = BASE.copy()
    c[6] = 0.0  # 3 rad from both: the arc would be long
    assert not hull_add(lo, hi, c[None], TOL)[2][0]


def test_minus_pi_is_pi():
    x = BASE.copy()
    x[7] = -math.pi
    assert normalize_theta(x[None])[0, 7] == math.pi


def part(pid: int, feats, q=None, grasp_id=None, n_grasps=None) -> PartLabels:
    feats = np.atleast_2d(np.asarray(feats, dtype=np.float64))
    r = len(feats)
    q = np.full(r, 0.3) if q is None else np.asarray(q, np.float64)
    gid = np.arange(r) if grasp_id is None else np.asarray(grasp_id)
    return PartLabels(pid, n_grasps or len(np.unique(gid)), gid, np.zeros(r, np.int64), q, feats)


def test_brute_force_witness_is_the_best_solution():
    p1 = part(1, [BASE])
    near = [BASE + 0.5 * EPS * s for s in (1.0, -1.0)]
    near[0][2] = BASE[2] * math.exp(0.5 * EPS[2])
    near[1][2] = BASE[2] * math.exp(-0.5 * EPS[2])
    p2 = part(2, near, q=[0.2, 0.4], n_grasps=5)
    out = brute_force([p1, p2], TOL)
    assert list(out) == [0]
    w = out[0]
    assert w.rows == (0, 1) and w.score == 0.3 and w.part_ids == (1, 2)


def test_brute_force_finds_nothing_when_a_part_is_far():
    far = BASE.copy()
    far[2] *= 1.2  # 20 % longer edge
    assert brute_force([part(1, [BASE]), part(2, [BASE]), part(3, [far])], TOL) == {}


def test_pivot_is_fewest_grasps_then_lowest_id():
    ps = [part(3, [BASE] * 2, grasp_id=[0, 1]), part(2, [BASE] * 2, grasp_id=[0, 1]), part(5, [BASE] * 3)]
    assert pivot_index(ps) == 1


def suppress_brute(features, score, key, tol) -> np.ndarray:
    """The definition, literally: in order of score descending (ties key ascending), each
    configuration not yet suppressed starts a design and suppresses every free one within
    the tolerances of it. O(m^2)."""
    f = normalize_theta(features)
    order = sorted(range(len(f)), key=lambda i: (-float(score[i]), int(key[i])))
    owner = np.full(len(f), -1, dtype=np.int64)
    for i in order:
        if owner[i] >= 0:
            continue
        owner[i] = i
        free = np.flatnonzero(owner < 0)
        owner[free[within(np.repeat(f[i:i + 1], len(free), 0), f[free], tol)]] = i
    return owner


def family(rng, m: int, spread: float, centres: int = 3) -> np.ndarray:
    """m configurations around a few centres, coordinates within +-spread tolerances (d in ln)."""
    c = rng.integers(0, centres, m)
    off = rng.uniform(-spread, spread, (m, 9)) * EPS
    base = np.stack([BASE + np.array([0.3 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 1.1 * k, 0.0, 0.0]) for k in range(centres)])
    pts = base[c] + off
    pts[:, 2] = base[c, 2] * np.exp(off[:, 2])
    pts[:, 6:] = np.mod(pts[:, 6:] + math.pi, 2 * math.pi) - math.pi  # theta3 = 3.1 straddles the seam
    return pts


@settings(max_examples=60, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1), m=st.integers(1, 400), spread=st.sampled_from([0.5, 2.0, 6.0, 30.0]),
       ties=st.booleans())
def test_suppress_matches_its_definition(seed, m, spread, ties):
    """Random families, dense to sparse, many score ties: suppress == the literal definition."""
    rng = np.random.default_rng(seed)
    f = family(rng, m, spread)
    score = np.round(rng.uniform(0.1, 0.6, m), 1 if ties else 6)
    key = rng.permutation(m) * 3
    assert suppress(f, score, key, TOL).tolist() == suppress_brute(f, score, key, TOL).tolist()


def test_suppress_dense_then_sparse_matches_its_definition():
    """A dense blob (one starter takes most of it) then scattered singletons (many designs of one):
    the same owners as the definition."""
    rng = np.random.default_rng(4)
    f = np.concatenate([family(rng, 1500, 1.5, centres=1), family(rng, 1500, 400.0, centres=3)])
    score = np.concatenate([rng.uniform(0.5, 0.6, 1500), rng.uniform(0.1, 0.5, 1500)])
    key = np.arange(3000)
    got = suppress(f, score, key, TOL)
    assert got.tolist() == suppress_brute(f, score, key, TOL).tolist()
    assert len(np.unique(got)) > 100  # the sparse part made many designs


def test_suppress_on_the_boundaries_matches_its_definition():
    """Configurations exactly eps apart (dyadic tolerances: the test is <=) in each dimension, and
    across the theta seam: suppress takes exactly what the definition takes."""
    rows = []
    for k in range(9):
        for step in (0.0, 1.0, 1.0000001, 2.0):
            v = BASE.copy()
            if k == 2:
                v[2] = BASE[2] * math.exp(step * EPS[2])
            else:
                v[k] = BASE[k] + step * EPS[k]
            rows.append(v)
    f = np.stack(rows)
    f[:, 6:] = np.mod(f[:, 6:] + math.pi, 2 * math.pi) - math.pi
    for score in (np.linspace(1.0, 0.1, len(f)), np.linspace(0.1, 1.0, len(f)), np.full(len(f), 0.3)):
        key = np.arange(len(f))
        assert suppress(f, score, key, TOL).tolist() == suppress_brute(f, score, key, TOL).tolist()


def test_suppress_is_not_single_linkage():
    """A chain a0 - a1 - a2 (each within eps of the next, a0 and a2 not) and a far a3: single
    linkage made one cluster of the chain; suppression keeps a2 as a design of its own, since
    a1 was taken by a0 and cannot take anything."""
    a = np.stack([BASE, BASE, BASE, BASE])
    a[1, 0] += 0.9 * EPS[0]
    a[2, 0] += 1.8 * EPS[0]
    a[3, 0] += 5.0 * EPS[0]
    assert not within(a[:1], a[2:3], TOL)[0]
    assert suppress(a, np.array([0.5, 0.4, 0.3, 0.2]), np.arange(4), TOL).tolist() == [0, 0, 2, 3]
    # best first: the middle one, best scored, takes both ends
    assert suppress(a, np.array([0.4, 0.5, 0.3, 0.2]), np.arange(4), TOL).tolist() == [1, 1, 1, 3]


def test_suppress_order_ties_seam_and_tolerance_edge():
    step = BASE.copy()
    step[6] = math.pi - 0.05
    seam = np.stack([step, step])
    seam[1, 6] = -math.pi + 0.05
    assert suppress(seam, np.array([0.3, 0.3]), np.array([7, 2]), TOL).tolist() == [1, 1]  # tie: lower key
    a = np.stack([BASE, BASE])
    a[1, 3] = a[0, 3] + TOL.eps_phi * (1 - 1e-9)
    assert suppress(a, np.array([0.2, 0.3]), np.arange(2), TOL).tolist() == [1, 1]
    a[1, 3] = a[0, 3] + TOL.eps_phi * (1 + 1e-6)
    assert suppress(a, np.array([0.2, 0.3]), np.arange(2), TOL).tolist() == [0, 1]
    assert suppress(np.zeros((0, 9)), np.zeros(0), np.zeros(0, np.int64), TOL).tolist() == []


def test_smallest_cover_exact_prefers_rank_order():
    # parts 0..3; candidates in rank order
    masks = [0b0011, 0b1100, 0b0110, 0b1001, 0b0001]
    c = smallest_cover(masks, 4)
    assert c.chosen == (0, 1) and c.exact and c.ratio_bound == 1.0 and c.lower_bound == 2
    assert smallest_cover([0b0111, 0b0001], 3).chosen == (0,)


def test_smallest_cover_none_when_a_part_is_uncovered():
    assert smallest_cover([0b001, 0b010], 3) is None


def test_smallest_cover_greedy_fallback_states_its_bound():
    rng = np.random.default_rng(3)
    masks = [int(m) for m in rng.integers(1, 2 ** 12, 40)]
    greedy = smallest_cover(masks, 12, exact_limit=10)
    exact = smallest_cover(masks, 12)
    assert not greedy.exact and exact.exact
    assert greedy.lower_bound <= len(exact.chosen) <= len(greedy.chosen)
    assert len(greedy.chosen) <= greedy.ratio_bound * len(exact.chosen)
    full = 0
    for i in greedy.chosen:
        full |= masks[i]
    assert full == 2 ** 12 - 1
