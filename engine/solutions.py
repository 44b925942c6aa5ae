"""The common-design search on arrays: the pivot grasps that take part in a solution, each with a witness.

Definitions (docs/search.md): a solution is one admissible labeling per part whose
tolerance boxes intersect (engine.match.hull_add keeps it as a running hull); the pivot
part is the first of the indexes; a pivot grasp takes part iff one of its labelings is in
a solution. ``search`` finds exactly those pivot grasps (engine.match.brute_force is the
reference), with one witness solution each, found by trying candidates in descending
stored Q. Each part is a ``PartIndex`` (engine/probe.py): the search asks whether a part
has a labeling in a hull's box and lists a box's labelings only where it must branch.
No step holds more than a bounded batch of states and their listed candidates.

Stages, each exact in what it decides:
1. reduce: a pivot labeling with no partner in some other part (no labeling of it in
   the point's box) is in no solution and is dropped; a pivot grasp with no labeling
   left takes no part. The other parts are asked, and then searched, smallest first
   (fewest labelings: the cheapest to ask, and the most selective as a rule).
2. greedy: each remaining pivot labeling grows one chain, part by part in that order,
   with the labeling the part's index finds in the hull's box (the best of the cells at
   the box's centre when they hold one); a chain that completes is a solution, so its
   pivot grasp takes part. A chain that dies (its box empty) decides nothing.
3. exhaustive: the labelings of the pivot grasps still undecided, as states (a hull and
   the labelings chosen so far) searched depth first, vectorised over a batch of
   states: every part still to come must have a labeling in a state's box (forward
   checking by probes) or the state dies; with one part to come, that probe's labeling
   completes a solution; otherwise the next part lists its labelings in the box and
   each makes a child state. Children are pushed in bands of their rank within their
   parent (best stored Q first: ranks 0, 1-3, 4-15, ...), so the best candidates are
   followed to the end before the others, and a pivot grasp once decided drops all its
   pending states. A pivot grasp whose states all die takes no part: every solution
   through its labelings would have been reached.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from gripdesign.engine.match import hull_add
from gripdesign.engine.probe import PartIndex

CHUNK = 1 << 15  # pivot labelings handled at a time by the reduction and the greedy stage
LIST_LIMIT = 1 << 14  # a part with more labelings than this in a pivot labeling's box is probed, not listed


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
        indexes[j].expect_points(len(rows))
        c = np.concatenate([indexes[j].find(piv.features[rows[s]], piv.features[rows[s]])
                            for s in _chunks(len(rows))] or [np.zeros(0, np.int64)])
        keep = c >= 0
        rows = rows[keep]
        first = c[keep] if n == 0 else first[keep]
        indexes[j].drop_kd()  # the later stages ask about hulls, not points
        tick("reduce", total - len(_distinct(grasp[rows])), total)
    return rows, order, first


def _greedy(indexes, order, rows, first, grasp, tol, found: _Found, stats, tick, decided, total):
    """Stage 2: one chain per surviving pivot labeling in the search order; the labelings whose
    chain died get one more in the reverse order (a dense part first finds a partner where a
    sparse one cannot, and the other way round)."""
    _greedy_chains(indexes, order, rows, first, grasp, tol, found, stats, tick, decided, total)
    again = ~np.isin(grasp[rows], found.taking())
    _greedy_chains(indexes, order[::-1], rows[again], None, grasp, tol, found, stats, tick, decided, total)


def _greedy_chains(indexes, order, rows, first, grasp, tol, found: _Found, stats, tick, decided, total):
    """Greedy chains of pivot rows ``rows`` through the parts in ``order`` (``first``: their partners in
    order[0] when known), chunk by chunk; the complete ones go to ``found``."""
    piv = indexes[0]
    for s in _chunks(len(rows)):
        r = rows[s]
        lo = hi = piv.features[r]
        score, path = piv.q[r].copy(), [r]
        stats.max_states = max(stats.max_states, len(r))
        for k, j in enumerate(order):
            nxt = first[s] if k == 0 and first is not None else indexes[j].find(lo, hi)
            live = nxt >= 0
            lo, hi, _ = hull_add(lo[live], hi[live], indexes[j].features[nxt[live]], tol)
            score = np.minimum(score[live], indexes[j].q[nxt[live]])
            path = [p[live] for p in path] + [nxt[live]]
        found.add(grasp[path[0]], score, _in_order(path, order))
        tick("greedy", decided + len(found.taking()), total)


def _exhaustive(indexes, order, rows, grasp, tol, found: _Found, stats, tick, decided0, total):
    """Stage 3 (module docstring) over the pivot rows ``rows`` of the undecided pivot grasps: each
    grasp's labelings in descending Q until one is in a solution."""
    piv = indexes[0]
    done = 0
    for g in _distinct(grasp[rows]):
        lab = rows[grasp[rows] == g]
        for r in lab[np.lexsort((lab, -piv.q[lab]))]:
            got = _dfs(indexes, int(r), tol, stats)
            if got is not None:
                path = np.array([[got[1][j] for j in range(len(indexes))]])
                found.add(np.array([g]), np.array([got[0]]), path)
                break
        done += 1
        tick("exhaustive", decided0 + done, total)


