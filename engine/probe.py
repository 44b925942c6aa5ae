"""Existence probes on one part's labelings: is there a labeling inside a hull's box?

The common-design search (engine/solutions.py) grows a hull ``lo, hi (m, 9)`` part by
part (engine.match.hull_add). The labelings ``x`` of a part that keep it a solution box
(hull_add's ``ok``) are exactly the points of an axis-aligned box in the coordinates
scaled by the tolerances (engine.match.scaled: gamma and phi over eps, ln d over
ln(1 + eps_d), theta over eps_theta on a circle of period P = 2 pi / eps_theta): centre
``c`` = the hull's midpoint (the arc's midpoint for theta) and half-width
``w = 2 - span / 2`` per dimension, so 1 <= w <= 2 (span = the hull's extent, <= 2).
Dense parts put thousands of labelings in such a box; the search asks whether one exists
(and for a good one), and lists a box only where it must branch.

A ``PartIndex`` keeps the part's packed box tree (engine/boxtree.py) and asks it through
the compiled queries of engine/_boxq.c, each exact (pruning in the scaled space with a
margin, every answer decided by hull_add's test written in C operation for operation):
``first`` (a fitting row, or the best one by stored Q), ``pair`` (a row of this part and
one of another that complete a hull together: the search's last two parts at once).
``complete`` walks three parts or more at once (engine/_boxdfs.h: the exhaustive search over four
parts or more, pivot included), listing a box's labelings only where it must branch. Large batches
run on every core this process may use (the queries are independent: the answers do not depend on
how many). docs/search.md gives the stages.
"""
from __future__ import annotations

import math

import numpy as np

from gripdesign.engine._boxq import complete as box_complete, find as box_find, pair as box_pair
from gripdesign.engine.boxtree import BoxTree
from gripdesign.engine.executors import usable_cores
from gripdesign.engine.match import D, LIN, THETA, TWO_PI, eps_vector, hull_add, hull_bounds, scaled, wrap

PARALLEL_MIN = 1 << 11  # a batch of queries at least this long is split over the cores


def box_of(lo: np.ndarray, hi: np.ndarray, tol) -> tuple[np.ndarray, np.ndarray]:
    """Scaled centre ``c (m, 9)`` (theta in [0, P)) and half-widths ``w (m, 9)`` of the box of hulls ``lo, hi``."""
    eps = eps_vector(tol)
    c = np.empty_like(lo)
    span = np.empty_like(lo)
    c[:, LIN] = (lo[:, LIN] + hi[:, LIN]) / (2.0 * eps[LIN])
    span[:, LIN] = (hi[:, LIN] - lo[:, LIN]) / eps[LIN]
    ll, lh = np.log(lo[:, D]), np.log(hi[:, D])
    c[:, D] = (ll + lh) / (2.0 * eps[D])
    span[:, D] = (lh - ll) / eps[D]
    arc = wrap(hi[:, THETA] - lo[:, THETA])
    period = TWO_PI / eps[THETA]
    c[:, THETA] = np.mod((lo[:, THETA] + arc / 2.0 + math.pi) / eps[THETA], period)
    c[:, THETA] = np.where(c[:, THETA] >= period, 0.0, c[:, THETA])
    span[:, THETA] = arc / eps[THETA]
    return c, 2.0 - span / 2.0


def _split(run, m: int) -> None:
    """``run(slice)`` over 0..m-1: in one piece, or for a long batch in one contiguous piece per core
    at once (the compiled queries release the GIL and write only their own slice of the output)."""
    cores = usable_cores()
    if m < PARALLEL_MIN or cores < 2:
        run(slice(0, m))
        return
    from concurrent.futures import ThreadPoolExecutor

    cut = np.linspace(0, m, cores + 1).astype(int)
    with ThreadPoolExecutor(cores) as pool:
        list(pool.map(run, [slice(int(a), int(b)) for a, b in zip(cut[:-1], cut[1:])]))


