"""engine/boxtree.py and engine/probe.py against brute force: every answer about a box is the one
a scan of every point (every labeling with engine.match.hull_add) gives.

Random data with periodic dimensions (theta) and boxes across the seam, dense blobs and sparse
clouds, points exactly on a box's boundary (dyadic tolerances), duplicates, empty parts; hulls
of one to several labelings; batches large enough to build the cells and the cKDTree, and
small ones that take the tree only; a thin-manifold part whose cells are dropped.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gripdesign.engine.boxtree import BoxTree
from gripdesign.engine.match import hull_add, normalize_theta
from gripdesign.engine.probe import PartIndex
from gripdesign.store.settings import Tolerances

PER = np.array([0, 0, 0, 0, 0, 0, 10.0, 10.0, 10.0])
TOL = Tolerances(eps_d=0.04, eps_gamma=2.0 ** -4, eps_phi=2.0 ** -2, eps_theta=2.0 ** -2)
EPS = np.array([TOL.eps_gamma] * 2 + [math.log1p(TOL.eps_d)] + [TOL.eps_phi] * 3 + [TOL.eps_theta] * 3)


def _inbox(u, c, w):
    def check(qi, rows):
        d = np.abs(u[rows] - c[qi])
        d[:, 6:] = np.minimum(d[:, 6:], 10.0 - d[:, 6:])
        return np.all(d <= w[qi], axis=1)
    return check


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 31 - 1), n=st.sampled_from([0, 1, 31, 33, 700, 3000]), dense=st.booleans())
def test_box_tree_answers_as_a_scan(seed, n, dense):
    rng = np.random.default_rng(seed)
    u = rng.normal(0.0, 0.6 if dense else 4.0, (n, 9))
    u[:, 2] *= 20.0  # a wide dimension
    u[:, 6:] = np.mod(u[:, 6:], 10.0)
    if n > 10:
        u[: n // 10] = u[n // 10: 2 * (n // 10)]  # duplicates
    q = np.round(rng.uniform(0.1, 0.6, n), 1)
    tree = BoxTree(u, PER, q)
    m = 120
    c = (u[rng.integers(0, n, m)] if n else np.zeros((m, 9))) + rng.normal(0.0, 1.5, (m, 9))
    c[:, 6:] = np.mod(c[:, 6:], 10.0)
    w = rng.uniform(0.5, 3.0, (m, 9))
    if n:
        c[:10] = u[:10]  # boxes with points exactly on their boundary: c +- w lands on a point
        c[:10, 0] = u[:10, 0] - w[:10, 0]
    check = _inbox(u, c, w)
    first = tree.query(c, w, check)
    qi, rows = tree.query(c, w, check, mode="pairs")
    est = tree.estimate(c, w)
    for i in range(m):
        d = np.abs(u - c[i])
        d[:, 6:] = np.minimum(d[:, 6:], 10.0 - d[:, 6:])
        truth = np.flatnonzero(np.all(d <= w[i], axis=1))
        got = np.sort(rows[qi == i])
        assert got[check(np.full(len(got), i), got)].tolist() == truth.tolist()
        assert (first[i] >= 0) == (len(truth) > 0) and (first[i] < 0 or first[i] in truth)
        assert est[i] >= len(truth)


def labelings(rng, n: int, spread: float, thin: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """n feature vectors around a base (theta across the seam), stored Q with ties; thin: on a curve."""
    base = np.array([1.0, 0.75, 40.0, 1.5, 1.5, 1.5, 3.0, -0.5, 0.1])
    if thin:
        t = rng.uniform(-spread, spread, (n, 1))
        off = t * np.linspace(0.3, 1.0, 9) * EPS
    else:
        off = rng.uniform(-spread, spread, (n, 9)) * EPS
    f = base + off
    f[:, 2] = base[2] * np.exp(off[:, 2])
    f[:, 6:] = np.mod(f[:, 6:] + math.pi, 2 * math.pi) - math.pi
    f = normalize_theta(f)
    f[: n // 20, 0] = np.round(f[: n // 20, 0] * 16) / 16  # dyadic values: boundaries hit exactly
    return f, np.round(rng.uniform(0.1, 0.6, n), 2)


def _wrap(f: np.ndarray) -> np.ndarray:
    out = f.copy()
    out[:, 6:] = np.mod(out[:, 6:] + math.pi, 2 * math.pi) - math.pi
    return normalize_theta(out)


def hulls(rng, f: np.ndarray, m: int, size: int):
    """m hulls of ``size`` labelings near the part's own (the ones that do not fit are dropped)."""
    pick = f[rng.integers(0, len(f), m)] + rng.normal(0.0, 1.0, (m, 9)) * EPS
    pick[:, 2] = np.abs(pick[:, 2])
    pick = _wrap(pick)
    lo = hi = pick
    ok = np.ones(m, bool)
    for _ in range(size - 1):
        x = pick + rng.uniform(-1.8, 1.8, (m, 9)) * EPS
        x[:, 2] = pick[:, 2] * np.exp(rng.uniform(-1.8, 1.8, m) * EPS[2])
        lo, hi, good = hull_add(lo, hi, _wrap(x), TOL)
        ok &= good
    return lo[ok], hi[ok]