def _dfs(indexes, r: int, tol, stats):
    """(score, {part: row}) of the first solution found through pivot row ``r``, or None when none exists.

    Every other part whose box about the pivot labeling holds at most LIST_LIMIT labelings (by the
    index's estimate) lists them (its candidates); the others are probed only. The search picks
    the part with the fewest candidates left (most constrained first), tries them in descending
    Q, and after each choice keeps only the candidates that still fit the grown hull (forward
    checking); every probed part must still have a labeling in the grown box, and once nothing
    is left to list, the probed parts are listed in the (now narrow) box or, the last one, probed.
    """
    piv = indexes[0]
    f = piv.features[r:r + 1]
    cols: list = [[], [], [], []]  # rows, part, features, Q of the listed candidates
    probe = []
    for j in range(1, len(indexes)):
        ix = indexes[j]
        if ix.estimate(f, f)[0] > LIST_LIMIT:
            probe.append(j)
            continue
        rows = ix.members(f, f)[1]
        if len(rows) == 0:
            return None
        for col, v in zip(cols, (rows, np.full(len(rows), j), ix.features[rows], ix.q[rows])):
            col.append(v)
    if cols[0]:
        rows, part, feats, q = (np.concatenate(c) for c in cols)
    else:
        rows, part, feats, q = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 9)), np.zeros(0)
    stats.max_candidates = max(stats.max_candidates, len(rows))
    return _visit(indexes, tol, f, f, float(piv.q[r]), rows, part, feats, q, np.arange(len(rows)), probe, {0: r})


def _visit(indexes, tol, lo, hi, score, rows, part, feats, q, idx, probe: list, chosen: dict):
    """One node of _dfs: ``idx`` the candidates still fitting the hull ``lo, hi (1, 9)``."""
    left = np.unique(part[idx])
    if len(left) == 0:
        if not probe:
            return score, chosen
        if len(probe) == 1:
            row = int(indexes[probe[0]].find(lo, hi)[0])
            return None if row < 0 else (min(score, float(indexes[probe[0]].q[row])), {**chosen, probe[0]: row})
        j = min(probe, key=lambda p: (int(indexes[p].estimate(lo, hi)[0]), p))  # list the smallest probed part
        new = indexes[j].members(lo, hi)[1]
        if len(new) == 0:
            return None
        rest = [p for p in probe if p != j]
        return _visit(indexes, tol, lo, hi, score, new, np.full(len(new), j), indexes[j].features[new],
                      indexes[j].q[new], np.arange(len(new)), rest, chosen)
    counts = np.bincount(part[idx], minlength=len(indexes))
    j = int(min(left, key=lambda p: (counts[p], p)))  # the most constrained part
    mine, others = idx[part[idx] == j], idx[part[idx] != j]
    lo2, hi2, _ = hull_add(np.repeat(lo, len(mine), 0), np.repeat(hi, len(mine), 0), feats[mine], tol)
    live = np.arange(len(mine))
    for p in probe:  # each probed part must keep a labeling in the grown box
        live = live[indexes[p].find(lo2[live], hi2[live]) >= 0]
    if len(left) == 2 and not probe:  # one part after j: ask its index about every grown box at once
        return _last_part(indexes, int(left[left != j][0]), lo2[live], hi2[live], score, q[mine[live]],
                          rows[mine[live]], j, chosen)
    for i in live:
        _, _, ok = hull_add(np.repeat(lo2[i:i + 1], len(others), 0), np.repeat(hi2[i:i + 1], len(others), 0),
                            feats[others], tol)
        keep = others[ok]
        if len(np.unique(part[keep])) < len(left) - 1:
            continue  # some part has no candidate left: no solution below
        got = _visit(indexes, tol, lo2[i:i + 1], hi2[i:i + 1], min(score, float(q[mine[i]])), rows, part, feats, q,
                     keep, probe, {**chosen, j: int(rows[mine[i]])})
        if got is not None:
            return got
    return None


def _last_part(indexes, o: int, lo, hi, score: float, q, rows, j: int, chosen: dict):
    """_visit's last level, batched: the first of the grown boxes ``lo, hi (k, 9)`` (j's candidates
    ``rows``, Q ``q``, in the loop's order) in which part ``o`` has a labeling (the index decides
    exactly), as (score, chosen); None when part o has a labeling in none of them."""
    hit = indexes[o].find(lo, hi) if len(rows) else np.zeros(0, np.int64)
    ok = np.flatnonzero(hit >= 0)
    if len(ok) == 0:
        return None
    i, row = int(ok[0]), int(hit[ok[0]])
    return min(score, float(q[i]), float(indexes[o].q[row])), {**chosen, j: int(rows[i]), o: row}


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
