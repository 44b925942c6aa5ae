"""Pair scans and force-closure tests of engine._qkernel (leaf numba functions), and the row layout.

The math is in engine.quality's docstring ("Force closure", "Pruning by the bound"). Only
engine._qkernel calls these functions, and numba's on-disk cache checks only the source file
of each compiled function: a caller in _qkernel keeps its compiled copy of a callee from here
after this file changes. So _qkernel pins this file's SHA-256 (_QSCAN_SHA256) and
tests/test_quality_kernel.py fails until it is updated, which edits _qkernel.py and so
recompiles every caller.
"""
from __future__ import annotations

import math

import numpy as np

from numba import njit

FC_EPS = 1e-9  # DESIGN.md: FC iff Q > 1e-9
_PREFILTER_SLACK = 1e-12  # necessary conditions reject only when violated by more than this
_SCAN_SLACK = 1e-9  # the vectorised pair scan is looser still, so it never rejects what prefilter passes
# planar_fc's 20 planes: three of the 6 planar wrenches, then the other three
_PLANES = np.array([list(t) + [x for x in range(6) if x not in t]
                    for t in ((i, j, k) for i in range(6) for j in range(i + 1, 6) for k in range(j + 1, 6))],
                   dtype=np.int64)
R, U = 0, 1  # rows of ru
TIP, EQ, EE, W1, W2 = 0, 1, 2, 3, 4  # rows of fv
QF, EF, FF, W1F, W2F = 0, 1, 2, 3, 4  # rows of ft
GEO, G, NF, W = 0, 5, 8, 9  # first rows in s3
VT, ED = 0, 8  # first rows in ss


@njit(cache=True, nogil=True)
def scan_limits(sin_a, span):
    """pair_scan's thresholds (normal, collinear, longest edge^2, shortest edge^2) in r units, each
    looser than prefilter's by a relative 1e-9 or more; span = (rho mm, max_span_mm, min_spacing_mm)."""
    rho = span[0]
    hi = np.inf if span[1] <= 0.0 else (span[1] / rho) ** 2 * (1.0 + _SCAN_SLACK)
    lo = -1.0 if span[2] <= 0.0 else (span[2] / rho) ** 2 * (1.0 - _SCAN_SLACK)
    return sin_a + _SCAN_SLACK, 0.5e-12, hi, lo


@njit(cache=True, nogil=True)
def pair_scan(i, j, rt, ut, lim, ok):
    """ok[k] (k > j): (i, j, k) passes a looser, branch-free (vectorised) copy of prefilter's normal,
    collinearity and gripper-limit tests. rt, ut: (3, n) r and u; lim: scan_limits(). The normal
    test |u . N| <= sin(alpha) |N| (N = d x e) gets the slack 1e-13 |d| |e|, far above the
    rounding of these products (~1e-15 |d| |e|): near-collinear triplets stay prefilter's call."""
    thr, coll, hi, lo = lim
    n = rt.shape[1]
    d0, d1, d2 = rt[0, j] - rt[0, i], rt[1, j] - rt[1, i], rt[2, j] - rt[2, i]
    ui0, ui1, ui2 = ut[0, i], ut[1, i], ut[2, i]
    uj0, uj1, uj2 = ut[0, j], ut[1, j], ut[2, j]
    ci0, ci1, ci2 = ui1 * d2 - ui2 * d1, ui2 * d0 - ui0 * d2, ui0 * d1 - ui1 * d0
    cj0, cj1, cj2 = uj1 * d2 - uj2 * d1, uj2 * d0 - uj0 * d2, uj0 * d1 - uj1 * d0
    l1 = d0 * d0 + d1 * d1 + d2 * d2
    for k in range(j + 1, n):
        e0, e1, e2 = rt[0, k] - rt[0, i], rt[1, k] - rt[1, i], rt[2, k] - rt[2, i]
        f0, f1, f2 = rt[0, k] - rt[0, j], rt[1, k] - rt[1, j], rt[2, k] - rt[2, j]
        n0, n1, n2 = d1 * e2 - d2 * e1, d2 * e0 - d0 * e2, d0 * e1 - d1 * e0
        nn = n0 * n0 + n1 * n1 + n2 * n2
        si = e0 * ci0 + e1 * ci1 + e2 * ci2
        sj = e0 * cj0 + e1 * cj1 + e2 * cj2
        sk = ut[0, k] * n0 + ut[1, k] * n1 + ut[2, k] * n2
        l2 = e0 * e0 + e1 * e1 + e2 * e2
        l3 = f0 * f0 + f1 * f1 + f2 * f2
        worst = max(abs(si), max(abs(sj), abs(sk)))
        nl = math.sqrt(nn)
        de = math.sqrt(l1 * l2)
        ok[k] = ((worst <= thr * nl + 1e-13 * de) & (nl > coll * de) & (max(l1, max(l2, l3)) <= hi)
                 & (min(l1, min(l2, l3)) >= lo))


