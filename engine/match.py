"""Matching semantics of the common-design search, its brute-force twin, and the designs.

docs/design.md §7, "Covering" and "Solution": a configuration v covers part P iff a
grasp g of P has, in some admissible labeling, |ln v_d - ln e_d| <= ln(1+eps_d),
|v_k - e_k| <= eps_k for gamma and phi, and circular distance <= eps_theta for
theta. A *solution* is one labeling per part whose tolerance boxes intersect:
in every dimension max - min <= 2 eps (ln space for d; the shortest arc holding
the values for theta); its configuration is the centre of the intersection.

Feature vectors are ``(m, 9)`` float64 in docs/design.md §6 order ``(gamma1, gamma2, d,
phi1, phi2, phi3, theta1, theta2, theta3)``: radians, d in mm, theta in
(-pi, pi]. A running *hull* of the values chosen so far is a pair ``lo, hi`` of
``(m, 9)`` arrays: min / max for gamma, d and phi; for theta ``lo`` is the arc's
start a and ``hi`` its end b (counter-clockwise, length wrap(b - a) < pi).

hull_add is the one test of the search (engine/solutions.py and engine/probe.py decide
with it) and of the brute force below, so they agree bit for bit. Designs are the
non-maximum suppression of the witnesses (:func:`suppress`).
``tol`` is any object with attributes ``eps_d`` (relative), ``eps_gamma``,
``eps_phi``, ``eps_theta`` (rad), e.g. ``gripdesign.store.settings.Tolerances``.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

FEATURES = ("gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3")
LIN = np.array([0, 1, 3, 4, 5])  # absolute-tolerance dimensions (gamma, phi)
D = 2  # relative-tolerance dimension (longest edge, mm)
THETA = np.array([6, 7, 8])  # circular dimensions
TWO_PI = 2.0 * math.pi


def eps_vector(tol) -> np.ndarray:
    """Per-dimension half-widths ``(9,)``: angles in rad; for d, ln(1 + eps_d)."""
    return np.array([tol.eps_gamma, tol.eps_gamma, math.log1p(tol.eps_d), tol.eps_phi, tol.eps_phi,
                     tol.eps_phi, tol.eps_theta, tol.eps_theta, tol.eps_theta])


def wrap(v: np.ndarray) -> np.ndarray:
    """Map an angle difference in (-2 pi, 2 pi) to [0, 2 pi) (counter-clockwise offset)."""
    return np.where(v < 0.0, v + TWO_PI, v)


def normalize_theta(features: np.ndarray) -> np.ndarray:
    """Copy of ``features (m, 9)`` with theta moved from -pi to pi (range (-pi, pi])."""
    out = np.array(features, dtype=np.float64, copy=True)
    t = out[:, THETA]
    out[:, THETA] = np.where(t <= -math.pi, t + TWO_PI, t)
    return out


def hull_bounds(tol) -> tuple:
    """The bounds of the solution condition, as :func:`hull_add` and the compiled queries
    (engine/_boxq.c) both test them: 2 eps for each of the five gamma / phi dimensions, then
    (1 + eps_d)^2, 2 eps_theta and 2 pi."""
    return (*([2.0 * tol.eps_gamma] * 2 + [2.0 * tol.eps_phi] * 3), (1.0 + tol.eps_d) ** 2, 2.0 * tol.eps_theta,
            TWO_PI)


def hull_add(lo: np.ndarray, hi: np.ndarray, x: np.ndarray, tol):
    """Add points ``x (m, 9)`` to hulls ``lo, hi (m, 9)``.

    Returns ``(lo2, hi2, ok)``; ``ok (m,)`` is True where the grown hull still
    fits the solution condition (max - min <= 2 eps; max <= min (1+eps_d)^2 for
    d; arc length <= 2 eps_theta, the arc grown by the shorter way round).
    The input hulls must fit (as every hull built by this function does).
    """
    lo2, hi2 = lo.copy(), hi.copy()
    lo2[:, LIN] = np.minimum(lo[:, LIN], x[:, LIN])
    hi2[:, LIN] = np.maximum(hi[:, LIN], x[:, LIN])
    bounds = hull_bounds(tol)
    two = np.array(bounds[:5])
    # max - min <= 2 eps, for a hull that already fits: x - lo <= 2 eps and hi - x <= 2 eps
    ok = np.all((x[:, LIN] - lo[:, LIN] <= two) & (hi[:, LIN] - x[:, LIN] <= two), axis=1)
    lo2[:, D] = np.minimum(lo[:, D], x[:, D])
    hi2[:, D] = np.maximum(hi[:, D], x[:, D])
    r = bounds[5]  # max <= min r, likewise: x <= lo r and hi <= x r
    ok &= (x[:, D] <= lo[:, D] * r) & (hi[:, D] <= x[:, D] * r)
    a, b, xt = lo[:, THETA], hi[:, THETA], x[:, THETA]
    length, fwd_len, bwd_len = wrap(b - a), wrap(xt - a), wrap(b - xt)
    inside = fwd_len <= length
    fwd = ~inside & (fwd_len <= bwd_len)
    bwd = ~inside & ~fwd
    lo2[:, THETA] = np.where(bwd, xt, a)
    hi2[:, THETA] = np.where(fwd, xt, b)
    # the grown length is min(fwd, bwd) outside the arc; inside, min(fwd, bwd) <= fwd <= length,
    # and a valid hull has length <= 2 eps: one test for both (the SQL's)
    ok &= np.all(np.minimum(fwd_len, bwd_len) <= bounds[6], axis=1)
    return lo2, hi2, ok


def hull_centre(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Centre ``(m, 9)`` of the intersection of the tolerance boxes of a hull.

    Arithmetic mean for gamma/phi, geometric mean for d (the centre in ln d),
    the arc's midpoint for theta, wrapped into (-pi, pi].
    """
    v = (lo + hi) / 2.0
    v[:, D] = np.sqrt(lo[:, D] * hi[:, D])
    mid = lo[:, THETA] + wrap(hi[:, THETA] - lo[:, THETA]) / 2.0
    v[:, THETA] = np.where(mid > math.pi, mid - TWO_PI, mid)
    return v


