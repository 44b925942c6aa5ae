"""The common-design search on arrays: the pivot grasps that take part in a solution, each with a witness.

Definitions (docs/search.md): a solution is one admissible labeling per part whose
tolerance boxes intersect (engine.match.hull_add keeps it as a running hull); the pivot
part is the first of the indexes; a pivot grasp takes part iff one of its labelings is in
a solution. ``search`` finds exactly those pivot grasps (engine.match.brute_force is the
reference), with one witness solution each (docs/search.md, "Witnesses"). Each part is a
``PartIndex`` (engine/probe.py): the search asks whether a part has a labeling in a hull's
box (compiled queries) and lists a box's labelings only where it must branch.

Stages, each exact in what it decides:
1. reduce: a pivot labeling with no partner in some other part (no labeling of it in
   the point's box) is in no solution and is dropped; a pivot grasp with no labeling
   left takes no part. The other parts are asked, and then searched, smallest first
   (fewest labelings: the cheapest to ask, and the most selective as a rule).
2. greedy: each remaining pivot labeling grows one chain, part by part in that order,
   with the labeling of highest stored Q that fits the hull (PartIndex.first, best); the
   chains that die get a pass in the reverse order, then two more with the first fitting
   labeling; a chain that completes is a solution, so its pivot grasp takes part. A chain
   that dies decides nothing. With two parts the reduction's partner completes the chain.
3. exhaustive, in rounds: round k asks about the k-th best labeling of every pivot grasp
   still undecided, all at once. Three parts: one PartIndex.pair query per labeling (the
   two other parts at once). More: a compiled depth-first walk per labeling
   (engine.probe.complete, engine/_boxdfs.h): the most constrained part lists its labelings
   in the box, each grown box is forward-checked on every part to come, and with two parts
   left ``pair`` answers. A pivot grasp is decided
   by its first labeling in a solution; one whose labelings all fail takes no part: every
   solution through its labelings would have been reached.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from gripdesign.engine.match import hull_add
from gripdesign.engine.probe import PartIndex, complete

CHUNK = 1 << 15  # pivot labelings handled at a time by the reduction and the greedy stage
GREEDY_PASSES = ((1, True), (-1, True), (1, False), (-1, False))  # (part order: 1 as searched, -1 reversed;
# the best labeling in each box, else the first found) of the greedy passes, each over the chains that died
ROUND_CHUNK = 1 << 10  # pivot rows asked at a time in an exhaustive round (the progress bar moves per chunk)


@dataclass(frozen=True)
class Chains:
    """The witnesses, one per taking pivot grasp, sorted by pivot grasp: ``grasp (k,)``,
    ``score (k,)`` worst stored Q, ``rows (k, m)`` the row chosen in each part (column 0 the
    pivot, columns in the parts' order), ``lo, hi (k, 9)`` the hulls."""

    grasp: np.ndarray
    score: np.ndarray
    rows: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


@dataclass
class Stats:
    rounds: list = field(default_factory=list)  # (stage, pivot grasps tried, taking, undecided after)
    alive: int = 0  # pivot labelings left by the reduction
    max_states: int = 0  # most greedy chains grown at once
    max_candidates: int = 0  # most candidates listed for one pivot labeling (exhaustive stage)
    seconds: dict = field(default_factory=dict)  # stage -> seconds


def search(grasp: np.ndarray, indexes: list[PartIndex], tol, progress=None, greedy: bool = True):
    """Every pivot grasp taking part in a solution over ``indexes`` (part 0 the pivot), with a witness.

    ``grasp (n0,) i8``: the pivot grasp of each pivot row (rows sorted by grasp). Returns
    ``(Chains, order of the other parts as searched, Stats)``. ``progress(stage, decided,
    total)`` counts pivot grasps decided. ``greedy=False`` skips stage 2 (for tests).
    """
    tick = progress or (lambda *a: None)
    stats = Stats()
    clock = time.perf_counter()
    grasps = _distinct(grasp)
    total = len(grasps)
    rows, order, first = _reduce(indexes, tick, total, grasp)
    stats.alive = len(rows)
    alive = len(_distinct(grasp[rows]))
    stats.rounds.append(("reduce", total, 0, alive))
    clock = _lap(stats, "reduce", clock)
    found = _Found()
    if greedy:
        if len(order) == 1:  # two parts: every surviving labeling's partner completes its chain
            found.add(grasp[rows], np.minimum(indexes[0].q[rows], indexes[order[0]].q[first]), [rows, first])
        else:
            _greedy(indexes, order, rows, first, grasp, tol, found, stats, tick, total - alive, total)
        stats.rounds.append(("greedy", alive, len(found.taking()), alive - len(found.taking())))
    clock = _lap(stats, "greedy", clock)
    taking = found.taking()
    rest = rows[~np.isin(grasp[rows], taking)]
    if len(rest):
        before = len(taking)
        _exhaustive(indexes, order, rest, grasp, tol, found, stats, tick, total - alive + before, total)
        stats.rounds.append(("exhaustive", len(_distinct(grasp[rest])), len(found.taking()) - before, 0))
    _lap(stats, "exhaustive", clock)
    tick("done", total, total)
    return _chains(indexes, order, found, tol), order, stats


def _lap(stats: Stats, stage: str, since: float) -> float:
    now = time.perf_counter()
    stats.seconds[stage] = now - since
    return now


class _Found:
    """Solutions found so far, kept per pivot grasp: the highest score, then the smallest path
    (paths are rows by part, column 0 the pivot)."""

    def __init__(self):
        self.parts: list[tuple] = []

    def add(self, g: np.ndarray, score: np.ndarray, path) -> None:
        """Solutions of pivot grasps ``g (k,)``: ``score (k,)``, ``path`` (k, m) rows (or m columns)."""
        if len(g):
            path = np.stack(path, axis=1) if isinstance(path, list) else path
            self.parts.append((np.asarray(g, np.int64), np.asarray(score, np.float64), path.astype(np.int64)))

    def best(self):
        """(grasp (k,), score (k,), path (k, m)) of the kept solution of each pivot grasp."""
        if not self.parts:
            return np.zeros(0, np.int64), np.zeros(0), None
        g, score, path = (np.concatenate([p[i] for p in self.parts]) for i in range(3))
        keys = tuple(path[:, c] for c in range(path.shape[1] - 1, -1, -1)) + (-score, g)
        order = np.lexsort(keys)
        first = np.concatenate([[True], g[order][1:] != g[order][:-1]])
        pick = order[first]
        self.parts = [(g[pick], score[pick], path[pick])]
        return g[pick], score[pick], path[pick]

    def taking(self) -> np.ndarray:
        return self.best()[0]


def _distinct(sorted_values: np.ndarray) -> np.ndarray:
    """The distinct values of a sorted array."""
    v = sorted_values
    return v[np.concatenate([[True], v[1:] != v[:-1]])] if len(v) else v


def _chunks(n: int, size: int = CHUNK):
    for a in range(0, n, size):
        yield slice(a, min(n, a + size))


def _reduce(indexes, tick, total, grasp):
    """Pairwise reduction (stage 1). Returns the surviving pivot rows, the other parts in search
    order, and each surviving row's partner in the first of them."""
    piv = indexes[0]
    rows = np.arange(piv.n)
    order = sorted(range(1, len(indexes)), key=lambda j: (indexes[j].n, j))  # smallest first
    first = np.zeros(0, np.int64)
    for n, j in enumerate(order):
        c = np.concatenate([indexes[j].first(piv.features[rows[s]], piv.features[rows[s]])
                            for s in _chunks(len(rows))] or [np.zeros(0, np.int64)])
        keep = c >= 0
        rows = rows[keep]
        first = c[keep] if n == 0 else first[keep]
        tick("reduce", total - len(_distinct(grasp[rows])), total)
    return rows, order, first


def _greedy(indexes, order, rows, first, grasp, tol, found: _Found, stats, tick, decided, total):
    """Stage 2: one chain per surviving pivot labeling in the search order; the labelings whose
    chain died get one more in the reverse order (a dense part first finds a partner where a
    sparse one cannot, and the other way round)."""
    for k, (way, best) in enumerate(GREEDY_PASSES):
        left = rows if k == 0 else rows[~np.isin(grasp[rows], found.taking())]
        _greedy_chains(indexes, order[::way], left, first if k == 0 else None, grasp, tol, found, stats, tick,
                       decided, total, best)


def _greedy_chains(indexes, order, rows, first, grasp, tol, found: _Found, stats, tick, decided, total, best):
    """Greedy chains of pivot rows ``rows`` through the parts in ``order`` (``first``: their partners in
    order[0] when known), chunk by chunk; the complete ones go to ``found``."""
    piv = indexes[0]
    for s in _chunks(len(rows)):
        r = rows[s]
        lo = hi = piv.features[r]
        score, path = piv.q[r].copy(), [r]
        stats.max_states = max(stats.max_states, len(r))
        for k, j in enumerate(order):
            nxt = first[s] if k == 0 and first is not None else indexes[j].first(lo, hi, best=best)
            live = nxt >= 0
            lo, hi, _ = hull_add(lo[live], hi[live], indexes[j].features[nxt[live]], tol)
            score = np.minimum(score[live], indexes[j].q[nxt[live]])
            path = [p[live] for p in path] + [nxt[live]]
        found.add(grasp[path[0]], score, _in_order(path, order))
        tick("greedy", decided + len(found.taking()), total)


def _exhaustive(indexes, order, rows, grasp, tol, found: _Found, stats, tick, decided0, total):
    """Stage 3 (module docstring) over the pivot rows ``rows`` of the undecided pivot grasps, in rounds:
    round k asks about the k-th best labeling (descending stored Q, ties the lower row) of every pivot
    grasp still undecided, all at once; a grasp is decided by its first labeling in a solution, or by
    its last labeling's failing."""
    piv = indexes[0]
    rows = rows[np.lexsort((rows, -piv.q[rows], grasp[rows]))]  # by grasp, then descending Q
    g = grasp[rows]
    start = np.flatnonzero(np.concatenate([[True], g[1:] != g[:-1]]))
    size = np.diff(np.append(start, len(rows)))  # labelings per grasp
    rank = np.arange(len(rows)) - np.repeat(start, size)
    owner = np.repeat(np.arange(len(start)), size)
    open_ = np.ones(len(start), dtype=bool)  # per grasp (in start's order): still undecided
    for k in range(int(rank.max()) + 1 if len(rank) else 0):
        ask = np.flatnonzero((rank == k) & open_[owner])
        for s in _chunks(len(ask), ROUND_CHUNK):
            at = ask[s]
            r = rows[at]
            score, path = _complete(indexes, order, r, tol, stats)
            ok = path[:, 0] >= 0
            found.add(grasp[r[ok]], score[ok], path[ok])
            open_[owner[at[ok]]] = False
            open_[owner[at[rank[at] == size[owner[at]] - 1]]] = False  # its last labeling asked: decided
            tick("exhaustive", decided0 + int((~open_).sum()), total)


def _complete(indexes, order, r: np.ndarray, tol, stats):
    """Solutions through pivot rows ``r (k,)``: ``(score (k,), path (k, m))`` (path rows by part, column 0
    the pivot; -1 rows where no solution goes through the pivot row)."""
    piv = indexes[0]
    m = len(indexes)
    path = np.full((len(r), m), -1, dtype=np.int64)
    score = np.zeros(len(r))
    if m <= 3:  # the other parts at once: one compiled query per pivot row
        f = piv.features[r]
        if m == 1:
            return piv.q[r].astype(np.float64), r[:, None].copy()
        if m == 2:
            o = order[0]
            ro = indexes[o].first(f, f, best=True)
            ok = ro >= 0
            path[ok, 0], path[ok, o] = r[ok], ro[ok]
            score[ok] = np.minimum(piv.q[r[ok]], indexes[o].q[ro[ok]])
            return score, path
        a, b = order[-1], order[0]
        ra, rb = indexes[a].pair(indexes[b], f, f)
        ok = ra >= 0
        path[ok, 0], path[ok, a], path[ok, b] = r[ok], ra[ok], rb[ok]
        score[ok] = np.minimum(piv.q[r[ok]], np.minimum(indexes[a].q[ra[ok]], indexes[b].q[rb[ok]]))
        return score, path
    f = piv.features[r]
    got, listed = complete([indexes[j] for j in order], f, f)  # four parts or more: the compiled walk
    stats.max_candidates = max(stats.max_candidates, listed)
    ok = got[:, 0] >= 0
    path[ok, 0] = r[ok]
    path[np.ix_(ok, order)] = got[ok]
    score[ok] = np.min(np.stack([piv.q[r[ok]]] + [indexes[j].q[got[ok, i]] for i, j in enumerate(order)]), axis=0)
    return score, path


def _in_order(path: list, order) -> np.ndarray:
    """Rows ``(k, m)`` by part (column 0 the pivot) of a path given as the pivot's rows, then the rows
    of the parts in ``order``."""
    out = np.empty((len(path[0]), len(order) + 1), dtype=np.int64)
    out[:, 0] = path[0]
    for j, col in zip(order, path[1:]):
        out[:, j] = col
    return out


def _chains(indexes, order, found: _Found, tol) -> Chains:
    """The kept solutions as Chains: rows in part order (0 = the pivot) and their hulls, rebuilt."""
    g, score, path = found.best()
    if len(g) == 0:
        return Chains(g, score, np.zeros((0, len(indexes)), np.int64), np.zeros((0, 9)), np.zeros((0, 9)))
    rows = path
    lo = hi = indexes[0].features[rows[:, 0]]
    for j in order:
        lo, hi, ok = hull_add(lo, hi, indexes[j].features[rows[:, j]], tol)
        assert ok.all(), "a witness chain must fit"
    return Chains(g, score, rows, lo, hi)