@njit(cache=True, nogil=True, inline="always")
def _in_limits(tri, ru, span):
    """The triplet's edges lie within the gripper limits span = (rho mm, max_span_mm,
    min_spacing_mm; 0 = off), exactly (squared lengths in r units times rho^2)."""
    if span[1] <= 0.0 and span[2] <= 0.0:
        return True
    a, b, c = tri[0], tri[1], tri[2]
    l1 = _sq(ru, a, b)
    l2 = _sq(ru, a, c)
    l3 = _sq(ru, b, c)
    rho = span[0]
    if span[1] > 0.0 and max(l1, max(l2, l3)) * rho * rho > span[1] * span[1]:
        return False
    return not (span[2] > 0.0 and min(l1, min(l2, l3)) * rho * rho < span[2] * span[2])


@njit(cache=True, nogil=True, inline="always")
def _sq(ru, a, b):
    d0, d1, d2 = ru[b, R, 0] - ru[a, R, 0], ru[b, R, 1] - ru[a, R, 1], ru[b, R, 2] - ru[a, R, 2]
    return d0 * d0 + d1 * d1 + d2 * d2


@njit(cache=True, nogil=True, inline="always")
def prefilter(tri, ru, fv, sin_a, span, s3):
    """DESIGN.md's necessary conditions for force closure as a margin: the smallest of
    sin(alpha) - |u_i . n_f| and the straddle margins max_k f_ik . n_f, -min_k f_ik . n_f (< 0: not
    FC; -inf: collinear, or outside the gripper limits span = (rho, max_span_mm, min_spacing_mm),
    0 = off). Writes n_f = unit((r_1 - r_0) x (r_2 - r_0)) to s3[NF]."""
    a, b, c = tri[0], tri[1], tri[2]
    d10, d11, d12 = ru[b, R, 0] - ru[a, R, 0], ru[b, R, 1] - ru[a, R, 1], ru[b, R, 2] - ru[a, R, 2]
    d20, d21, d22 = ru[c, R, 0] - ru[a, R, 0], ru[c, R, 1] - ru[a, R, 1], ru[c, R, 2] - ru[a, R, 2]
    l1 = d10 * d10 + d11 * d11 + d12 * d12
    l2 = d20 * d20 + d21 * d21 + d22 * d22
    if not _in_limits(tri, ru, span):
        return -np.inf
    n0, n1, n2 = d11 * d22 - d12 * d21, d12 * d20 - d10 * d22, d10 * d21 - d11 * d20
    nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if nn <= 1e-12 * math.sqrt(l1 * l2):
        return -np.inf
    n0, n1, n2 = n0 / nn, n1 / nn, n2 / nn
    s3[NF, 0], s3[NF, 1], s3[NF, 2] = n0, n1, n2
    margin = np.inf
    for q in range(3):
        cq = tri[q]
        un = ru[cq, U, 0] * n0 + ru[cq, U, 1] * n1 + ru[cq, U, 2] * n2
        margin = min(margin, sin_a - abs(un))
        if margin < -_PREFILTER_SLACK:
            return margin
        hi = -np.inf
        lo = np.inf
        for k in range(fv.shape[2]):
            v = fv[cq, TIP, k, 0] * n0 + fv[cq, TIP, k, 1] * n1 + fv[cq, TIP, k, 2] * n2
            hi = max(hi, v)
            lo = min(lo, v)
        margin = min(margin, min(hi, -lo))
        if margin < -_PREFILTER_SLACK:
            return margin
    return margin


