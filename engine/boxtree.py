"""A packed bounding-box tree over one part's scaled labelings, for exact box queries.

Points ``u (n, 9)`` are labelings in the coordinates of engine.match.scaled (theta on a
circle of period ``period[k]``); a query is a box, centre ``c (m, 9)`` and half-widths
``w (m, 9)`` (engine/probe.py). Build (a packed R-tree, Kamel & Faloutsos 1993, "On
packing R-trees", with a Morton order in place of their Hilbert order): the points
sorted by the Morton code of their cell on one cubic grid of the scaled space,
runs of LEAF consecutive points are the leaves, and each level above pairs the nodes
of the level below; every node keeps the bounding box of its points and its best row
(highest stored Q, ties the lower row).

A query walks the levels from the root with a frontier of (query, node) pairs: a node
disjoint from the box is dropped; a node inside the box holds only labelings inside it
(its best row is the answer, checked by the caller's exact test); a leaf that meets the
box has its points tested one by one. Boxes wrap around the periodic dimensions (the node
is compared with the box shifted by -P, 0 and +P). Mode ``first`` stops a query at its
first answer (existence), ``pairs`` lists a box's points as (box, row) pairs (this numpy walk is
the tests' twin of the compiled queries, engine/_boxq.c). A frontier larger than
BUDGET pairs is split, so memory stays bounded whatever the data.
"""
from __future__ import annotations

import numpy as np

LEAF = 32  # points per leaf
BUDGET = 1 << 17  # (query, node) pairs handled at a time
MARGIN = 1e-6  # in tolerances: a node counts as inside only that far within the box, as meeting it that far out


