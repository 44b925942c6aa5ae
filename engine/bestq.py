"""The exact best Q over all C(n, 3) triplets of a part: the enumeration with a rising bound.

A part whose FCGS is empty (every triplet has Q <= q_part) still has a best grasp, and the user
needs its Q to choose a bound. best_grasp finds the exact maximum with the same kernel and the
same blocks as the enumeration (engine.quality), deciding "Q > b" with a bound b that rises as
better triplets turn up, never above the maximum (docs/torque-scales.md, "The best-Q search"):

1. b starts at (1 - 1e-12) times the largest exact Q of a seeded sample of triplets that lie
   clearly inside the gripper limits (so the enumeration admits them too), or at 1e-9 when none
   of them is in force closure;
2. the blocks are decided in order, a group at a time, each keeping every triplet with Q > b
   (exact Q), and b rises to (1 - 1e-12) times the best Q kept so far after each group.

b is always below the maximum Q* (it is 1 - 1e-12 times some triplet's Q), so the block holding a
triplet with Q = Q* keeps it: Q* is the largest kept value, and the triplet reported is the
lexicographically first one reaching it (every triplet with Q = Q* is kept, whatever the timing,
so the answer does not depend on the executor or the number of workers). No triplet in force
closure (Q <= 1e-9 everywhere): Q* = 0 and no triplet.
"""
from __future__ import annotations

import math

import numpy as np

from gripdesign.engine.executors import ThreadExecutor
from gripdesign.engine.quality import (FC_EPS, block_size, decide_range, pack, triplet_blocks,
                                       triplet_quality)

SAMPLE = 20_000  # triplets of the seeding sample
_RISE = 1.0 - 1e-12  # the bound is this fraction of the best Q found, so ties and the maximum itself stay kept
_LIMIT_MARGIN = 1e-9  # the sample keeps only triplets this far (relative) inside the gripper limits


def sample_triplets(n: int, m: int, seed: int = 0) -> np.ndarray:
    """Up to m distinct sorted triplets i < j < k of range(n), seeded, in lexicographic order: (<= m, 3) int64."""
    if n < 3:
        return np.empty((0, 3), dtype=np.int64)
    total = math.comb(n, 3)
    if total <= m:
        return np.array([(i, j, k) for i in range(n) for j in range(i + 1, n) for k in range(j + 1, n)],
                        dtype=np.int64).reshape(-1, 3)
    t = np.sort(np.random.default_rng(seed).integers(0, n, size=(2 * m + 64, 3)), axis=1)
    t = np.unique(t[(t[:, 0] < t[:, 1]) & (t[:, 1] < t[:, 2])], axis=0)
    return t[np.sort(np.random.default_rng(seed + 1).permutation(len(t))[:m])]


def inside_limits(points: np.ndarray, triplets: np.ndarray, max_span_mm: float, min_spacing_mm: float) -> np.ndarray:
    """(m,) bool: the triplet's edges lie clearly (a relative 1e-9) inside the gripper limits (0 = off)."""
    p = np.asarray(points, dtype=np.float64)[triplets]
    edges = np.linalg.norm(p - p[:, [1, 2, 0]], axis=2)
    ok = np.ones(len(triplets), dtype=bool)
    if max_span_mm > 0:
        ok &= edges.max(axis=1) <= max_span_mm * (1.0 - _LIMIT_MARGIN)
    if min_spacing_mm > 0:
        ok &= edges.min(axis=1) >= min_spacing_mm * (1.0 + _LIMIT_MARGIN)
    return ok


def sample_best(cd, points: np.ndarray, max_span_mm: float = 0.0, min_spacing_mm: float = 0.0,
                m: int = SAMPLE, seed: int = 0) -> tuple[float, np.ndarray | None]:
    """The largest exact Q (unit-edge kernel, cd's torque length) of a seeded sample of m triplets
    inside the gripper limits, and that triplet: (0.0, None) when none is in force closure.
    points: (n, 3) contact points, mm (the limits are in mm)."""
    tris = sample_triplets(cd.tips.shape[0], m, seed)
    tris = tris[inside_limits(points, tris, max_span_mm, min_spacing_mm)]
    if not len(tris):
        return 0.0, None
    q = triplet_quality(cd, tris)
    r = int(np.argmax(q))
    return (float(q[r]), tris[r]) if q[r] > FC_EPS else (0.0, None)


def best_grasp(cd, points: np.ndarray, max_span_mm: float = 0.0, min_spacing_mm: float = 0.0, rho: float = 1.0,
               workers: int | None = None, executor=None, progress=None) -> tuple[float, np.ndarray | None]:
    """The exact maximum Q over every triplet of cd's contacts inside the gripper limits (the unit-edge
    kernel's Q at cd's torque length) and the lexicographically first triplet reaching it, (3,)
    int64 ids i < j < k; (0.0, None) when no triplet is in force closure.

    points: (n, 3) contact points, mm; rho: the torque length in mm (for the limits, as in
    engine.quality.enumerate_blocks); executor: the executor protocol of engine.quality (default
    ThreadExecutor(workers)); progress(done_triplets, total) after each group of blocks.
    """
    n = cd.tips.shape[0]
    seed_q, _ = sample_best(cd, points, max_span_mm, min_spacing_mm)
    bound = max(seed_q * _RISE, FC_EPS)
    executor = executor if executor is not None else ThreadExecutor(workers)
    group = 4 * max(1, int(getattr(executor, "workers", 1) or 1))
    packed, span = pack(cd), (float(rho), float(max_span_mm), float(min_spacing_mm))
    blocks, best_q, best_t = triplet_blocks(n), 0.0, None
    total, done = math.comb(n, 3), 0
    for g in range(0, len(blocks), group):
        part = blocks[g:g + group]
        for en in executor.run(decide_range, (packed, span, float(bound), False), part, len(part)):
            if len(en.quality):
                r = int(np.argmax(en.quality))  # the first maximum in this block's lexicographic order
                if en.quality[r] > best_q:
                    best_q, best_t = float(en.quality[r]), en.triplets[r].astype(np.int64)
        done += sum(block_size(n, b) for b in part)
        bound = max(bound, best_q * _RISE)
        if progress is not None:
            progress(done, total)
    return (best_q, best_t) if best_t is not None else (0.0, None)