@njit(cache=True, nogil=True, inline="always")
def _sections(tri, ru, fv, s3):
    """The planar wrenches (f_x, f_y, p x f) about the centroid of the in-plane pyramid sections, in
    the frame ex = unit(r1 - r0), ey = n_f x ex, into s3[W:W+6]: how many (6 when each pyramid
    crosses the plane in two edges), -1 on more."""
    s = fv.shape[2]
    t0, t1, t2 = tri[0], tri[1], tri[2]
    nf0, nf1, nf2 = s3[NF, 0], s3[NF, 1], s3[NF, 2]
    ex0, ex1, ex2 = ru[t1, R, 0] - ru[t0, R, 0], ru[t1, R, 1] - ru[t0, R, 1], ru[t1, R, 2] - ru[t0, R, 2]
    ln = math.sqrt(ex0 * ex0 + ex1 * ex1 + ex2 * ex2)
    ex0, ex1, ex2 = ex0 / ln, ex1 / ln, ex2 / ln
    ey0, ey1, ey2 = nf1 * ex2 - nf2 * ex1, nf2 * ex0 - nf0 * ex2, nf0 * ex1 - nf1 * ex0
    nw = 0
    for c in range(3):
        cc = tri[c]
        q0 = ru[cc, R, 0] - (ru[t0, R, 0] + ru[t1, R, 0] + ru[t2, R, 0]) / 3.0
        q1 = ru[cc, R, 1] - (ru[t0, R, 1] + ru[t1, R, 1] + ru[t2, R, 1]) / 3.0
        q2 = ru[cc, R, 2] - (ru[t0, R, 2] + ru[t1, R, 2] + ru[t2, R, 2]) / 3.0
        px, py = q0 * ex0 + q1 * ex1 + q2 * ex2, q0 * ey0 + q1 * ey1 + q2 * ey2
        vb = fv[cc, TIP, 0, 0] * nf0 + fv[cc, TIP, 0, 1] * nf1 + fv[cc, TIP, 0, 2] * nf2
        for k in range(s):
            kn = (k + 1) % s
            va = vb
            vb = fv[cc, TIP, kn, 0] * nf0 + fv[cc, TIP, kn, 1] * nf1 + fv[cc, TIP, kn, 2] * nf2
            if (va > 0.0) != (vb > 0.0):
                if nw >= 6 or nw >= 2 * (c + 1):
                    return -1
                t = va / (va - vb)
                f0 = fv[cc, TIP, k, 0] + t * (fv[cc, TIP, kn, 0] - fv[cc, TIP, k, 0])
                f1 = fv[cc, TIP, k, 1] + t * (fv[cc, TIP, kn, 1] - fv[cc, TIP, k, 1])
                f2 = fv[cc, TIP, k, 2] + t * (fv[cc, TIP, kn, 2] - fv[cc, TIP, k, 2])
                fx, fy = f0 * ex0 + f1 * ex1 + f2 * ex2, f0 * ey0 + f1 * ey1 + f2 * ey2
                s3[W + nw, 0], s3[W + nw, 1], s3[W + nw, 2] = fx, fy, px * fy - py * fx
                nw += 1
    return nw


