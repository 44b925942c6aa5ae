"""engine/boxtree.py and engine/probe.py against brute force: every answer about a box is the one
a scan of every point (every labeling with engine.match.hull_add) gives.

Random data with periodic dimensions (theta) and boxes across the seam, dense blobs and sparse
clouds, points exactly on a box's boundary (dyadic tolerances), duplicates, empty parts; hulls
of one to several labelings; the compiled queries (first, best, pair) against scans of every row
and every pair, and against the tree's numpy walk; long batches split over the cores.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gripdesign.engine.boxtree import BoxTree
from gripdesign.engine.match import hull_add, normalize_theta
from gripdesign.engine.probe import PARALLEL_MIN, PartIndex, box_of, complete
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
    for i in range(m):
        d = np.abs(u - c[i])
        d[:, 6:] = np.minimum(d[:, 6:], 10.0 - d[:, 6:])
        truth = np.flatnonzero(np.all(d <= w[i], axis=1))
        got = np.sort(rows[qi == i])
        assert got[check(np.full(len(got), i), got)].tolist() == truth.tolist()
        assert (first[i] >= 0) == (len(truth) > 0) and (first[i] < 0 or first[i] in truth)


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


def scan(ix: PartIndex, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The slow twin: hull_add's ok ``(n,)`` of every row of ``ix`` on hull ``lo, hi (1, 9)``."""
    n = ix.n
    return hull_add(np.repeat(lo, n, 0), np.repeat(hi, n, 0), ix.features, TOL)[2] if n else np.zeros(0, bool)


@pytest.mark.parametrize("n, spread, thin, m", [(2000, 1.5, False, 400), (2000, 8.0, False, 400),
                                                (3000, 6.0, True, 500), (500, 3.0, False, 10), (0, 1.0, False, 5),
                                                (1, 1.0, False, 20), (33, 0.5, False, 50)])
@pytest.mark.parametrize("size", [1, 2, 4])
def test_part_index_first_and_best_match_a_scan(n, spread, thin, m, size):
    """The compiled find (first and best) and the tree's numpy walk against a scan of every row."""
    rng = np.random.default_rng(n + size)
    f, q = labelings(rng, n, spread, thin)
    ix = PartIndex(f, q, TOL)
    lo, hi = hulls(rng, f if n else labelings(rng, 10, 1.0)[0], m, size)
    first, best = ix.first(lo, hi), ix.first(lo, hi, best=True)
    walk = ix.tree.query(*box_of(lo, hi, TOL), lambda qi, rows: ix.fits(lo[qi], hi[qi], rows))  # numpy twin
    for i in range(len(lo)):
        ok = scan(ix, lo[i:i + 1], hi[i:i + 1])
        truth = np.flatnonzero(ok)
        assert (first[i] >= 0) == (best[i] >= 0) == (walk[i] >= 0) == (len(truth) > 0), i
        if len(truth):
            assert ok[first[i]] and ok[best[i]]
            assert best[i] == min(truth, key=lambda r: (-q[r], r))  # the highest Q, then the lowest row


@settings(max_examples=30, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 31 - 1), n=st.sampled_from([0, 1, 40, 400]), k=st.sampled_from([1, 40, 300]),
       spread=st.sampled_from([0.7, 2.0, 5.0]), size=st.sampled_from([1, 2, 3]))
