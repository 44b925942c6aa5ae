"""The paper's 9-D feature vector of a contact triplet, its canonical and admissible labelings.

docs/design.md §6, "The feature vector" (Sintov & Shapiro, section III): for a labeling
(p1, p2, p3) of the three contacts,
``e = (gamma1, gamma2, d, phi1, phi2, phi3, theta1, theta2, theta3)`` with
gamma1 the angle at p1 between p2-p1 and p3-p1, gamma2 the angle at p2 between
p1-p2 and p3-p2, d = |p2-p1|, n_f = unit((p2-p1) x (p3-p1)),
phi_i = arccos(u_i . n_f) in [0, pi], a_1 = unit(p2-p1), a_2 = unit(p3-p2),
a_3 = unit(p1-p3), theta_i = atan2(n_f . (a_i x u_i), a_i . u_i) in (-pi, pi]
(0 when u_i is perpendicular to the plane), u_i = -n_i the inward normal.

Canonical labeling: |p1p2| >= |p2p3| >= |p3p1|, ties within a relative 1e-9
(x (1 + 1e-9) >= y counts as x >= y) going to the lexicographically smallest
feature vector, and exact ties of the vector to the smallest (c1, c2, c3).
Admissible labelings (eps): |p1p2| (1 + eps) >= |p2p3| and |p2p3| (1 + eps) >= |p3p1|.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripdesign.engine.vectors import cross

FEATURE_NAMES = ("gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3")
TIE_EPS = 1e-9
# The six labelings of a triplet (a, b, c) as index orders; PERMS[0] is the identity.
PERMS = np.array([[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]], dtype=np.int64)
_PERP_EPS = 1e-12  # |u x n_f| below this: u is perpendicular to the plane, theta = 0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between vectors a and b (..., 3), radians in [0, pi], via atan2 for accuracy."""
    return np.arctan2(np.linalg.norm(cross(a, b), axis=-1), np.einsum("...j,...j->...", a, b))


