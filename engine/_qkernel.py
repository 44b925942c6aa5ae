"""The compiled kernel of engine.quality: candidate facets, remembered candidates, triplet loops.

The math (candidates, facet test, force-closure rules and their proofs, array layout) is
in engine.quality's docstring. The kernel's numba code lives in this module and in its leaf
engine._qscan (pair scans, force-closure tests, the layout constants): numba's on-disk cache
checks only the source file of each function, so a compiled caller here would keep stale
copies of _qscan's functions after they change; _QSCAN_SHA256 pins that file (a test checks
it), so changing it means editing this file too, which recompiles the callers.
Rows of the layout: ru (n,2,3) R, U; fv (n,5,s,3) TIP, EQ, EE, W1, W2; ft (n,5,s,s) QF,
EF, FF, W1F, W2F; ck (n,s,8); scratch s3 (16,3) GEO (5 rows), G (3), NF, W (6),
ss (20,s) VT (7), ED (12) and tri (SCRATCH_INTS,) int64: the triplet, STOP (the index of the
candidate where the loop last stopped), CALLS, HINTS (remembered candidates, -1 = none), and
per position of that list TRIED and HITS (_hinted).
Candidate index: (cc s + ke) s + kv for polygon + edge + vertex, 6 s^2 + (e0 s + e1) s + e2
for edge + edge + edge.
"""
from __future__ import annotations

import math

import numpy as np

from llvmlite import ir as _llvm_ir
from numba import carray, njit, types
from numba.extending import intrinsic

from gripdesign.engine._qscan import (  # noqa: F401  (some only re-exported, for engine.quality and the tests)
    ED, EE, EF, EQ, FC_EPS, FF, G, GEO, NF, QF, R, TIP, U, VT, W, W1, W1F, W2, W2F, _PREFILTER_SLACK, _SCAN_SLACK,
    _in_limits, pair_scan, pair_scan_q, planar_fc, prefilter, scan_limits)

# sha256 of engine/_qscan.py (module docstring; tests/test_quality_kernel.py checks it)
_QSCAN_SHA256 = "d2b6e1fcd81f39ddba71c456751d603a01284a85f05f686a46fd42f181427a26"