def morton(u: np.ndarray, period: np.ndarray) -> np.ndarray:
    """Morton codes ``(n,) u8`` of points ``u (n, d)`` on one cubic grid of the scaled space.

    Every dimension is cut into cells of the same size (the finest that keeps the code
    within 63 bits), so a dimension of wide range gets more bits, and they come first: a
    run of consecutive codes is then a near-cube, whichever dimension is wide. The bits
    are placed a byte at a time through lookup tables.
    """
    n, dims = u.shape
    if n == 0:
        return np.zeros(0, dtype=np.uint64)
    lo = np.where(period > 0, 0.0, u.min(axis=0))
    span = np.maximum(np.where(period > 0, period, u.max(axis=0) - lo), 1e-12)
    cell = span.max()
    while np.sum(np.ceil(np.log2(np.maximum(span / (cell / 2), 1.0)))) <= 63:
        cell /= 2  # halve while the finer grid still fits in 63 bits
    bits = np.ceil(np.log2(np.maximum(span / cell, 1.0))).astype(int)
    pos = {}  # (dim, bit) -> place in the code, most significant level first
    at = int(bits.sum())
    for level in range(int(bits.max()) - 1, -1, -1):
        for k in np.flatnonzero(bits > level):
            at -= 1
            pos[(int(k), level)] = at
    q = np.clip(((u - lo) / cell).astype(np.int64), 0, (1 << bits) - 1)
    code = np.zeros(n, dtype=np.uint64)
    v = np.arange(256, dtype=np.uint64)
    for k in range(dims):
        for byte in range(-(-int(bits[k]) // 8)):
            table = np.zeros(256, dtype=np.uint64)
            for i in range(8):
                b = 8 * byte + i
                if b < bits[k]:
                    table |= ((v >> np.uint64(i)) & np.uint64(1)) << np.uint64(pos[(k, b)])
            code |= table[(q[:, k] >> (8 * byte)) & 255]
    return code


class BoxTree:
    """The tree of points ``u (n, 9)`` (periods ``period (9,)``) with stored Q ``q (n,)``."""

    def __init__(self, u: np.ndarray, period: np.ndarray, q: np.ndarray):
        self.n = len(u)
        self.period = np.asarray(period, dtype=np.float64)
        self.perm = np.argsort(morton(u, self.period), kind="stable")
        if self.n == 0:
            u, q = np.zeros((1, u.shape[1])), np.zeros(1)  # one empty leaf (never queried)
        nl = max(1, -(-self.n // LEAF))
        pad = nl * LEAF - self.n
        fill = self.perm[-1:].repeat(pad) if self.n else np.zeros(pad, np.int64)  # padding repeats a point
        pts = u[np.concatenate([self.perm, fill])].reshape(nl, LEAF, -1)
        rows = np.concatenate([self.perm, np.full(pad, self.n)]).reshape(nl, LEAF)
        qq = np.concatenate([q[self.perm], np.full(pad, -np.inf)]).reshape(nl, LEAF)
        top = qq.max(axis=1)
        best = np.where(qq == top[:, None], rows, self.n).min(axis=1)
        level = (pts.min(axis=1), pts.max(axis=1), top, best)
        self.leaf_rows = rows
        self.leaf_u = pts  # (leaves, LEAF, 9); padding (rows == n) repeats the last point
        spread = level[1].max(axis=0) - level[0].min(axis=0)
        self._dims = np.argsort(-np.minimum(spread, np.where(self.period > 0, self.period, np.inf)))  # widest first
        self.levels = [level]
        while len(level[0]) > 1:
            level = _parents(*level)
            self.levels.append(level)
        self._flat = None

    def flat(self, features: np.ndarray, q: np.ndarray) -> tuple:
        """The tree as engine._boxq takes it: node boxes ``(N, 9)`` low and high, best Q ``(N,)`` and
        best row ``(N,) i8`` of every level (leaves first), level offsets ``(L + 1,) i8``, the leaves'
        scaled points ``(leaves * LEAF, 9)`` and rows ``(leaves * LEAF,) i8`` (n: padding), with the
        part's ``features (n, 9)`` and ``q (n,)`` by row (for the exact test) and the periods ``(9,)``."""
        if self._flat is None:
            lv = self.levels
            cat = [np.ascontiguousarray(np.concatenate([v[i] for v in lv])) for i in range(4)]
            off = np.concatenate([[0], np.cumsum([len(v[0]) for v in lv])]).astype(np.int64)
            self._flat = (cat[0], cat[1], cat[2], cat[3].astype(np.int64), off,
                          np.ascontiguousarray(self.leaf_u.reshape(-1, self.leaf_u.shape[-1])),
                          np.ascontiguousarray(self.leaf_rows.ravel(), dtype=np.int64),
                          np.ascontiguousarray(features, dtype=np.float64), np.ascontiguousarray(q, dtype=np.float64),
                          np.ascontiguousarray(self.period))
            for rows in (self._flat[3], self._flat[6]):  # the compiled queries index with these unchecked
                if len(rows) and (rows.min() < 0 or rows.max() > self.n):
                    raise ValueError("box tree rows out of range")
            if len(self._flat[7]) != self.n or len(self._flat[8]) != self.n:
                raise ValueError("features and q must have the tree's rows")
        return self._flat

    def _relation(self, lo_n, hi_n, cl, ch):
        """(meets, inside) ``(f,)`` of nodes ``lo_n, hi_n (f, 9)`` and boxes ``cl, ch (f, 9)``."""
        per = self.period
        lin = per == 0
        meets = np.all((lo_n[:, lin] <= ch[:, lin] + MARGIN) & (hi_n[:, lin] >= cl[:, lin] - MARGIN), axis=1)
        inside = np.all((lo_n[:, lin] >= cl[:, lin] + MARGIN) & (hi_n[:, lin] <= ch[:, lin] - MARGIN), axis=1)
        if (~lin).any():
            p = per[~lin]
            shift = np.stack([np.zeros_like(p), -p, p])[:, None, :]  # (3, 1, k)
            a, b = cl[:, ~lin][None] + shift, ch[:, ~lin][None] + shift
            ln, hn = lo_n[:, ~lin][None], hi_n[:, ~lin][None]
            meets &= np.all(np.any((ln <= b + MARGIN) & (hn >= a - MARGIN), axis=0), axis=1)
            inside &= np.all(np.any((ln >= a + MARGIN) & (hn <= b - MARGIN), axis=0), axis=1)
        return meets, inside

    def _points(self, c, w, qi, nd):
        """Per (query, leaf) pair, for each of the leaf's LEAF points: (surely inside, maybe inside)
        ``(f, LEAF)``: inside the box by MARGIN, or not outside it by MARGIN (padding: neither).
        Dimension by dimension, each on the points still maybe inside (most fail the first)."""
        f = len(qi)
        pair = np.repeat(np.arange(f), LEAF)
        pt = (nd[:, None] * LEAF + np.arange(LEAF)).ravel()
        real = self.leaf_rows.ravel()[pt] < self.n
        pair, pt = pair[real], pt[real]
        flat = self.leaf_u.reshape(-1, self.leaf_u.shape[-1])
        sure = np.ones(len(pt), dtype=bool)
        for k in self._dims:
            d = np.abs(flat[pt, k] - c[qi[pair], k])
            if self.period[k] > 0:
                d = np.minimum(d, self.period[k] - d)
            ww = w[qi[pair], k]
            keep = d <= ww + MARGIN
            sure = sure[keep] & (d[keep] <= ww[keep] - MARGIN)
            pair, pt = pair[keep], pt[keep]
            if len(pt) == 0:
                break
        out_sure = np.zeros((f, LEAF), dtype=bool)
        out_maybe = np.zeros((f, LEAF), dtype=bool)
        out_maybe[pair, pt % LEAF] = True
        out_sure[pair, pt % LEAF] = sure
        return out_sure, out_maybe

    def query(self, c: np.ndarray, w: np.ndarray, check, mode: str = "first"):
        """Rows inside the boxes ``c +- w (m, 9)``, decided by ``check(qi, rows) -> ok`` (the exact test).

        ``mode`` "first": ``(m,) i8`` one row per box (a contained node's best row, or a fitting
        leaf row) or -1 when it holds none; "pairs": ``(qi, rows)`` of every row inside each box
        (a contained node's rows unchecked: inside by MARGIN).
        """
        m = len(c)
        out = np.full(m, -1, dtype=np.int64)
        pairs: list = []
        if self.n == 0 or m == 0:
            return (np.zeros(0, np.int64), np.zeros(0, np.int64)) if mode == "pairs" else out
        stack = [(len(self.levels) - 1, np.arange(m), np.zeros(m, dtype=np.int64))]
        while stack:
            j, qi, nd = stack.pop()
            if mode == "first":
                keep = out[qi] < 0
                qi, nd = qi[keep], nd[keep]
            if len(qi) == 0:
                continue
            cap = BUDGET // LEAF if j == 0 else BUDGET
            if len(qi) > cap:
                half = len(qi) // 2
                stack += [(j, qi[half:], nd[half:]), (j, qi[:half], nd[:half])]
                continue
            lo_n, hi_n, _, best = self.levels[j]
            meets, inside = self._relation(lo_n[nd], hi_n[nd], c[qi] - w[qi], c[qi] + w[qi])
            if mode == "pairs":
                pairs.append(self._rows_under(j, qi[inside], nd[inside]))
                meets &= ~inside
            else:
                got = np.flatnonzero(inside)
                ok = check(qi[got], best[nd[got]])
                out[qi[got[ok]]] = best[nd[got[ok]]]
                meets &= out[qi] < 0
            qi, nd = qi[meets], nd[meets]
            if j == 0:
                got = self._leaves(c, w, qi, nd, check)
                if mode == "first":
                    out[got[0]] = got[1]  # any fitting row will do
                else:
                    pairs.append(got)
                continue
            size = len(self.levels[j - 1][0])
            kids = np.stack([2 * nd, 2 * nd + 1], axis=1).ravel()
            qq = np.repeat(qi, 2)
            ok = kids < size
            stack.append((j - 1, qq[ok], kids[ok]))
        if mode == "pairs":
            if not pairs:
                return np.zeros(0, np.int64), np.zeros(0, np.int64)
            return np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs])
        return out

    def _leaves(self, c, w, qi, nd, check):
        """(qi, rows) of the points of leaves ``nd`` inside boxes ``qi``: decided in the scaled space,
        and by ``check`` where a point lies within MARGIN of the box's boundary."""
        sure, maybe = self._points(c, w, qi, nd)
        qq = np.broadcast_to(qi[:, None], sure.shape)
        rows = self.leaf_rows[nd]
        edge = maybe & ~sure
        if edge.any():
            sure = sure.copy()
            sure[edge] = check(qq[edge], rows[edge])
        return qq[sure], rows[sure]

    def _rows_under(self, j: int, qi: np.ndarray, nodes: np.ndarray):
        """(qi, rows) of every row under ``nodes`` of level ``j`` (node i covers leaves i 2^j ...)."""
        first = nodes << j
        last = np.minimum((nodes + 1) << j, len(self.leaf_rows))
        count = (last - first) * LEAF
        if len(count) == 0 or count.sum() == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        at = np.repeat(first * LEAF - np.concatenate([[0], np.cumsum(count)[:-1]]), count) + np.arange(count.sum())
        rows = self.leaf_rows.ravel()[at]
        qq = np.repeat(qi, count)
        real = rows < self.n
        return qq[real], rows[real]


def _parents(lo, hi, top, best):
    """The level above: node i covers nodes 2i and 2i + 1 (the last one alone when odd)."""
    m = len(lo)
    even, odd = slice(0, m, 2), slice(1, m, 2)
    plo, phi, ptop, pbest = lo[even].copy(), hi[even].copy(), top[even].copy(), best[even].copy()
    k = m // 2
    plo[:k] = np.minimum(lo[even][:k], lo[odd])
    phi[:k] = np.maximum(hi[even][:k], hi[odd])
    right = (top[odd] > top[even][:k]) | ((top[odd] == top[even][:k]) & (best[odd] < best[even][:k]))
    ptop[:k] = np.where(right, top[odd], top[even][:k])
    pbest[:k] = np.where(right, best[odd], best[even][:k])
    return plo, phi, ptop, pbest