def covers(v: np.ndarray, e: np.ndarray, tol, slack: float = 0.0) -> np.ndarray:
    """The cover test (docs/design.md §7) of configurations ``v`` for vectors ``e`` (both ``(m, 9)``) -> ``(m,)``.

    ``slack`` (rad / relative) widens every tolerance, for floating-point checks.
    """
    return within(v, e, tol, factor=1.0, slack=slack)


def within(a: np.ndarray, b: np.ndarray, tol, factor: float = 1.0, slack: float = 0.0) -> np.ndarray:
    """True ``(m,)`` where ``a`` and ``b`` differ by at most ``factor`` tolerances in every dimension.

    d compares in ln space, theta by circular distance; ``slack`` widens each bound.
    """
    eps = eps_vector(tol) * factor + slack
    diff = np.abs(a - b)
    diff[:, D] = np.abs(np.log(a[:, D]) - np.log(b[:, D]))
    t = diff[:, THETA]
    diff[:, THETA] = np.minimum(t, TWO_PI - t)
    return np.all(diff <= eps, axis=1)


def shortest_arc(theta: np.ndarray) -> np.ndarray:
    """Length of the shortest arc holding each row's angles, ``theta (m, k)`` -> ``(m,)`` (rad).

    Reference for the incremental arc of :func:`hull_add`: 2 pi minus the
    largest gap between circularly consecutive values.
    """
    s = np.sort(theta, axis=1)
    gaps = np.concatenate([np.diff(s, axis=1), (s[:, :1] + TWO_PI) - s[:, -1:]], axis=1)
    return TWO_PI - gaps.max(axis=1)


@dataclass(frozen=True)
class PartLabels:
    """One part's admissible labelings (rows), for the brute force.

    ``grasp_id (r,) i8``, ``perm (r,) i8``, ``quality (r,) f8`` (stored Q),
    ``features (r, 9) f8`` (docs/design.md §6 order, theta in (-pi, pi]); ``n_grasps``
    the part's FCGS row count (picks the pivot).
    """

    part_id: int
    n_grasps: int
    grasp_id: np.ndarray
    perm: np.ndarray
    quality: np.ndarray
    features: np.ndarray


