"""The compiled kernel of engine.quality: candidate facets, force-closure tests, triplet loops.

The math (candidates, facet test, force-closure rules and their proofs, array layout) is
in engine.quality's docstring. All numba code of the kernel lives in this one module:
numba's on-disk cache checks only the source file of each function, so a compiled caller
in another module would keep stale copies of its callees after they change.
Rows of the layout: ru (n,2,3) R, U; fv (n,5,s,3) TIP, EQ, EE, W1, W2; ft (n,5,s,s) QF,
EF, FF, W1F, W2F; ck (n,s,8); scratch s3 (16,3) GEO (5 rows), G (3), NF, W (6) and
ss (20,s) VT (7), ED (12).
"""
from __future__ import annotations

import math

import numpy as np

from llvmlite import ir as _llvm_ir
from numba import carray, njit, types
from numba.extending import intrinsic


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


FC_EPS = 1e-9  # DESIGN.md: FC iff Q > 1e-9
_FACET_TOL = 1e-10  # relative slack of the facet test (see the module docstring)
_PREFILTER_SLACK = 1e-12  # necessary conditions reject only when violated by more than this
_SCAN_SLACK = 1e-9  # the vectorised pair scan is looser still, so it never rejects what prefilter passes
_ROBUST = 1e-7  # margins above this let the planar criterion decide FC without the full candidate loop
_NO_SPAN = (1.0, 0.0, 0.0)  # (rho, max_span_mm, min_spacing_mm): gripper limits off
# planar_fc's 20 planes: three of the 6 planar wrenches, then the other three
_PLANES = np.array([list(t) + [x for x in range(6) if x not in t]
                    for t in ((i, j, k) for i in range(6) for j in range(i + 1, 6) for k in range(j + 1, 6))],
                   dtype=np.int64)
R, U = 0, 1  # rows of ru
TIP, EQ, EE, W1, W2 = 0, 1, 2, 3, 4  # rows of fv
QF, EF, FF, W1F, W2F = 0, 1, 2, 3, 4  # rows of ft
GEO, G, NF, W = 0, 5, 8, 9  # first rows in s3
VT, ED = 0, 8  # first rows in ss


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


@njit(cache=True, nogil=True)
def _pev_loop(tri, ru, fv, ft, ck, cos_a, s3, ss, stop, best, order):
    """Every polygon + edge + vertex candidate, skipping non-facets (module docstring); the polygon
    contact runs over the positions order (a permutation of 0, 1, 2; _polygon_order).

    Unknowns (lambda, mu_E, nu1, nu2); rows (g_P - g_E).d_PE = 0, (g_P - g_V).d_PV = 0,
    (g_E - g_V).d_EV = 0 with g_P = lambda u_P, b = lambda cos(alpha), g_E = b q_E + mu_E e_E,
    g_V = b f_V + nu1 w1_V + nu2 w2_V. Returns the running minimum (once it is <= stop: at once).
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
                    return best
    return best


@njit(cache=True, nogil=True, inline="always")
def triplet_q(tri, ru, fv, ft, ck, cos_a, stop, s3, ss):
    """Minimum of v over all 3 + 6 s^2 + s^3 candidates (278 for s = 5); stops once it is <= stop.

    The value is exactly Q when it is > stop and the grasp is in force closure, and
    <= stop otherwise (then Q <= stop). The candidate order changes only where the
    loop stops, never the minimum.
    """
    v0, v1, v2 = _poly_poly(tri, ru, fv, 0), _poly_poly(tri, ru, fv, 1), _poly_poly(tri, ru, fv, 2)
    best = min(v0, min(v1, v2))
    if best <= stop:
        return best
    _geometry(tri, ru, s3)
    best = _pev_loop(tri, ru, fv, ft, ck, cos_a, s3, ss, stop, best, _polygon_order(v0, v1, v2))
    return best if best <= stop else _e3_loop(tri, ru, fv, ft, ck, s3, ss, stop, best)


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
    q = triplet_q(tri, ru, fv, ft, ck, cos_a, stop, s3, ss)
    if q > stop:
        return q, True
    if q <= FC_EPS:
        return q, False
    if planar > 0:
        return q, True
    q = triplet_q(tri, ru, fv, ft, ck, cos_a, FC_EPS, s3, ss)
    return q, q > FC_EPS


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


@njit(cache=True, nogil=True, inline="always")
def _decide_kept(tri, ru, fv, ft, ck, cos_a, sin_a, span, q_keep, s3, ss):
    """The kept decision alone (no force-closure count), after pair_scan_q: a value
    > max(q_keep, 1e-9) iff Q is, and then it is the exact Q. The gripper limits exactly, then the
    candidate loop stopping at the bound (a grasp not in force closure has a candidate with
    v <= 0; prefilter's other tests are implied by pair_scan_q and the first candidates)."""
    if not _in_limits(tri, ru, span):
        return 0.0
    return triplet_q(tri, ru, fv, ft, ck, cos_a, max(q_keep, FC_EPS), s3, ss)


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
    vals = np.zeros(tris.shape[0])
    for r in range(tris.shape[0]):
        tri[0], tri[1], tri[2] = tris[r, 0], tris[r, 1], tris[r, 2]
        pair_scan_q(tri[0], tri[1], rt, ut, lim, tq, ok)
        if ok[tri[2]]:
            vals[r] = _decide_kept(tri, ru, fv, ft, ck, cos_a, sin_a, _NO_SPAN, q_keep, s3, ss)
    return vals