class PartIndex:
    """One part's labelings, indexed for box probes.

    ``features (n, 9)`` (theta in (-pi, pi], as engine.match.normalize_theta leaves it) and ``q (n,)``
    stored Q; rows are numbered 0..n-1 in the given order (ties of Q go to the lower row).
    ``tol`` the solve's tolerances.
    """

    def __init__(self, features: np.ndarray, q: np.ndarray, tol):
        self.features = np.ascontiguousarray(features, dtype=np.float64)
        self.q = np.asarray(q, dtype=np.float64)
        self.tol = tol
        self.n = len(self.q)
        u, box = scaled(self.features, tol, normalized=True)
        self.period = box
        self.tree = BoxTree(u, box, self.q)  # keeps the scaled points, in its own order

    def fits(self, lo: np.ndarray, hi: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """hull_add's ok ``(m,)`` of row ``rows[i]`` joined to hull i (rows < 0: False)."""
        ok = np.zeros(len(rows), dtype=bool)
        have = rows >= 0
        if have.any():
            ok[have] = hull_add(lo[have], hi[have], self.features[rows[have]], self.tol)[2]
        return ok

    def first(self, lo: np.ndarray, hi: np.ndarray, best: bool = False) -> np.ndarray:
        """Exact, compiled (engine._boxq.find): per hull ``lo, hi (m, 9)`` a row that fits it, or -1 when
        none does ``(m,) i8``; ``best``: the fitting row of highest stored Q (ties: the lower row)."""
        out = np.full(len(lo), -1, dtype=np.int64)
        if len(lo) and self.n:
            lo, hi = np.ascontiguousarray(lo, dtype=np.float64), np.ascontiguousarray(hi, dtype=np.float64)
            c, w = box_of(lo, hi, self.tol)
            flat, tol, mode = self.tree.flat(self.features, self.q), hull_bounds(self.tol), int(best)
            _split(lambda s: box_find(flat, tol, lo[s], hi[s], c[s], w[s], mode, out[s]), len(lo))
        return out

    def pair(self, other: "PartIndex", lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact, compiled (engine._boxq.pair): per hull ``lo, hi (m, 9)`` a row a of this part and a row b
        of ``other`` such that the hull grown by a, then by b, fits, or (-1, -1) when no pair does
        ``(m,) i8, (m,) i8``."""
        a, b = np.full(len(lo), -1, dtype=np.int64), np.full(len(lo), -1, dtype=np.int64)
        if len(lo) and self.n and other.n:
            lo, hi = np.ascontiguousarray(lo, dtype=np.float64), np.ascontiguousarray(hi, dtype=np.float64)
            c, w = box_of(lo, hi, self.tol)
            mine, theirs = self.tree.flat(self.features, self.q), other.tree.flat(other.features, other.q)
            tol = hull_bounds(self.tol)
            _split(lambda s: box_pair(mine, theirs, tol, lo[s], hi[s], c[s], w[s], a[s], b[s]), len(lo))
        return a, b


def complete(indexes: list[PartIndex], lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, int]:
    """Exact, compiled (engine._boxq.complete, engine/_boxdfs.h): per hull ``lo, hi (m, 9)`` one row of each
    part of ``indexes`` (three or more, in the search's order) such that the hull grown by all of them fits,
    ``(m, k) i8`` (column j: the row of indexes[j]), or -1 throughout where no such rows exist; and the
    most rows the walk listed for one branch."""
    out = np.full((len(lo), len(indexes)), -1, dtype=np.int64)
    most = [0]
    if len(lo) and all(p.n for p in indexes):
        lo, hi = np.ascontiguousarray(lo, dtype=np.float64), np.ascontiguousarray(hi, dtype=np.float64)
        trees = tuple(p.tree.flat(p.features, p.q) for p in indexes)
        tol, eps = hull_bounds(indexes[0].tol), eps_vector(indexes[0].tol)

        def run(s):
            most.append(box_complete(trees, tol, eps, lo[s], hi[s], out[s]))

        _split(run, len(lo))
    return out, max(most)