@dataclass(frozen=True)
class Witness:
    """A solution: ``rows[i]`` is the labeling row chosen on part ``part_ids[i]``."""

    pivot_grasp: int
    score: float  # worst-part stored Q
    part_ids: tuple[int, ...]
    rows: tuple[int, ...]
    configuration: np.ndarray  # (9,) centre of the boxes' intersection


def pivot_index(parts: list[PartLabels]) -> int:
    """Index of the pivot part: fewest grasps, ties lowest part_id (docs/design.md §7)."""
    return min(range(len(parts)), key=lambda i: (parts[i].n_grasps, parts[i].part_id))


def brute_force(parts: list[PartLabels], tol) -> dict[int, Witness]:
    """Every pivot grasp that takes part in a solution, with its best witness.

    Exhaustive depth-first search, the reference for the SQL search: for each
    pivot labeling, candidates of the next part are tried in descending stored
    Q and pruned by the hull condition and by the best score found (branch and
    bound on the worst-part Q). The witness is the solution with the highest
    worst-part stored Q, ties the lexicographically smallest rows (in part
    order of ``parts`` with the pivot first). Small inputs only.
    """
    pi = pivot_index(parts)
    order = [pi] + [i for i in range(len(parts)) if i != pi]
    seq = [parts[i] for i in order]
    feats = [normalize_theta(p.features) for p in seq]
    by_q = [np.lexsort((np.arange(len(p.quality)), -p.quality)) for p in seq]
    out: dict[int, Witness] = {}
    for row in range(len(seq[0].grasp_id)):
        best = _best_chain(feats, seq, by_q, row, tol)
        if best is None:
            continue
        g = int(seq[0].grasp_id[row])
        if g in out and (out[g].score, _neg(out[g].rows)) >= (best[0], _neg(best[1])):
            continue
        lo, hi = feats[0][row:row + 1], feats[0][row:row + 1]
        for k in range(1, len(seq)):
            lo, hi, _ = hull_add(lo, hi, feats[k][best[1][k]:best[1][k] + 1], tol)
        out[g] = Witness(g, best[0], tuple(seq[k].part_id for k in range(len(seq))), best[1],
                         hull_centre(lo, hi)[0])
    return dict(sorted(out.items()))


def _neg(rows):
    return tuple(-r for r in rows)


def _best_chain(feats, seq, by_q, row, tol):
    """Best (score, rows) of all solutions through pivot labeling ``row``, or None."""
    best: list = [None]

    def visit(k, lo, hi, score, rows):
        if k == len(seq):
            cand = (score, tuple(rows))
            if best[0] is None or (cand[0], _neg(cand[1])) > (best[0][0], _neg(best[0][1])):
                best[0] = cand
            return
        idx = by_q[k]
        n = len(idx)
        lo2, hi2, ok = hull_add(np.repeat(lo, n, 0), np.repeat(hi, n, 0), feats[k][idx], tol)
        for j in np.flatnonzero(ok):
            s = min(score, float(seq[k].quality[idx[j]]))
            if best[0] is not None and s < best[0][0]:
                break  # descending Q: no later candidate can beat the best score
            visit(k + 1, lo2[j:j + 1], hi2[j:j + 1], s, rows + [int(idx[j])])

    x = feats[0][row:row + 1]
    visit(1, x, x, float(seq[0].quality[row]), [row])
    return best[0]