@intrinsic
def _address_as_voidptr(typingctx, address):
    """The integer address as a void pointer (numba.carray's documented pointer argument)."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], _llvm_ir.IntType(8).as_pointer())

    return types.voidptr(address), codegen


@njit(cache=True, nogil=True, inline="always")
def raw_view(a):
    """A view of C-contiguous a without a reference count (numba.carray over its data).

    Only ever take it of an argument held by the Python caller, which keeps a alive.
    """
    return carray(_address_as_voidptr(a.ctypes.data), a.shape, a.dtype)


_FACET_TOL = 1e-10  # relative slack of the facet test (see the module docstring)
_ROBUST = 1e-7  # margins above this let the planar criterion decide FC without the full candidate loop
_NO_SPAN = (1.0, 0.0, 0.0)  # (rho, max_span_mm, min_spacing_mm): gripper limits off
_NHINT = 16  # remembered candidates (engine.quality, "Remembered candidates")
_HINT_SLACK = 1e-12  # a remembered candidate decides only below stop (1 - this)
_PROBE, _HALVE = 64, 1024  # every _PROBE-th call tries every position; the counts halve at _HALVE
STOP, CALLS, HINTS = 3, 4, 5  # entries of tri after the triplet; then TRIED, HITS
TRIED, HITS = HINTS + _NHINT, HINTS + 2 * _NHINT
SCRATCH_INTS = HINTS + 3 * _NHINT  # the length of tri


@njit(cache=True, nogil=True, inline="always")
def _dv(a, c, row, k, d0, d1, d2):
    """a[c, row, k] . d for the 4-D face-vector array fv."""
    return a[c, row, k, 0] * d0 + a[c, row, k, 1] * d1 + a[c, row, k, 2] * d2


@njit(cache=True, nogil=True, inline="always")
def _du(ru, c, row, d0, d1, d2):
    """ru[c, row] . d."""
    return ru[c, row, 0] * d0 + ru[c, row, 1] * d1 + ru[c, row, 2] * d2


@njit(cache=True, nogil=True, inline="always")
def _dr(ru, a, b):
    """r_a - r_b as three scalars."""
    return ru[a, R, 0] - ru[b, R, 0], ru[a, R, 1] - ru[b, R, 1], ru[a, R, 2] - ru[b, R, 2]


@njit(cache=True, nogil=True)
def _geometry(tri, ru, s3):
    """Fill s3[GEO:GEO+5] for triplet tri: N = d01 x d02, M = N x d01, (1/|N|^2, 1/|M|^2, 0), d01, d02."""
    d0, d1, d2 = _dr(ru, tri[0], tri[1])
    e0, e1, e2 = _dr(ru, tri[0], tri[2])
    n0, n1, n2 = d1 * e2 - d2 * e1, d2 * e0 - d0 * e2, d0 * e1 - d1 * e0
    m0, m1, m2 = n1 * d2 - n2 * d1, n2 * d0 - n0 * d2, n0 * d1 - n1 * d0
    s3[GEO, 0], s3[GEO, 1], s3[GEO, 2] = n0, n1, n2
    s3[GEO + 1, 0], s3[GEO + 1, 1], s3[GEO + 1, 2] = m0, m1, m2
    s3[GEO + 2, 0], s3[GEO + 2, 1] = 1.0 / (n0 * n0 + n1 * n1 + n2 * n2), 1.0 / (m0 * m0 + m1 * m1 + m2 * m2)
    s3[GEO + 3, 0], s3[GEO + 3, 1], s3[GEO + 3, 2] = d0, d1, d2
    s3[GEO + 4, 0], s3[GEO + 4, 1], s3[GEO + 4, 2] = e0, e1, e2


@njit(cache=True, nogil=True, inline="always")
def _a_norm2(tri, ru, s3):
    """|a|^2 of the direction whose per-contact normals g are rows G..G+2 of s3.

    a_t is recovered from g0 - g1 = a_t x d01 and g0 - g2 = a_t x d02 in the basis
    (d01, d02, N) of _geometry; a_f = g0 - a_t x r0.
    """
    x = y = z = 0.0
    for c in range(3):
        x += (s3[G, c] - s3[G + 2, c]) * s3[GEO, c]
        y -= (s3[G, c] - s3[G + 1, c]) * s3[GEO, c]
        z += (s3[G, c] - s3[G + 1, c]) * s3[GEO + 1, c]
    x *= s3[GEO + 2, 0]
    y *= s3[GEO + 2, 0]
    z *= s3[GEO + 2, 1]
    at0 = x * s3[GEO + 3, 0] + y * s3[GEO + 4, 0] + z * s3[GEO, 0]
    at1 = x * s3[GEO + 3, 1] + y * s3[GEO + 4, 1] + z * s3[GEO, 1]
    at2 = x * s3[GEO + 3, 2] + y * s3[GEO + 4, 2] + z * s3[GEO, 2]
    t0 = tri[0]
    af0 = s3[G, 0] - (at1 * ru[t0, R, 2] - at2 * ru[t0, R, 1])
    af1 = s3[G, 1] - (at2 * ru[t0, R, 0] - at0 * ru[t0, R, 2])
    af2 = s3[G, 2] - (at0 * ru[t0, R, 1] - at1 * ru[t0, R, 0])
    return af0 * af0 + af1 * af1 + af2 * af2 + at0 * at0 + at1 * at1 + at2 * at2


@njit(cache=True, nogil=True, inline="always")
def _lower(best, num, n2):
    """min(best, num / sqrt(n2)), the square root taken only when the candidate can win; a
    degenerate direction (n2 not in (0, inf)) is ignored."""
    if not n2 > 0.0 or not n2 < np.inf:
        return best
    if num <= 0.0 or best == np.inf or (best > 0.0 and num * num < best * best * n2):
        return min(best, num / math.sqrt(n2))
    return best


@njit(cache=True, nogil=True, inline="always")
def _poly_poly(tri, ru, fv, p):
    """v of polygon + polygon candidate p (0..2): zero moment about the line through contacts p, p+1."""
    s = fv.shape[2]
    a, b, kk = tri[p], tri[(p + 1) % 3], tri[(p + 2) % 3]
    d0, d1, d2 = _dr(ru, b, a)
    e0, e1, e2 = _dr(ru, kk, a)
    gk0, gk1, gk2 = d1 * e2 - d2 * e1, d2 * e0 - d0 * e2, d0 * e1 - d1 * e0
    f0 = ru[a, R, 1] * d2 - ru[a, R, 2] * d1
    f1 = ru[a, R, 2] * d0 - ru[a, R, 0] * d2
    f2 = ru[a, R, 0] * d1 - ru[a, R, 1] * d0
    norm = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2 + d0 * d0 + d1 * d1 + d2 * d2)
    hmax = 0.0
    hmin = 0.0
    for k in range(s):
        v = _dv(fv, kk, TIP, k, gk0, gk1, gk2)
        hmax = max(hmax, v)
        hmin = min(hmin, v)
    return min(hmax, -hmin) / norm


@njit(cache=True, nogil=True, inline="always")
def _pev_roles(tri, cc):
    """(pp, pe, pv, P, E, V): positions in tri and contact ids of the polygon, edge and vertex
    contacts of role assignment cc = 2 pp + eo."""
    pp, eo = cc // 2, cc % 2
    pe, pv = (pp + 1 + eo) % 3, (pp + 2 - eo) % 3
    return pp, pe, pv, tri[pp], tri[pe], tri[pv]


@njit(cache=True, nogil=True, inline="always")
def _pev_null(a0, a1, b0, b2, b3, c0, c1, c2, c3, m23):
    """Null vector (lambda, mu, nu1, nu2) of rows [a0, a1, 0, 0], [b0, 0, b2, b3], [c0, c1, c2, c3].

    The signed 3x3 minors with the structural zeros dropped (same values as the full formula).
    """
    m02 = b0 * c2 - b2 * c0
    m03 = b0 * c3 - b3 * c0
    m12 = -(b2 * c1)
    m13 = -(b3 * c1)
    return a1 * m23, -(a0 * m23), a0 * m13 - a1 * m03, -(a0 * m12 - a1 * m02)


@njit(cache=True, nogil=True, inline="always")
def _pev_g(tri, ru, fv, s3, cos_a, cc, ke, kv, lam, mu, nu1, nu2):
    """Write the per-contact normals g of the polygon + edge + vertex hyperplane with null vector
    (lam, mu, nu1, nu2) to s3[G:G+3]; return |a|^2 (its offset is b = lam cos(alpha))."""
    pp, pe, pv, cp, ce, cv = _pev_roles(tri, cc)
    lc = lam * cos_a
    for x in range(3):
        s3[G + pp, x] = lam * ru[cp, U, x]
        s3[G + pe, x] = lc * fv[ce, EQ, ke, x] + mu * fv[ce, EE, ke, x]
        s3[G + pv, x] = lc * fv[cv, TIP, kv, x] + nu1 * fv[cv, W1, kv, x] + nu2 * fv[cv, W2, kv, x]
    return _a_norm2(tri, ru, s3)


@njit(cache=True, nogil=True, inline="always")
def _pev_h(tri, ft, cc, ke, kv, lc, mu, nu1, nu2):
    """min(h(a), h(-a)) over all 3s tips for that hyperplane (b = lc); used when _side is 0."""
    s = ft.shape[2]
    pp, pe, pv, cp, ce, cv = _pev_roles(tri, cc)
    hmax = lc
    hmin = lc
    for k in range(s):
        v = lc * ft[ce, QF, ke, k] + mu * ft[ce, EF, ke, k]
        hmax = max(hmax, v)
        hmin = min(hmin, v)
        v = lc * ft[cv, FF, kv, k] + nu1 * ft[cv, W1F, kv, k] + nu2 * ft[cv, W2F, kv, k]
        hmax = max(hmax, v)
        hmin = min(hmin, v)
    return min(hmax, -hmin)


@njit(cache=True, nogil=True, inline="always")
def _side(d0, d1, d2, tol):
    """+1 / -1 when the three facet-test values are all strictly below / above -tol / tol, else 0."""
    if d0 < -tol and d1 < -tol and d2 < -tol:
        return 1.0
    if d0 > tol and d1 > tol and d2 > tol:
        return -1.0
    return 0.0


@njit(cache=True, nogil=True, inline="always")
def _pev_one(tri, ru, fv, ft, ck, cos_a, s3, cc, ke, kv):
    """v of the one polygon + edge + vertex candidate (cc, ke, kv), inf when no facet: _pev_loop's
    arithmetic for it, operation for operation, so the same bits (tests/test_pruning.py)."""
    pp, pe, pv, cp, ce, cv = _pev_roles(tri, cc)
    p0, p1, p2 = _dr(ru, cp, cv)
    e0, e1, e2 = _dr(ru, ce, cv)
    q0, q1, q2 = _dr(ru, cp, ce)
    w1, w2 = _dv(fv, cv, W1, kv, p0, p1, p2), _dv(fv, cv, W2, kv, p0, p1, p2)
    w1e, w2e = _dv(fv, cv, W1, kv, e0, e1, e2), _dv(fv, cv, W2, kv, e0, e1, e2)
    a0 = _du(ru, cp, U, q0, q1, q2) - cos_a * _dv(fv, ce, EQ, ke, q0, q1, q2)
    lam, mu, nu1, nu2 = _pev_null(a0, -_dv(fv, ce, EE, ke, q0, q1, q2),
                                  _du(ru, cp, U, p0, p1, p2) - cos_a * _dv(fv, cv, TIP, kv, p0, p1, p2), -w1, -w2,
                                  cos_a * (_dv(fv, ce, EQ, ke, e0, e1, e2) - _dv(fv, cv, TIP, kv, e0, e1, e2)),
                                  _dv(fv, ce, EE, ke, e0, e1, e2), -w1e, -w2e, w1 * w2e - w2 * w1e)
    lc = lam * cos_a
    tol = _FACET_TOL * (abs(lam) + abs(mu) + abs(nu1) + abs(nu2))
    de = lc * ck[ce, ke, 0] + mu * ck[ce, ke, 1]
    dv1 = lc * ck[cv, kv, 2] + nu1 * ck[cv, kv, 3] + nu2 * ck[cv, kv, 4]
    dv2 = lc * ck[cv, kv, 5] + nu1 * ck[cv, kv, 6] + nu2 * ck[cv, kv, 7]
    if max(de, max(dv1, dv2)) > tol and min(de, min(dv1, dv2)) < -tol:
        return np.inf
    n2 = _pev_g(tri, ru, fv, s3, cos_a, cc, ke, kv, lam, mu, nu1, nu2)
    side = _side(de, dv1, dv2, tol)
    num = _pev_h(tri, ft, cc, ke, kv, lc, mu, nu1, nu2) if side == 0.0 else side * lc
    return _lower(np.inf, num, n2)


@njit(cache=True, nogil=True)
def _pev_loop(tri, ru, fv, ft, ck, cos_a, s3, ss, stop, best, order):
    """Every polygon + edge + vertex candidate, skipping non-facets (module docstring); the polygon
    contact runs over the positions order (a permutation of 0, 1, 2; _polygon_order).

    Unknowns (lambda, mu_E, nu1, nu2); rows (g_P - g_E).d_PE = 0, (g_P - g_V).d_PV = 0,
    (g_E - g_V).d_EV = 0 with g_P = lambda u_P, b = lambda cos(alpha), g_E = b q_E + mu_E e_E,
    g_V = b f_V + nu1 w1_V + nu2 w2_V. Returns the running minimum (once it is <= stop: at once,
    with that candidate's index in tri[STOP]).
    """
    s = fv.shape[2]
    for r in range(6):
        cc = 2 * order[r // 2] + r % 2
        pp, pe, pv, cp, ce, cv = _pev_roles(tri, cc)
        p0, p1, p2 = _dr(ru, cp, cv)  # d_PV
        e0, e1, e2 = _dr(ru, ce, cv)  # d_EV
        q0, q1, q2 = _dr(ru, cp, ce)  # d_PE
        for kv in range(s):  # rows b, c restricted to vertex kv (VT rows 0..6)
            ss[VT, kv] = _dv(fv, cv, TIP, kv, p0, p1, p2)
            ss[VT + 1, kv] = _dv(fv, cv, W1, kv, p0, p1, p2)
            ss[VT + 2, kv] = _dv(fv, cv, W2, kv, p0, p1, p2)
            ss[VT + 3, kv] = _dv(fv, cv, TIP, kv, e0, e1, e2)
            ss[VT + 4, kv] = _dv(fv, cv, W1, kv, e0, e1, e2)
            ss[VT + 5, kv] = _dv(fv, cv, W2, kv, e0, e1, e2)
            ss[VT + 6, kv] = ss[VT + 1, kv] * ss[VT + 5, kv] - ss[VT + 2, kv] * ss[VT + 4, kv]  # m23
        up_pe = _du(ru, cp, U, q0, q1, q2)
        up_pv = _du(ru, cp, U, p0, p1, p2)
        for ke in range(s):
            a0 = up_pe - cos_a * _dv(fv, ce, EQ, ke, q0, q1, q2)
            a1 = -_dv(fv, ce, EE, ke, q0, q1, q2)
            qe_ev = _dv(fv, ce, EQ, ke, e0, e1, e2)
            c1 = _dv(fv, ce, EE, ke, e0, e1, e2)
            eq2, ee2 = ck[ce, ke, 0], ck[ce, ke, 1]
            for kv in range(s):
                lam, mu, nu1, nu2 = _pev_null(a0, a1, up_pv - cos_a * ss[VT, kv], -ss[VT + 1, kv], -ss[VT + 2, kv],
                                              cos_a * (qe_ev - ss[VT + 3, kv]), c1, -ss[VT + 4, kv],
                                              -ss[VT + 5, kv], ss[VT + 6, kv])
                lc = lam * cos_a
                tol = _FACET_TOL * (abs(lam) + abs(mu) + abs(nu1) + abs(nu2))
                de = lc * eq2 + mu * ee2
                dv1 = lc * ck[cv, kv, 2] + nu1 * ck[cv, kv, 3] + nu2 * ck[cv, kv, 4]
                dv2 = lc * ck[cv, kv, 5] + nu1 * ck[cv, kv, 6] + nu2 * ck[cv, kv, 7]
                if max(de, max(dv1, dv2)) > tol and min(de, min(dv1, dv2)) < -tol:
                    continue  # test values strictly on both sides: no facet (module docstring)
                n2 = _pev_g(tri, ru, fv, s3, cos_a, cc, ke, kv, lam, mu, nu1, nu2)
                side = _side(de, dv1, dv2, tol)
                if side == 0.0:
                    num = _pev_h(tri, ft, cc, ke, kv, lc, mu, nu1, nu2)
                else:
                    num = side * lc  # h(a) = b (side +1) or h(-a) = -b (side -1): module docstring
                best = _lower(best, num, n2)
                if best <= stop:
                    tri[STOP] = (cc * s + ke) * s + kv
                    return best
    return best


@njit(cache=True, nogil=True)
def _e3_setup(tri, ru, fv, ss):
    """ss[ED + 3 plane + row, e]: per row (i, j) in ((0, 1), (0, 2), (1, 2)) with d = r_i - r_j,
    e . d and q . d of the first contact's edges (planes 0, 1), then of the second's (2, 3)."""
    s = fv.shape[2]
    for row in range(3):
        ci, cj = tri[(0, 0, 1)[row]], tri[(1, 2, 2)[row]]
        d0, d1, d2 = _dr(ru, ci, cj)
        for e in range(s):
            ss[ED + row, e] = _dv(fv, ci, EE, e, d0, d1, d2)
            ss[ED + 3 + row, e] = _dv(fv, ci, EQ, e, d0, d1, d2)
            ss[ED + 6 + row, e] = _dv(fv, cj, EE, e, d0, d1, d2)
            ss[ED + 9 + row, e] = _dv(fv, cj, EQ, e, d0, d1, d2)


@njit(cache=True, nogil=True, inline="always")
def _e3_row(tri, ru, fv, ss, row, ea, eb):
    """_e3_setup's entries of row (i, j) for edge ea of contact i and edge eb of contact j."""
    ci, cj = tri[(0, 0, 1)[row]], tri[(1, 2, 2)[row]]
    d0, d1, d2 = _dr(ru, ci, cj)
    ss[ED + row, ea] = _dv(fv, ci, EE, ea, d0, d1, d2)
    ss[ED + 3 + row, ea] = _dv(fv, ci, EQ, ea, d0, d1, d2)
    ss[ED + 6 + row, eb] = _dv(fv, cj, EE, eb, d0, d1, d2)
    ss[ED + 9 + row, eb] = _dv(fv, cj, EQ, eb, d0, d1, d2)


@njit(cache=True, nogil=True, inline="always")
def _e3_null(ss, e0, e1, e2):
    """Null vector (mu0, mu1, mu2, b) of rows [a0, a1, 0, a3], [b0, 0, b2, b3], [0, c1, c2, c3]
    (row (i, j): (g_i - g_j) . (r_i - r_j) = 0 with g_c = b q_c + mu_c e_c), structural zeros dropped."""
    a0, a1, a3 = ss[ED, e0], -ss[ED + 6, e1], ss[ED + 3, e0] - ss[ED + 9, e1]
    b0, b2, b3 = ss[ED + 1, e0], -ss[ED + 7, e2], ss[ED + 4, e0] - ss[ED + 10, e2]
    c1, c2, c3 = ss[ED + 2, e1], -ss[ED + 8, e2], ss[ED + 5, e1] - ss[ED + 11, e2]
    m02 = b0 * c2
    m03 = b0 * c3
    m12 = -(b2 * c1)
    m13 = -(b3 * c1)
    m23 = b2 * c3 - b3 * c2
    return (a1 * m23 + a3 * m12, -(a0 * m23 + a3 * m02), a0 * m13 - a1 * m03 + a3 * (b0 * c1),
            -(a0 * m12 - a1 * m02))


@njit(cache=True, nogil=True, inline="always")
def _e3_g(tri, ru, fv, s3, e0, e1, e2, n0, n1, n2, b):
    """Write the per-contact normals g of the edge + edge + edge hyperplane with null vector
    (mu0, mu1, mu2, b) to s3[G:G+3]; return |a|^2."""
    for c in range(3):
        cc = tri[c]
        ec = e0 if c == 0 else (e1 if c == 1 else e2)
        mc = n0 if c == 0 else (n1 if c == 1 else n2)
        for x in range(3):
            s3[G + c, x] = b * fv[cc, EQ, ec, x] + mc * fv[cc, EE, ec, x]
    return _a_norm2(tri, ru, s3)


@njit(cache=True, nogil=True, inline="always")
def _e3_h(tri, ft, e0, e1, e2, n0, n1, n2, b):
    """min(h(a), h(-a)) over all 3s tips for that hyperplane; used when _side is 0."""
    s = ft.shape[2]
    hmax = -np.inf
    hmin = np.inf
    for c in range(3):
        cc = tri[c]
        ec = e0 if c == 0 else (e1 if c == 1 else e2)
        mc = n0 if c == 0 else (n1 if c == 1 else n2)
        for k in range(s):
            v = b * ft[cc, QF, ec, k] + mc * ft[cc, EF, ec, k]
            hmax = max(hmax, v)
            hmin = min(hmin, v)
    return min(hmax, -hmin)


@njit(cache=True, nogil=True)
def _e3_one(tri, ru, fv, ft, ck, s3, ss, e0, e1, e2):
    """v of the one edge + edge + edge candidate (e0, e1, e2), inf when no facet: _e3_loop's
    arithmetic for it (only the rows it reads are filled), so the same bits (tests/test_pruning.py)."""
    _e3_row(tri, ru, fv, ss, 0, e0, e1)
    _e3_row(tri, ru, fv, ss, 1, e0, e2)
    _e3_row(tri, ru, fv, ss, 2, e1, e2)
    n0, n1, n2, b = _e3_null(ss, e0, e1, e2)
    tol = _FACET_TOL * (abs(n0) + abs(n1) + abs(n2) + abs(b))
    d0 = b * ck[tri[0], e0, 0] + n0 * ck[tri[0], e0, 1]
    d1 = b * ck[tri[1], e1, 0] + n1 * ck[tri[1], e1, 1]
    d2 = b * ck[tri[2], e2, 0] + n2 * ck[tri[2], e2, 1]
    if max(d0, max(d1, d2)) > tol and min(d0, min(d1, d2)) < -tol:
        return np.inf
    a2 = _e3_g(tri, ru, fv, s3, e0, e1, e2, n0, n1, n2, b)
    side = _side(d0, d1, d2, tol)
    num = _e3_h(tri, ft, e0, e1, e2, n0, n1, n2, b) if side == 0.0 else side * b
    return _lower(np.inf, num, a2)


@njit(cache=True, nogil=True)
def _e3_loop(tri, ru, fv, ft, ck, s3, ss, stop, best):
    """Every edge + edge + edge candidate, skipping non-facets: the running minimum, as _pev_loop."""
    s = fv.shape[2]
    t0, t1, t2 = tri[0], tri[1], tri[2]
    _e3_setup(tri, ru, fv, ss)
    for e0 in range(s):
        for e1 in range(s):
            for e2 in range(s):
                n0, n1, n2, b = _e3_null(ss, e0, e1, e2)
                tol = _FACET_TOL * (abs(n0) + abs(n1) + abs(n2) + abs(b))
                d0 = b * ck[t0, e0, 0] + n0 * ck[t0, e0, 1]
                d1 = b * ck[t1, e1, 0] + n1 * ck[t1, e1, 1]
                d2 = b * ck[t2, e2, 0] + n2 * ck[t2, e2, 1]
                if max(d0, max(d1, d2)) > tol and min(d0, min(d1, d2)) < -tol:
                    continue  # test values strictly on both sides: no facet (module docstring)
                a2 = _e3_g(tri, ru, fv, s3, e0, e1, e2, n0, n1, n2, b)
                side = _side(d0, d1, d2, tol)
                if side == 0.0:
                    num = _e3_h(tri, ft, e0, e1, e2, n0, n1, n2, b)
                else:
                    num = side * b  # h(a) = b (side +1) or h(-a) = -b (side -1): module docstring
                best = _lower(best, num, a2)
                if best <= stop:
                    tri[STOP] = 6 * s * s + (e0 * s + e1) * s + e2
                    return best
    return best


@njit(cache=True, nogil=True, inline="always")
def triplet_q(tri, ru, fv, ft, ck, cos_a, stop, s3, ss, hinted):
    """Minimum of v over all 3 + 6 s^2 + s^3 candidates (278 for s = 5); stops once it is <= stop.

    The value is exactly Q when it is > stop and the grasp is in force closure, and
    <= stop otherwise (then Q <= stop). The candidate order changes only where the
    loop stops, never the minimum. hinted: first try the remembered candidates in tri
    (engine.quality, "Remembered candidates"): one below stop (1 - _HINT_SLACK) decides
    "Q <= stop" at once; else the loop runs as without them, and where it stops is remembered.
    """
    v0, v1, v2 = _poly_poly(tri, ru, fv, 0), _poly_poly(tri, ru, fv, 1), _poly_poly(tri, ru, fv, 2)
    best = min(v0, min(v1, v2))
    if best <= stop:
        return best
    _geometry(tri, ru, s3)
    if hinted:
        v = _hinted(tri, ru, fv, ft, ck, cos_a, s3, ss, stop * (1.0 - _HINT_SLACK))
        if v < np.inf:
            return v
        tri[STOP] = -1
    best = _pev_loop(tri, ru, fv, ft, ck, cos_a, s3, ss, stop, best, _polygon_order(v0, v1, v2))
    if best > stop:
        best = _e3_loop(tri, ru, fv, ft, ck, s3, ss, stop, best)
    if hinted and best <= stop and tri[STOP] >= 0:
        _remember(tri, tri[STOP], _NHINT - 1)
    return best


@njit(cache=True, nogil=True, inline="always")
def _hinted(tri, ru, fv, ft, ck, cos_a, s3, ss, lim):
    """The first remembered candidate's v below lim (moved to the front of the list), else inf.

    Position r is tried only while it pays: while at least 1 in 8 of its tries (tri[TRIED + r])
    hit (tri[HITS + r]), and on every _PROBE-th call; both counts halve at _HALVE."""
    s = fv.shape[2]
    tri[CALLS] += 1
    probe = tri[CALLS] % _PROBE == 0
    for r in range(_NHINT):
        h = tri[HINTS + r]
        if h < 0 or not (probe or 8 * tri[HITS + r] >= tri[TRIED + r]):
            break
        tri[TRIED + r] += 1
        if tri[TRIED + r] >= _HALVE:
            tri[TRIED + r] //= 2
            tri[HITS + r] //= 2
        if h < 6 * s * s:
            v = _pev_one(tri, ru, fv, ft, ck, cos_a, s3, h // (s * s), (h // s) % s, h % s)
        else:
            x = h - 6 * s * s
            v = _e3_one(tri, ru, fv, ft, ck, s3, ss, x // (s * s), (x // s) % s, x % s)
        if v < lim:
            tri[HITS + r] += 1
            _remember(tri, h, r)
            return v
    return np.inf


@njit(cache=True, nogil=True, inline="always")
def _forget(tri):
    """Empty tri's list of remembered candidates and their counts."""
    tri[CALLS] = 0
    for r in range(_NHINT):
        tri[HINTS + r] = -1
        tri[TRIED + r] = 0
        tri[HITS + r] = 0


@njit(cache=True, nogil=True, inline="always")
def _remember(tri, h, r):
    """Put candidate h first in tri's list of remembered candidates, dropping entry r."""
    for x in range(r, 0, -1):
        tri[HINTS + x] = tri[HINTS + x - 1]
    tri[HINTS] = h


@njit(cache=True, nogil=True, inline="always")
def _polygon_order(v0, v1, v2):
    """The positions in tri to try as the polygon contact, in order: first the contact whose
    polygon + polygon value (the rotation about the line through the other two: candidate p
    moves contact p + 2) is largest. A measured heuristic (the early stop comes 1.2x-3x sooner
    on box-, bottle- and sphere-like parts); it changes only where the loop stops."""
    a, b, c = 2, 0, 1  # moving contacts of candidates 0, 1, 2, ranked by value (descending, stable)
    if v1 > v0:
        a, b, v0, v1 = b, a, v1, v0
    if v2 > v1:
        b, c, v1, v2 = c, b, v2, v1
        if v1 > v0:
            a, b = b, a
    return a, b, c


@njit(cache=True, nogil=True, inline="always")
def _decide(tri, ru, fv, ft, ck, cos_a, sin_a, span, q_keep, s3, ss):
    """Decide one triplet: returns (Q or a value <= q_keep, is_fc).

    Kept iff the value > q_keep (then it is the exact Q). FC iff Q > 1e-9: decided by DESIGN.md's
    criterion (necessary conditions + planar force closure of the in-plane sectors) when every
    margin exceeds _ROBUST (not FC: no candidate loop at all), else by the candidate loop when
    it runs to its end or drops to 1e-9, else by finishing it down to 1e-9.
    s3, ss: scratch (layout in the module docstring).
    """
    margin = prefilter(tri, ru, fv, sin_a, span, s3)
    if margin < -_PREFILTER_SLACK:
        return 0.0, False
    planar = planar_fc(tri, ru, fv, s3, _ROBUST) if margin > _ROBUST else 0
    if planar < 0:
        return 0.0, False  # robustly not in planar force closure: not FC (module docstring)
    stop = max(q_keep, FC_EPS)
    q = triplet_q(tri, ru, fv, ft, ck, cos_a, stop, s3, ss, False)
    if q > stop:
        return q, True
    if q <= FC_EPS:
        return q, False
    if planar > 0:
        return q, True
    q = triplet_q(tri, ru, fv, ft, ck, cos_a, FC_EPS, s3, ss, False)
    return q, q > FC_EPS


@njit(cache=True, nogil=True, inline="always")
def _decide_kept(tri, ru, fv, ft, ck, cos_a, sin_a, span, q_keep, s3, ss):
    """The kept decision alone (no force-closure count), after pair_scan_q: a value
    > max(q_keep, 1e-9) iff Q is, and then it is the exact Q. The gripper limits exactly, then the
    candidate loop stopping at the bound (a grasp not in force closure has a candidate with
    v <= 0; prefilter's other tests are implied by pair_scan_q and the first candidates)."""
    if not _in_limits(tri, ru, span):
        return 0.0
    return triplet_q(tri, ru, fv, ft, ck, cos_a, max(q_keep, FC_EPS), s3, ss, True)


@njit(cache=True, nogil=True)
def _decide_block(i0, i1, j0, ru_, fv_, ft_, ck_, cos_a, sin_a, span, q_keep, count_fc, out_tri, out_q, s3_, ss_,
                  tri_):
    """Decide every triplet i < j < k with i in [i0, i1), in lexicographic order, from pair (i0, j0).

    count_fc: also decide force closure of every triplet (n_fc; pair_scan, then _decide), else
    decide only "Q > q_keep" (n_fc = -1; pair_scan_q, then _decide_kept): the same kept set.
    Triplets failing the scan are not kept (and not FC when counting).
    Writes kept triplets (Q > q_keep) to out_tri (cap, 3) int32 / out_q (cap,), cap >= n.
    Returns (n_kept, n_fc, i, j): the block ended (i = i1) or the buffer might not hold pair
    (i, j), which is then undecided: resume there. s3_, ss_, tri_: engine.quality._block_scratch().
    """
    ru, fv, ft, ck = raw_view(ru_), raw_view(fv_), raw_view(ft_), raw_view(ck_)
    s3, ss, tri = raw_view(s3_), raw_view(ss_), raw_view(tri_)
    n = ru.shape[0]
    kept = 0
    n_fc = 0 if count_fc else -1
    cap = out_q.shape[0]
    rt, ut = np.ascontiguousarray(ru[:, 0, :].T), np.ascontiguousarray(ru[:, 1, :].T)
    lim = scan_limits(sin_a, span)
    tq = max(q_keep, FC_EPS) * (1.0 - _SCAN_SLACK)
    ok = np.zeros(n, dtype=np.bool_)
    _forget(tri)
    for i in range(i0, i1):
        for j in range(j0 if i == i0 else i + 1, n):
            if kept + n - j - 1 > cap:
                return kept, n_fc, i, j
            if count_fc:
                pair_scan(i, j, rt, ut, lim, ok)
            else:
                pair_scan_q(i, j, rt, ut, lim, tq, ok)
            for k in range(j + 1, n):
                if not ok[k]:
                    continue
                tri[0], tri[1], tri[2] = i, j, k
                if count_fc:
                    q, fc = _decide(tri, ru, fv, ft, ck, cos_a, sin_a, span, q_keep, s3, ss)
                    n_fc += fc
                    q = q if fc else 0.0
                else:
                    q = _decide_kept(tri, ru, fv, ft, ck, cos_a, sin_a, span, q_keep, s3, ss)
                if q > q_keep and q > FC_EPS:
                    out_tri[kept, 0], out_tri[kept, 1], out_tri[kept, 2] = i, j, k
                    out_q[kept] = q
                    kept += 1
    return kept, n_fc, i1, 0


@njit(cache=True, nogil=True)
def _decide_many(tris, q_keep, ru_, fv_, ft_, ck_, cos_a, sin_a, s3_, ss_, tri_):
    """_decide on each row of tris (m, 3) int64: (values, is_fc)."""
    ru, fv, ft, ck = raw_view(ru_), raw_view(fv_), raw_view(ft_), raw_view(ck_)
    s3, ss, tri = raw_view(s3_), raw_view(ss_), raw_view(tri_)
    vals = np.zeros(tris.shape[0])
    fcs = np.zeros(tris.shape[0], dtype=np.bool_)
    for i in range(tris.shape[0]):
        tri[0], tri[1], tri[2] = tris[i, 0], tris[i, 1], tris[i, 2]
        vals[i], fcs[i] = _decide(tri, ru, fv, ft, ck, cos_a, sin_a, _NO_SPAN, q_keep, s3, ss)
    return vals, fcs


@njit(cache=True, nogil=True)
def _kept_many(tris, q_keep, ru_, fv_, ft_, ck_, cos_a, sin_a, s3_, ss_, tri_):
    """The enumeration's kept-only decision (pair_scan_q, then _decide_kept) on each row of tris
    (m, 3) int64 with i < j < k: (m,) values, > max(q_keep, 1e-9) exactly for the kept."""
    ru, fv, ft, ck = raw_view(ru_), raw_view(fv_), raw_view(ft_), raw_view(ck_)
    s3, ss, tri = raw_view(s3_), raw_view(ss_), raw_view(tri_)
    rt, ut = np.ascontiguousarray(ru[:, 0, :].T), np.ascontiguousarray(ru[:, 1, :].T)
    lim = scan_limits(sin_a, _NO_SPAN)
    tq = max(q_keep, FC_EPS) * (1.0 - _SCAN_SLACK)
    ok = np.zeros(ru.shape[0], dtype=np.bool_)
    _forget(tri)
    vals = np.zeros(tris.shape[0])
    for r in range(tris.shape[0]):
        tri[0], tri[1], tri[2] = tris[r, 0], tris[r, 1], tris[r, 2]
        pair_scan_q(tri[0], tri[1], rt, ut, lim, tq, ok)
        if ok[tri[2]]:
            vals[r] = _decide_kept(tri, ru, fv, ft, ck, cos_a, sin_a, _NO_SPAN, q_keep, s3, ss)
    return vals
