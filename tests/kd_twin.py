"""An exact twin of the common-design search for large parts, written for obviousness: scipy's
cKDTree lists, for each pivot labeling, every labeling of every other part within its pairwise
box (a Chebyshev ball of radius 2 in the coordinates of engine.match.scaled, widened by 1e-6,
each candidate then checked with engine.match.hull_add), and a depth-first search with forward
checking on those lists decides it (test_many_parts._exists_fc). No cells, no box tree, no
stages: nothing of engine/probe.py or engine/solutions.py. With two parts the lists are not
needed: a pivot labeling takes part iff its nearest labeling of the other part lies within the
box (an existence-only join), boundary cases listed.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from gripdesign.engine.match import hull_add, normalize_theta, pivot_index, scaled

RADIUS = 2.0 + 1e-6


def _tree(features, tol):
    u, box = scaled(features, tol)
    return cKDTree(u, boxsize=box), u


def taking(parts, tol, chunk: int = 4096, only: set[int] | None = None) -> set[int]:
    """The pivot grasps taking part (``parts``: engine.match.PartLabels; the pivot as the brute force picks);
    with ``only``, decided for those pivot grasps alone (a sample, where deciding all is too slow)."""
    from test_many_parts import _exists_fc

    pi = pivot_index(parts)
    seq = [parts[pi]] + [p for i, p in enumerate(parts) if i != pi]
    f0 = normalize_theta(seq[0].features)
    others = [normalize_theta(p.features) for p in seq[1:]]
    trees = [_tree(f, tol)[0] for f in others]
    u0, _ = scaled(f0, tol)
    out: set[int] = set()
    pick = np.arange(len(f0)) if only is None else np.flatnonzero(np.isin(seq[0].grasp_id, list(only)))
    for a in range(0, len(pick), chunk):
        rows = pick[a:a + chunk]
        lists = [t.query_ball_point(u0[rows], RADIUS, p=np.inf) for t in trees]
        for k, r in enumerate(rows):
            g = int(seq[0].grasp_id[r])
            if g in out:
                continue
            cand, part = [], []
            for j, (f, found) in enumerate(zip(others, lists)):
                idx = np.asarray(found[k], dtype=np.int64)
                ok = hull_add(np.repeat(f0[r:r + 1], len(idx), 0), np.repeat(f0[r:r + 1], len(idx), 0), f[idx],
                              tol)[2]
                cand.append(f[idx[ok]])
                part.append(np.full(int(ok.sum()), j + 1))
            if any(len(c) == 0 for c in cand):
                continue
            rows_all, part_all = np.concatenate(cand), np.concatenate(part)
            left = np.ones(len(seq), bool)
            left[0] = False
            if _exists_fc(rows_all, part_all, np.arange(len(rows_all)), f0[r:r + 1], left, tol):
                out.add(g)
    return out


def taking_two(parts, tol) -> set[int]:
    """Two parts: the pivot grasps with a labeling whose box holds a labeling of the other part."""
    pi = pivot_index(parts)
    a, b = parts[pi], parts[1 - pi]
    fa, fb = normalize_theta(a.features), normalize_theta(b.features)
    tree, _ = _tree(fb, tol)
    ua, _ = scaled(fa, tol)
    dist, near = tree.query(ua, k=1, p=np.inf, distance_upper_bound=RADIUS)
    some = np.isfinite(dist)
    ok = np.zeros(len(fa), bool)
    ok[some] = hull_add(fa[some], fa[some], fb[near[some]], tol)[2]
    for r in np.flatnonzero(some & ~ok):  # the nearest does not fit: list the ball
        idx = np.asarray(tree.query_ball_point(ua[r], RADIUS, p=np.inf), dtype=np.int64)
        box = np.repeat(fa[r:r + 1], len(idx), 0)
        ok[r] = hull_add(box, box, fb[idx], tol)[2].any()
    return {int(g) for g in np.unique(a.grasp_id[ok])}