def scaled(features: np.ndarray, tol, normalized: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates ``(m, 9)`` in tolerances: gamma and phi over eps, ln d over ln(1 + eps_d), theta
    over eps_theta wrapped into [0, P), P = 2 pi / eps_theta; and the periods ``(9,)`` (0 where not
    periodic), as a periodic Chebyshev cKDTree takes them. Two vectors are within the tolerances
    (:func:`within`) iff they differ by at most 1 in every coordinate, up to rounding.
    ``normalized``: theta is already in (-pi, pi]."""
    f = features if normalized else normalize_theta(features)
    eps = eps_vector(tol)
    u = f / eps
    u[:, D] = np.log(f[:, D]) / eps[D]
    box = np.zeros(9)
    box[THETA] = TWO_PI / eps[THETA]
    u[:, THETA] = np.mod((f[:, THETA] + math.pi) / eps[THETA], box[THETA])
    u[:, THETA] = np.where(u[:, THETA] >= box[THETA], 0.0, u[:, THETA])
    return u, box


def nms_order(score: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Indices ``(m,)`` in suppression order: ``score`` descending, ties ``key`` (pivot grasp id) ascending."""
    return np.lexsort((np.asarray(key), -np.asarray(score, dtype=np.float64)))


def suppress(features: np.ndarray, score: np.ndarray, key: np.ndarray, tol) -> np.ndarray:
    """Non-maximum suppression of configurations ``features (m, 9)``.

    In :func:`nms_order` (``score (m,)`` descending, ties ``key (m,)`` ascending), each
    configuration not yet suppressed starts a design and suppresses every one still free that
    is within the tolerances of it (:func:`within`: ln d, angle differences, circular theta).
    Returns ``owner (m,) i8``: the index of the configuration that started each one's design
    (a starter owns itself). Compiled (engine._boxq.suppress): a packed box tree of the
    configurations in the scaled space (:func:`scaled`), each starter's box (half-width 1 + 1e-7
    tolerances) walked with every candidate checked by :func:`within`'s test, written in C
    operation for operation; each node counts its free configurations, so what is taken is
    not visited again. Memory O(m), no pair list.
    """
    from gripdesign.engine._boxq import suppress as box_suppress
    from gripdesign.engine.boxtree import BoxTree

    m = len(features)
    owner = np.full(m, -1, dtype=np.int64)
    if m == 0:
        return owner
    f = np.ascontiguousarray(normalize_theta(features), dtype=np.float64)
    u, box = scaled(f, tol)
    sc = np.asarray(score, dtype=np.float64)
    flat = BoxTree(u, box, sc).flat(f, sc)
    order = np.ascontiguousarray(nms_order(score, key), dtype=np.int64)
    eps = np.ascontiguousarray(eps_vector(tol))  # within's bounds (factor 1, no slack)
    box_suppress(flat, np.ascontiguousarray(np.log(f[:, D])), eps, TWO_PI, order, owner)
    return owner


@dataclass(frozen=True)
class Cover:
    """A smallest cover: ``chosen`` indices into the candidate list (rank order)."""

    chosen: tuple[int, ...]
    exact: bool
    lower_bound: int  # no cover has fewer sets
    ratio_bound: float  # chosen size <= ratio_bound x optimum (1.0 when exact)


def smallest_cover(masks: list[int], n_parts: int, exact_limit: int = 200_000) -> Cover | None:
    """Fewest candidates whose part masks (bit i = part i) cover all ``n_parts``.

    ``masks`` are in rank order (best first); among covers of the smallest size
    the lexicographically first by rank is chosen. Exact enumeration when the
    number of combinations to try stays below ``exact_limit``, otherwise greedy
    (at most H(k) times the optimum, k = the largest set's size). None when the
    union of all masks misses a part.
    """
    full = (1 << n_parts) - 1
    if n_parts == 0 or _union(masks) & full != full:
        return None
    keep = _undominated(masks)
    biggest = max(bin(masks[i]).count("1") for i in keep)
    lower = -(-n_parts // biggest)
    total = 0
    for size in range(1, len(keep) + 1):
        total += math.comb(len(keep), size)
        if total > exact_limit:
            break
        for combo in itertools.combinations(keep, size):
            if _union(masks[i] for i in combo) & full == full:
                return Cover(tuple(combo), True, size, 1.0)
    chosen, covered = [], 0
    while covered != full:
        gain = [bin(masks[i] & ~covered).count("1") for i in keep]
        best = keep[int(np.argmax(gain))]  # argmax: first best in rank order
        chosen.append(best)
        covered |= masks[best]
    harmonic = sum(1.0 / j for j in range(1, biggest + 1))
    return Cover(tuple(sorted(chosen)), False, lower, harmonic)


def _union(masks) -> int:
    out = 0
    for m in masks:
        out |= m
    return out


def _undominated(masks: list[int]) -> list[int]:
    """Indices of the first candidate per mask, dropping masks inside another kept mask."""
    seen: dict[int, int] = {}
    for i, m in enumerate(masks):
        if m and m not in seen:
            seen[m] = i
    uniq = sorted(seen.items(), key=lambda kv: kv[1])
    return [i for m, i in uniq if not any(m != o and m & o == m for o, _ in uniq)]