@njit(cache=True, nogil=True, inline="always")
def planar_fc(tri, ru, fv, s3, robust):
    """Planar force closure of the in-plane sections (two rays per pyramid, _sections), robustly.

    The margin is min over the planes through 3 of the 6 planar wrenches of min(h(n), h(-n)) / |n|
    (> 0 iff the origin is strictly inside their hull; |n| < 1e-14 skipped). Returns +1 / -1 when it
    is above robust / below -robust (or the sections are not 6), else 0; no square roots.
    """
    if _sections(tri, ru, fv, s3) < 6:
        return -1
    r2 = robust * robust
    positive = True
    for p in range(20):
        i, j, k = _PLANES[p, 0], _PLANES[p, 1], _PLANES[p, 2]
        a0, a1, a2 = s3[W + j, 0] - s3[W + i, 0], s3[W + j, 1] - s3[W + i, 1], s3[W + j, 2] - s3[W + i, 2]
        b0, b1, b2 = s3[W + k, 0] - s3[W + i, 0], s3[W + k, 1] - s3[W + i, 1], s3[W + k, 2] - s3[W + i, 2]
        n0, n1, n2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
        nn = n0 * n0 + n1 * n1 + n2 * n2
        if nn < 1e-28:
            continue
        hmax = n0 * s3[W + i, 0] + n1 * s3[W + i, 1] + n2 * s3[W + i, 2]  # the plane's three points
        hmin = hmax
        for o in range(3, 6):
            q = _PLANES[p, o]
            v = n0 * s3[W + q, 0] + n1 * s3[W + q, 1] + n2 * s3[W + q, 2]
            hmax = max(hmax, v)
            hmin = min(hmin, v)
        m = min(hmax, -hmin)
        if m < 0.0 and m * m > r2 * nn:
            return -1
        if not (m > 0.0 and m * m > r2 * nn):
            positive = False
    return 1 if positive else 0


@njit(cache=True, nogil=True)
def pair_scan_q(i, j, rt, ut, lim, tq, ok):
    """ok[k] (k > j): (i, j, k) may have Q > q (engine.quality, "Pruning by the bound"): for each
    contact c, sin(alpha) |N x u_c| - cos(alpha) |N . u_c| >= tq |e_c| (N = d x e, e_c the edge
    opposite c), looser by 1e-13 |d| |e| than exact arithmetic (the terms are well conditioned:
    |N x u| is not formed as a difference); plus pair_scan's collinearity and gripper limits.
    tq = q (1 - 1e-9). Vectorised, branch-free."""
    sin_a, coll, hi, lo = lim  # sin(alpha) + 1e-9: looser
    cos_a = math.sqrt(1.0 - sin_a * sin_a)
    n = rt.shape[1]
    d0, d1, d2 = rt[0, j] - rt[0, i], rt[1, j] - rt[1, i], rt[2, j] - rt[2, i]
    l1 = d0 * d0 + d1 * d1 + d2 * d2
    tk = tq * math.sqrt(l1)
    for k in range(j + 1, n):
        e0, e1, e2 = rt[0, k] - rt[0, i], rt[1, k] - rt[1, i], rt[2, k] - rt[2, i]
        f0, f1, f2 = rt[0, k] - rt[0, j], rt[1, k] - rt[1, j], rt[2, k] - rt[2, j]
        n0, n1, n2 = d1 * e2 - d2 * e1, d2 * e0 - d0 * e2, d0 * e1 - d1 * e0
        l2 = e0 * e0 + e1 * e1 + e2 * e2
        l3 = f0 * f0 + f1 * f1 + f2 * f2
        nl = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        de = math.sqrt(l1 * l2)
        slack = 1e-13 * de
        mi = _cone_slack(n0, n1, n2, ut[0, i], ut[1, i], ut[2, i], sin_a, cos_a) - tq * math.sqrt(l3)
        mj = _cone_slack(n0, n1, n2, ut[0, j], ut[1, j], ut[2, j], sin_a, cos_a) - tq * math.sqrt(l2)
        mk = _cone_slack(n0, n1, n2, ut[0, k], ut[1, k], ut[2, k], sin_a, cos_a) - tk
        ok[k] = ((min(mi, min(mj, mk)) >= -slack) & (nl > coll * de) & (max(l1, max(l2, l3)) <= hi)
                 & (min(l1, min(l2, l3)) >= lo))


@njit(cache=True, nogil=True, inline="always")
def _cone_slack(n0, n1, n2, u0, u1, u2, sin_a, cos_a):
    """|N| sin(alpha - beta) for a unit u at angle beta = asin(|u . N| / |N|) out of the plane
    normal to N (can be < 0): sin(alpha) |N x u| - cos(alpha) |N . u|."""
    c0, c1, c2 = n1 * u2 - n2 * u1, n2 * u0 - n0 * u2, n0 * u1 - n1 * u0
    return sin_a * math.sqrt(c0 * c0 + c1 * c1 + c2 * c2) - cos_a * abs(n0 * u0 + n1 * u1 + n2 * u2)