def test_pair_matches_all_pairs(seed, n, k, spread, size):
    """PartIndex.pair against every (a, b): a fits the hull, b fits the hull grown by a (hull_add, in that
    order); random clouds, duplicates, theta across the seam, dyadic values on the boundaries."""
    rng = np.random.default_rng(seed)
    fa, qa = labelings(rng, n, spread)
    fb, qb = labelings(rng, k, spread)
    if n and k:
        fb[: k // 4] = fa[rng.integers(0, n, k // 4)]  # shared labelings
    a_ix, b_ix = PartIndex(fa, qa, TOL), PartIndex(fb, qb, TOL)
    lo, hi = hulls(rng, np.concatenate([fa, fb]) if n + k else labelings(rng, 10, 1.0)[0], 25, size)
    ra, rb = a_ix.pair(b_ix, lo, hi)
    for i in range(len(lo)):
        fit_a = np.flatnonzero(scan(a_ix, lo[i:i + 1], hi[i:i + 1]))
        exists = False
        for a in fit_a:
            lo2, hi2, _ = hull_add(lo[i:i + 1], hi[i:i + 1], fa[a:a + 1], TOL)
            if scan(b_ix, lo2, hi2).any():
                exists = True
                break
        assert (ra[i] >= 0) == (rb[i] >= 0) == exists, i
        if exists:
            lo2, hi2, ok1 = hull_add(lo[i:i + 1], hi[i:i + 1], fa[ra[i]:ra[i] + 1], TOL)
            assert ok1[0] and hull_add(lo2, hi2, fb[rb[i]:rb[i] + 1], TOL)[2][0]


def test_a_long_batch_on_two_cores_answers_as_one():
    """Batches past PARALLEL_MIN run one piece per core: the answers are those of one piece at a time."""
    rng = np.random.default_rng(5)
    f, q = labelings(rng, 3000, 4.0)
    ix = PartIndex(f, q, TOL)
    lo, hi = hulls(rng, f, 3 * PARALLEL_MIN, 2)
    assert len(lo) >= PARALLEL_MIN
    whole = ix.first(lo, hi, best=True)
    pieces = np.concatenate([ix.first(lo[i:i + 500], hi[i:i + 500], best=True) for i in range(0, len(lo), 500)])
    assert (whole == pieces).all() and (whole >= 0).any() and (whole < 0).any()
    pa, pb = ix.pair(ix, lo, hi)
    qa = np.concatenate([ix.pair(ix, lo[i:i + 500], hi[i:i + 500])[0] for i in range(0, len(lo), 500)])
    assert (pa == qa).all()


def test_thin_manifold_stays_exact():
    """Labelings on a curve (a sphere's are on a thin manifold): answers as a scan, on a large part."""
    rng = np.random.default_rng(9)
    f, q = labelings(rng, 40_000, 20.0, thin=True)
    ix = PartIndex(f, q, TOL)
    lo, hi = hulls(rng, f, 3000, 2)
    found = ix.first(lo, hi, best=True)
    truth = np.array([scan(ix, lo[i:i + 1], hi[i:i + 1]).any() for i in range(0, len(lo), 10)])
    assert ((found[::10] >= 0) == truth).all() and truth.any() and not truth.all()


def _walk_all(parts: list, lo: np.ndarray, hi: np.ndarray) -> bool:
    """The slow twin of complete: every row of each part in turn that keeps the hull a solution box."""
    if not parts:
        return True
    ix = parts[0]
    for r in np.flatnonzero(scan(ix, lo, hi)):
        lo2, hi2, _ = hull_add(lo, hi, ix.features[r:r + 1], TOL)
        if _walk_all(parts[1:], lo2, hi2):
            return True
    return False


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 31 - 1), k=st.sampled_from([3, 4, 5]), n=st.sampled_from([0, 1, 12, 30]),
       spread=st.sampled_from([0.7, 1.5, 3.0]), size=st.sampled_from([1, 2]))
def test_complete_matches_a_walk_over_every_row(seed, k, n, spread, size):
    """probe.complete (the compiled walk over three parts or more) against trying every row of every part:
    the same existence per hull, and rows that complete the hull (hull_add, in the parts' order); random
    clouds with shared labelings, theta across the seam, dyadic values on the boundaries, empty parts."""
    rng = np.random.default_rng(seed)
    clouds = [labelings(rng, n if j else max(n, 1), spread) for j in range(k)]
    for j in range(1, k):  # shared labelings: solutions exist
        f = clouds[j][0]
        f[: len(f) // 3] = clouds[0][0][rng.integers(0, len(clouds[0][0]), len(f) // 3)]
    parts = [PartIndex(f, q, TOL) for f, q in clouds]
    lo, hi = hulls(rng, clouds[0][0], 12, size)
    rows, most = complete(parts, lo, hi)
    assert rows.shape == (len(lo), k) and most >= 0
    for i in range(len(lo)):
        exists = _walk_all(parts, lo[i:i + 1], hi[i:i + 1])
        assert bool((rows[i] >= 0).all()) == exists and ((rows[i] >= 0).all() or (rows[i] < 0).all()), i
        if exists:
            a, b = lo[i:i + 1], hi[i:i + 1]
            for ix, r in zip(parts, rows[i]):
                a, b, ok = hull_add(a, b, ix.features[r:r + 1], TOL)
                assert ok[0], i


def test_complete_on_two_cores_answers_as_one():
    """A batch past PARALLEL_MIN split over the cores: complete's rows are those of small pieces."""
    rng = np.random.default_rng(11)
    clouds = [labelings(rng, 400, 2.5) for _ in range(3)]
    parts = [PartIndex(f, q, TOL) for f, q in clouds]
    lo, hi = hulls(rng, clouds[0][0], 2 * PARALLEL_MIN + 7, 1)
    whole, _ = complete(parts, lo, hi)
    pieces = np.concatenate([complete(parts, lo[i:i + 700], hi[i:i + 700])[0] for i in range(0, len(lo), 700)])
    assert (whole == pieces).all() and (whole[:, 0] >= 0).any() and (whole[:, 0] < 0).any()