def features_of(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Feature vectors of labeled triplets.

    p: (..., 3, 3) contact points (p1, p2, p3), mm, any common frame;
    u: (..., 3, 3) inward unit normals u_i = -n_i in the same frame.
    Returns (..., 9) float64: gamma1, gamma2 (rad), d (mm), phi1..3 (rad), theta1..3 (rad).
    """
    p1, p2, p3 = p[..., 0, :], p[..., 1, :], p[..., 2, :]
    e12, e23, e31 = p2 - p1, p3 - p2, p1 - p3
    gamma1 = _angle(e12, -e31)
    gamma2 = _angle(-e12, e23)
    d = np.linalg.norm(e12, axis=-1)
    nf = _unit(cross(e12, -e31))
    a = np.stack([_unit(e12), _unit(e23), _unit(e31)], axis=-2)  # (..., 3, 3)
    nfb = nf[..., None, :]
    un = np.einsum("...ij,...ij->...i", u, np.broadcast_to(nfb, u.shape))
    perp = np.linalg.norm(cross(u, nfb), axis=-1)
    phi = np.arctan2(perp, un)
    b = cross(np.broadcast_to(nfb, a.shape), a)  # n_f x a_i, so n_f . (a_i x u_i) = u_i . b_i
    theta = np.arctan2(np.einsum("...ij,...ij->...i", u, b), np.einsum("...ij,...ij->...i", u, a))
    theta = np.where(perp < _PERP_EPS, 0.0, theta)
    theta = np.where(theta <= -np.pi, np.pi, theta)
    return np.concatenate([gamma1[..., None], gamma2[..., None], d[..., None], phi, theta], axis=-1)


# EDGES[q] = which identity edge (0: ab, 1: bc, 2: ca) is edge q (p1p2, p2p3, p3p1) of labeling PERMS[q]
_PAIR = {frozenset((0, 1)): 0, frozenset((1, 2)): 1, frozenset((0, 2)): 2}
EDGES = np.array([[_PAIR[frozenset((int(p[a]), int(p[(a + 1) % 3])))] for a in range(3)] for p in PERMS])
_CHUNK = 1 << 18
PASS = 8192  # grasps per pass of grasp_rows (its temporaries stay in the CPU caches)


def _perm_lengths(points: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Edge lengths (k, 6, 3) = |p1p2|, |p2p3|, |p3p1| of every labeling PERMS of triplets ids (k, 3)."""
    p = points[ids]
    ident = np.linalg.norm(p[:, [1, 2, 0], :] - p, axis=-1)  # |ab|, |bc|, |ca|
    return ident[:, EDGES]


def _edge_order_ok(lengths: np.ndarray, eps: float) -> np.ndarray:
    """|p1p2| (1 + eps) >= |p2p3| and |p2p3| (1 + eps) >= |p3p1|, for lengths (..., 3)."""
    l12, l23, l31 = lengths[..., 0], lengths[..., 1], lengths[..., 2]
    return (l12 * (1.0 + eps) >= l23) & (l23 * (1.0 + eps) >= l31)


def _labeled(points, normals, ids):
    """Features (..., 9) of labeled triplets ids (..., 3)."""
    return features_of(points[ids], -normals[ids])


def _lex_first(feat: np.ndarray, ids: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Index (k,) of the lexicographically smallest valid labeling (features, then ids)."""
    keys = np.concatenate([feat, ids.astype(np.float64)], axis=-1)  # (k, 6, 12)
    best = np.argmax(valid, axis=1)
    rows = np.arange(len(keys))
    for c in range(6):
        kb, kc = keys[rows, best], keys[:, c]
        diff = kc != kb
        first = np.argmax(diff, axis=1)
        smaller = diff.any(axis=1) & (kc[rows, first] < kb[rows, first])
        best = np.where(valid[:, c] & smaller, c, best)
    return best


def _canonical_chunk(points, normals, triplets):
    ids = triplets[:, PERMS]  # (k, 6, 3)
    valid = _edge_order_ok(_perm_lengths(points, triplets), TIE_EPS)
    best = np.argmax(valid, axis=1)
    tied = valid.sum(axis=1) > 1  # near-isosceles: compare the candidates' vectors
    if tied.any():
        t = np.nonzero(tied)[0]
        best[t] = _lex_first(_labeled(points, normals, ids[t]), ids[t], valid[t])
    labels = ids[np.arange(len(ids)), best]
    return labels, _labeled(points, normals, labels)


def canonical_features(points: np.ndarray, normals: np.ndarray, triplets: np.ndarray):
    """Canonical labeling and feature vector of each triplet.

    points: (n, 3) contact points, mm; normals: (n, 3) outward unit normals;
    triplets: (k, 3) contact ids. Returns labels (k, 3) int32 (contact ids as
    c1, c2, c3) and features (k, 9) float64 (FEATURE_NAMES order). Only
    near-tied triangles (edges within 1e-9) compare candidate vectors.
    """
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    triplets = np.asarray(triplets, dtype=np.int64).reshape(-1, 3)
    labels, feats = np.empty((len(triplets), 3), dtype=np.int32), np.empty((len(triplets), 9))
    for lo in range(0, len(triplets), _CHUNK):
        lab, f = _canonical_chunk(points, normals, triplets[lo:lo + _CHUNK])
        labels[lo:lo + len(lab)], feats[lo:lo + len(lab)] = lab, f
    return labels, feats


def labelings(points: np.ndarray, normals: np.ndarray, triplets: np.ndarray, margin: float, canonical=None):
    """Every labeling admissible within the relative edge tolerance ``margin``.

    Returns (grasp (r,) int64 row index into triplets, perm (r,) int8 index into
    PERMS applied to the canonical labels, labels (r, 3) int32, features (r, 9),
    lengths (r, 3) = |p1p2|, |p2p3|, |p3p1| mm); rows ordered by grasp then perm;
    perm 0 (the canonical labeling) is always present. canonical: canonical_features() of
    the same triplets when the caller has it (then not computed again; perm 0 rows take its
    features, the same numbers features_of gives them).
    """
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    canon, cfeat = canonical if canonical is not None else canonical_features(points, normals, triplets)
    canon = canon.astype(np.int64)
    out = ([], [], [], [], [])
    for lo in range(0, len(canon), _CHUNK):
        c = canon[lo:lo + _CHUNK]
        lengths = _perm_lengths(points, c)
        ok = _edge_order_ok(lengths, margin)
        ok[:, 0] = True
        grasp, perm = np.nonzero(ok)
        ids = c[grasp][np.arange(len(grasp))[:, None], PERMS[perm]]
        feats = np.empty((len(grasp), 9))
        other = perm != 0
        feats[~other] = cfeat[lo:lo + _CHUNK]  # one perm-0 row per grasp, in grasp order
        feats[other] = _labeled(points, normals, ids[other])
        for lst, val in zip(out, (grasp + lo, perm.astype(np.int8), ids.astype(np.int32), feats,
                                  lengths[grasp, perm])):
            lst.append(val)
    if not out[0]:
        z = np.empty(0, dtype=np.int64)
        return z, z.astype(np.int8), np.empty((0, 3), np.int32), np.empty((0, 9)), np.empty((0, 3))
    return tuple(np.concatenate(x) for x in out)


@dataclass(frozen=True)
class GraspRows:
    """The rows of kept grasps (k of them): canonical labels (k, 3) int32 and features (k, 9);
    their admissible labelings (r rows, by grasp then perm, perm 0 first): grasp (r,) int64 index
    into the triplets, perm (r,) int8 into PERMS, labels (r, 3) int32, features (r, 9), lengths
    (r, 3) mm (as labelings()); canonical (k,) int64: each grasp's perm-0 row; keys: (r, ...)
    the caller's keys of the labelings' features (grasp_rows' keys argument), or None."""

    labels: np.ndarray
    features: np.ndarray
    grasp: np.ndarray
    perm: np.ndarray
    lab: np.ndarray
    lfeat: np.ndarray
    lengths: np.ndarray
    canonical: np.ndarray
    keys: np.ndarray | None = None


def grasp_rows(points: np.ndarray, normals: np.ndarray, triplets: np.ndarray, margin: float,
               keys=None) -> GraspRows:
    """canonical_features() and labelings() of triplets (k, 3) at once, PASS grasps at a time.

    The same numpy operations on the same values as those two (so the same bits; the tests hold
    them side by side), arranged so that a pass's temporaries stay in the CPU caches (~3x
    faster): points (n, 3) mm; normals (n, 3) outward unit; margin: the labelings' relative edge
    tolerance; keys: a function of a pass's labelings features (r, 9) -> (r, ...) array (an
    elementwise one, e.g. the grid cells), applied pass by pass, or None.
    """
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    triplets = np.asarray(triplets, dtype=np.int64).reshape(-1, 3)
    parts = [_rows_pass(points, normals, triplets[lo:lo + PASS], margin, lo, keys)
             for lo in range(0, len(triplets), PASS)]
    if not parts:
        parts = [_rows_pass(points, normals, triplets, margin, 0, keys)]
    canon, grasp, perm, lab, lfeat, lengths, cells = (np.concatenate(x) if x[0] is not None else None
                                                      for x in zip(*parts))
    first = np.flatnonzero(perm == 0)  # perm 0 is each grasp's first row
    return GraspRows(canon.astype(np.int32), lfeat[first], grasp, perm, lab, lfeat, lengths, first, cells)


def _rows_pass(points, normals, tris, margin, offset, keys):
    """One pass of grasp_rows: (canonical labels, grasp + offset, perm, labels, features, lengths, keys).

    The labelings' lengths are the identity lengths rearranged (the same edge vectors up to an
    exact sign, so the same norms, as labelings() computes them from the canonical labels)."""
    ids = tris[:, PERMS]
    ident = _perm_lengths(points, tris)  # (k, 6, 3): lengths of every labeling of the triplet as given
    valid = _edge_order_ok(ident, TIE_EPS)
    best = np.argmax(valid, axis=1)
    tied = valid.sum(axis=1) > 1
    if tied.any():
        t = np.nonzero(tied)[0]
        best[t] = _lex_first(_labeled(points, normals, ids[t]), ids[t], valid[t])
    rows = np.arange(len(ids))
    canon = ids[rows, best]
    lengths = ident[rows, best][:, EDGES]  # the canonical labeling's edges, for each of its labelings
    ok = _edge_order_ok(lengths, margin)
    ok[:, 0] = True
    grasp, perm = np.nonzero(ok)
    lab = canon[grasp][np.arange(len(grasp))[:, None], PERMS[perm]]
    feats = _labeled(points, normals, lab)
    return (canon, grasp + offset, perm.astype(np.int8), lab.astype(np.int32), feats, lengths[grasp, perm],
            None if keys is None else keys(feats))
