"""Existence probes on one part's labelings: is there a labeling inside a hull's box?

The common-design search (engine/solutions.py) grows a hull ``lo, hi (m, 9)`` part by
part (engine.match.hull_add). The labelings ``x`` of a part that keep it a solution box
(hull_add's ``ok``) are exactly the points of an axis-aligned box in the coordinates
scaled by the tolerances (engine.match.scaled: gamma and phi over eps, ln d over
ln(1 + eps_d), theta over eps_theta on a circle of period P = 2 pi / eps_theta): centre
``c`` = the hull's midpoint (the arc's midpoint for theta) and half-width
``w = 2 - span / 2`` per dimension, so 1 <= w <= 2 (span = the hull's extent, <= 2).
Dense parts put thousands of labelings in such a box; the search asks whether one exists
(and for a good one), never for the list.

A ``PartIndex`` answers in two tiers, each exact where it decides:
1. Cells (sufficient, vectorised): three grids of the scaled space, of cell width W = 2,
   W = 2 shifted by half a cell, and W = 1 (theta: P split into ceil(P / W) equal cells,
   so no wider than W), asked in that order. When the cell holding ``c`` lies inside the
   box (always so for W = 1, since w >= 1; for W = 2 only when ``c`` sits well inside its
   cell), every labeling of that cell is inside the box; the cell's best one (highest
   stored Q, then lowest row) is the candidate. Cells are found by a 64-bit hash of the nine cell
   numbers; every candidate is checked with hull_add, so a hash collision can only cost a
   candidate, never admit a wrong one. A grid is built when a batch of probes is large
   enough to pay for it (BUILD_RATIO); a part whose first
   grid answers under 1 % of its first CELLS_TRIAL probes (labelings on a thin manifold,
   such as a sphere's, leave the centre cells empty) asks only the tree from then on.
2. A packed bounding-box tree (engine/boxtree.py): exact; it stops at the first node
   inside the box (existence), or lists a box's labelings. A point's box (the pairwise
   reduction's) is a Chebyshev ball of radius 2; large batches of those go to scipy's
   cKDTree, whose nearest-neighbour query with that distance bound rejects an empty box
   in compiled code (on every core: the answers do not depend on how many); the nearest
   labeling, checked exactly, answers it, and a nearest one within the bound that does
   not fit (a boundary case) goes to the box tree.
``find`` answers existence with a row (tier 1's when it has one); ``estimate`` bounds a
box's labelings and ``members`` lists them (by box, in descending Q) with the tree, for the
few states the search must branch on.
"""
from __future__ import annotations

import math

import numpy as np

from gripdesign.engine.boxtree import BoxTree, morton
from gripdesign.engine.match import D, LIN, THETA, TWO_PI, eps_vector, hull_add, scaled, wrap