@pytest.mark.parametrize("n, spread, thin, m", [(2000, 1.5, False, 400), (2000, 8.0, False, 400),
                                                (3000, 6.0, True, 500), (500, 3.0, False, 10), (0, 1.0, False, 5)])
@pytest.mark.parametrize("size", [1, 2, 4])
def test_part_index_find_and_members_match_a_scan(n, spread, thin, m, size):
    rng = np.random.default_rng(n + size)
    f, q = labelings(rng, n, spread, thin)
    ix = PartIndex(f, q, TOL)
    lo, hi = hulls(rng, f if n else labelings(rng, 10, 1.0)[0], m, size)
    found = ix.find(lo, hi)
    qi, rows = ix.members(lo, hi)
    for i in range(len(lo)):
        ok = hull_add(np.repeat(lo[i:i + 1], n, 0), np.repeat(hi[i:i + 1], n, 0), f, TOL)[2]
        truth = np.flatnonzero(ok)
        assert (found[i] >= 0) == (len(truth) > 0), i
        if found[i] >= 0:
            assert ok[found[i]]
        mine = rows[qi == i]
        assert sorted(mine.tolist()) == truth.tolist()
        assert mine.tolist() == sorted(truth.tolist(), key=lambda r: (-q[r], r))  # descending Q, then row
        assert ix.estimate(lo[i:i + 1], hi[i:i + 1])[0] >= len(truth)


def test_thin_manifold_drops_the_cells_and_stays_exact():
    """Labelings on a curve leave the centre cells empty: after its trial the part asks the tree only."""
    rng = np.random.default_rng(9)
    f, q = labelings(rng, 40_000, 20.0, thin=True)
    ix = PartIndex(f, q, TOL)
    lo, hi = hulls(rng, f, 3000, 2)
    found = ix.find(lo, hi)
    assert not ix._cells_useful
    truth = np.array([hull_add(np.repeat(lo[i:i + 1], len(f), 0), np.repeat(hi[i:i + 1], len(f), 0), f, TOL)[2].any()
                      for i in range(0, len(lo), 10)])
    assert ((found[::10] >= 0) == truth).all() and truth.any() and not truth.all()


def test_point_boxes_by_the_cKDTree_agree_with_the_box_tree():
    """A large batch of point boxes (the reduction's) takes the cKDTree path; a small one the box tree."""
    rng = np.random.default_rng(3)
    f, q = labelings(rng, 4000, 4.0)
    pts = np.concatenate([labelings(rng, 1500, 4.0)[0], labelings(rng, 1500, 12.0)[0]])
    big = PartIndex(f, q, TOL).find(pts, pts)  # 3000 * 20 >= 4000: the cKDTree
    small = np.concatenate([PartIndex(f, q, TOL).find(pts[i:i + 100], pts[i:i + 100]) for i in range(0, 3000, 100)])
    assert ((big >= 0) == (small >= 0)).all() and (big >= 0).any() and (big < 0).any()
    ok = hull_add(pts[big >= 0], pts[big >= 0], f[big[big >= 0]], TOL)[2]
    assert ok.all()