GRIDS = ((2.0, 0.0), (2.0, 0.5), (1.0, 0.0))  # (cell width W in tolerances, offset in cells)
MARGIN = 1e-6  # tolerances: a cell counts as inside the box only this far within it (far above rounding)
KD_RATIO = 20  # point boxes go to a cKDTree, built when at least 1/20 as many come as the part has labelings
BUILD_RATIO = 20  # a grid is built for a batch of at least 1/20 as many probes as the part has labelings
CELLS_TRIAL = 1000  # tier 1 is dropped for a part once its first grid answered under 1 % of this many probes
_MIX = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9, 0xD6E8FEB86659FD93,
                 0xFF51AFD7ED558CCD, 0xC4CEB9FE1A85EC53, 0x94D049BB133111EB, 0xBF58476D1CE4E5B9,
                 0x2545F4914F6CDD1D], dtype=np.uint64)  # odd multipliers of the cell hash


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
        self._widths = [self._cell_widths(w) for w, _ in GRIDS]
        self._cells: list = [None] * len(GRIDS)  # built on first use
        self._by_q = None
        self._asked = self._answered = 0  # tier 1's record on its first grid
        self._cells_useful = True
        self._kd = None
        self.tree = BoxTree(u, box, self.q)  # keeps the scaled points, in its own order

    def _grid(self, g: int):
        """(sorted cell keys, best row of each cell) of grid ``g`` (built on first use)."""
        if self._cells[g] is None:
            if self._by_q is None:
                self._by_q = np.argsort(-self.q, kind="stable")  # descending Q, ties the lower row
            by_q, t = self._by_q, self.tree
            keys = np.empty(self.n, dtype=np.uint64)
            keys[t.perm] = self._keys(t.leaf_u.reshape(-1, 9)[:self.n], self._widths[g], GRIDS[g][1])
            keys = keys[by_q]
            order = np.argsort(keys, kind="stable")
            ks = keys[order]
            first = np.flatnonzero(np.concatenate([[True], ks[1:] != ks[:-1]])) if self.n else np.zeros(0, np.int64)
            self._cells[g] = (ks[first], by_q[order[first]])
        return self._cells[g]

    def _cell_widths(self, w: float) -> np.ndarray:
        out = np.full(9, w)
        per = self.period[THETA]
        out[THETA] = per / np.ceil(per / w)
        return out

    def _keys(self, u: np.ndarray, width: np.ndarray, off: float) -> np.ndarray:
        """64-bit hashes ``(n,) u8`` of the cells (of ``width``, shifted by ``off`` cells) holding ``u``."""
        cell = np.floor(u / width + off)
        nt = np.round(self.period[THETA] / width[THETA])
        cell[:, THETA] = np.mod(cell[:, THETA], nt)
        cell = cell.astype(np.int64).view(np.uint64)
        h = np.zeros(len(u), dtype=np.uint64)
        with np.errstate(over="ignore"):
            for k in range(cell.shape[1]):
                h ^= cell[:, k]
                h *= _MIX[k]
        return h

    def fits(self, lo: np.ndarray, hi: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """hull_add's ok ``(m,)`` of row ``rows[i]`` joined to hull i (rows < 0: False)."""
        ok = np.zeros(len(rows), dtype=bool)
        have = rows >= 0
        if have.any():
            ok[have] = hull_add(lo[have], hi[have], self.features[rows[have]], self.tol)[2]
        return ok

    def cell_candidates(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Tier 1: per hull, the best row (highest Q) of the first grid whose cell at the centre lies
        inside the box and holds a row that fits, else -1 ``(m,)``."""
        c, w = box_of(lo, hi, self.tol)
        out = np.full(len(lo), -1, dtype=np.int64)
        todo = np.arange(len(lo))
        for g, ((_, off), width) in enumerate(zip(GRIDS, self._widths)):
            if self.n == 0 or len(todo) == 0 or not self._cells_useful:
                break
            if self._cells[g] is None and len(todo) * BUILD_RATIO < self.n:
                break  # too few probes to pay for building this grid: the tree answers them
            keys, rows = self._grid(g)
            ct, wt = c[todo], w[todo]
            start = (np.floor(ct / width + off) - off) * width
            inside = np.all((start >= ct - wt + MARGIN) & (start + width <= ct + wt - MARGIN), axis=1)
            at = todo[inside]
            k = self._keys(ct[inside], width, off)
            pos = np.minimum(np.searchsorted(keys, k), len(keys) - 1)
            cand = np.where(keys[pos] == k, rows[pos], -1)
            ok = self.fits(lo[at], hi[at], cand)
            out[at[ok]] = cand[ok]
            if g == 0:
                self._asked += len(todo)
                self._answered += int(ok.sum())
                if self._asked >= CELLS_TRIAL and self._answered * 100 < self._asked:
                    self._cells_useful = False  # data on a thin manifold: centre cells stay empty
            todo = todo[out[todo] < 0]
        return out

    def find(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Exact: per hull a row that fits it (tier 1's when it has one), or -1 when none does ``(m,)``."""
        out = self.cell_candidates(lo, hi)
        todo = np.flatnonzero(out < 0)
        if len(todo) == 0 or self.n == 0:
            return out
        c, w = box_of(lo[todo], hi[todo], self.tol)
        near = np.argsort(morton(c, self.period), kind="stable")  # nearby boxes in turn: the trees stay in cache
        todo, c, w = todo[near], c[near], w[near]
        lt, ht = lo[todo], hi[todo]
        cube = np.all(w >= 2.0, axis=1)  # a point's box: the Chebyshev ball of radius 2 about it
        if cube.any() and (self._kd is not None or cube.sum() * KD_RATIO >= self.n):
            got = self._kd_find(lt[cube], ht[cube], c[cube])
            out[todo[cube]] = got
            ask = ~cube
            ask[np.flatnonzero(cube)[got == -2]] = True  # a boundary case: the box tree decides
            lt, ht, c, w, todo = lt[ask], ht[ask], c[ask], w[ask], todo[ask]
        out[todo] = self.tree.query(c, w, lambda qi, rows: self.fits(lt[qi], ht[qi], rows))
        return out

    def expect_points(self, count: int) -> None:
        """``count`` point boxes are coming (the reduction): build the cKDTree for them if they pay for it."""
        if self._kd is None and self.n and count * KD_RATIO >= self.n:
            from scipy.spatial import cKDTree

            self._kd = cKDTree(self.tree.leaf_u.reshape(-1, 9)[:self.n], boxsize=self.period)

    def drop_kd(self) -> None:
        """Free the cKDTree of point boxes (built again if asked again)."""
        self._kd = None

    def _kd_find(self, lo, hi, c) -> np.ndarray:
        """Point boxes by nearest neighbour (Chebyshev, periodic theta; a cKDTree built on first use): a
        row that fits, -1 when none is within radius 2 + MARGIN (so none fits), -2 when the nearest
        one does not fit though it lies that close (left to the box tree)."""
        self.expect_points(len(c))
        dist, near = self._kd.query(c, k=1, p=np.inf, distance_upper_bound=2.0 + MARGIN, workers=-1)
        some = np.isfinite(dist)
        rows = np.where(some, self.tree.perm[np.minimum(near, self.n - 1)], -1)
        ok = self.fits(lo, hi, rows)
        return np.where(ok, rows, np.where(some, -2, -1))

    def estimate(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """An upper bound ``(m,)`` on the rows fitting each hull (BoxTree.estimate), for choosing
        which part to list."""
        c, w = box_of(lo, hi, self.tol)
        return self.tree.estimate(c, w)

    def members(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every (hull, row) with the row fitting the hull ``(k,), (k,)``, by hull, then descending Q
        (ties: lower row): every labeling of each box, for the states the search must branch on."""
        if self.n == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        c, w = box_of(lo, hi, self.tol)
        qi, rows = self.tree.query(c, w, lambda i, r: self.fits(lo[i], hi[i], r), mode="pairs")
        ok = self.fits(lo[qi], hi[qi], rows)
        qi, rows = qi[ok], rows[ok]
        order = np.lexsort((rows, -self.q[rows], qi))
        return qi[order], rows[order]
