"""Exact Ferrari-Canny quality of 3-contact frictional grasps.

Definitions (DESIGN.md, normative): the grasp's 3s wrenches w_ik (engine.wrenches)
span a convex hull in R^6; the grasp is in force closure iff the origin lies
strictly inside it, and Q is the distance from the origin to the nearest facet
hyperplane (Ferrari & Canny, "Planning optimal grasps", ICRA 1992, the L1 /
sum-of-forces metric); Q = 0 when not force closure; FC iff Q > 1e-9.

Exact structured evaluation (DESIGN.md, "Facts worth knowing"). Write a facet
hyperplane as a . w = b with a = (a_f, a_t) in R^6. On contact i it reads
g_i . f = b with g_i = a_f + a_t x r_i, r_i = (p_i - c) / rho (a rigid-body
velocity field, so (g_i - g_j) . (r_i - r_j) = 0 for every pair). The s tips of
contact i lie on one polygon, so a facet meets contact i in nothing, a vertex,
an edge of consecutive tips or the whole polygon, and needs 6 affinely
independent points: polygon + edge + vertex, edge + edge + edge, or polygon +
polygon (through the origin). Parametrising each g_i by its face
(polygon: g = lambda u, b = lambda cos(alpha); edge: g = b q + mu e; vertex:
g = b f + nu1 w1 + nu2 w2) leaves 4 unknowns and the 3 compatibility equations:
the candidate normal is the null vector of a 3x4 matrix (its signed 3x3 minors),
which also covers hyperplanes through the origin without any division.
For any direction a, v(a) = min(h(a), h(-a)) / |a| with h the support function
of the wrenches bounds Q from above when the grasp is in force closure, and the
minimum over all candidates is exactly Q (it is <= 0 when the origin is not
strictly inside). The running minimum stops as soon as it reaches 1e-9.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from gripdesign.engine.cones import contact_frames, pyramid, pyramid_angles

FC_EPS = 1e-9  # DESIGN.md: FC iff Q > 1e-9
_PREFILTER_SLACK = 1e-12  # necessary conditions reject only when violated by more than this
# A candidate hyperplane with wrench points strictly on both sides of it (beyond this relative
# slack) is no facet; its v(a) >= Q, so skipping it never changes the minimum.
_FACET_TOL = 1e-10

try:  # numba compiles the kernel; without it the same code runs as (slow) Python
    from numba import njit
except ImportError:  # pragma: no cover - numba is a declared dependency
    def njit(*args, **kwargs):
        if args and callable(args[0]):
            return args[0]
        return lambda f: f


@dataclass(frozen=True)
class ContactData:
    """Per-contact arrays the kernel reads, all float64, rows = contacts.

    r: (n,3) (p - c) / rho, dimensionless; u, t1, t2: (n,3) inward axis and
    tangents; tips: (n,s,3) pyramid edges f_ik; eq, ee: (n,s,3) particular
    solution q = (f_k + f_k+1)/(1 + f_k.f_k+1) and direction e = f_k x f_k+1 of
    edge k; w1, w2: (n,s,3) orthonormal complement of tip k; qf, ef, ff, w1f,
    w2f: (n,s,s) tables X[e] . f_k of those vectors against every tip.
    """

    r: np.ndarray
    u: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    tips: np.ndarray
    eq: np.ndarray
    ee: np.ndarray
    w1: np.ndarray
    w2: np.ndarray
    qf: np.ndarray
    ef: np.ndarray
    ff: np.ndarray
    w1f: np.ndarray
    w2f: np.ndarray
    cos_a: float
    sin_a: float


def contact_data(points, normals, tangents, com, rho, mu, s) -> ContactData:
    """Precompute the kernel's per-contact arrays (see ContactData) from part-frame mm inputs."""
    points = np.asarray(points, dtype=np.float64)
    u, t1, t2 = contact_frames(normals, tangents)
    tips = pyramid(normals, tangents, mu, s)
    nxt = np.roll(tips, -1, axis=1)
    dot = np.einsum("nkj,nkj->nk", tips, nxt)[..., None]
    alpha = math.atan(mu)
    ang = pyramid_angles(s)
    c, sn = np.cos(ang)[None, :, None], np.sin(ang)[None, :, None]
    radial = c * t1[:, None, :] + sn * t2[:, None, :]
    w1 = -sn * t1[:, None, :] + c * t2[:, None, :]
    w2 = -math.sin(alpha) * u[:, None, :] + math.cos(alpha) * radial
    eq = (tips + nxt) / (1.0 + dot)
    ee = np.cross(tips, nxt)

    def table(x):
        return np.ascontiguousarray(np.einsum("nex,nkx->nek", x, tips))

    return ContactData(
        r=(points - np.asarray(com, dtype=np.float64)) / float(rho), u=u, t1=t1, t2=t2, tips=tips,
        eq=eq, ee=ee, w1=np.ascontiguousarray(w1), w2=np.ascontiguousarray(w2),
        qf=table(eq), ef=table(ee), ff=table(tips), w1f=table(w1), w2f=table(w2),
        cos_a=math.cos(alpha), sin_a=math.sin(alpha),
    )


@njit(cache=True, nogil=True)
def _null4(m, out):
    """Null vector of a 3x4 matrix by signed 3x3 minors (generalised cross product), into out (4,)."""
    for col in range(4):
        a0 = 1 if col == 0 else 0
        a1 = 2 if col <= 1 else 1
        a2 = 3 if col <= 2 else 2
        det = (m[0, a0] * (m[1, a1] * m[2, a2] - m[1, a2] * m[2, a1])
               - m[0, a1] * (m[1, a0] * m[2, a2] - m[1, a2] * m[2, a0])
               + m[0, a2] * (m[1, a0] * m[2, a1] - m[1, a1] * m[2, a0]))
        out[col] = det if col % 2 == 0 else -det


@njit(cache=True, nogil=True, inline="always")
def _null4s(a0, a1, a2, a3, b0, b1, b2, b3, c0, c1, c2, c3):
    """Null vector of the 3x4 matrix with rows a, b, c (signed 3x3 minors), as a 4-tuple."""
    m01 = b0 * c1 - b1 * c0
    m02 = b0 * c2 - b2 * c0
    m03 = b0 * c3 - b3 * c0
    m12 = b1 * c2 - b2 * c1
    m13 = b1 * c3 - b3 * c1
    m23 = b2 * c3 - b3 * c2
    n0 = a1 * m23 - a2 * m13 + a3 * m12
    n1 = -(a0 * m23 - a2 * m03 + a3 * m02)
    n2 = a0 * m13 - a1 * m03 + a3 * m01
    n3 = -(a0 * m12 - a1 * m02 + a2 * m01)
    return n0, n1, n2, n3


@njit(cache=True, nogil=True)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, nogil=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, nogil=True)
def _finish(g, tri, r, geo, hmax, hmin):
    """v(a) = min(h(a), h(-a)) / |a| given the per-contact normals g (3,3) and the support extremes.

    geo rows: N = d01 x d02, M = N x d01, (|N|^2, |M|^2, 0), d01, d02; a_t is recovered from
    g0 - g1 = a_t x d01 and g0 - g2 = a_t x d02 in the basis (d01, d02, N); a_f = g0 - a_t x r0.
    """
    x = 0.0
    y = 0.0
    z = 0.0
    for c in range(3):
        x += (g[0, c] - g[2, c]) * geo[0, c]
        y -= (g[0, c] - g[1, c]) * geo[0, c]
        z += (g[0, c] - g[1, c]) * geo[1, c]
    x /= geo[2, 0]
    y /= geo[2, 0]
    z /= geo[2, 1]
    at0 = x * geo[3, 0] + y * geo[4, 0] + z * geo[0, 0]
    at1 = x * geo[3, 1] + y * geo[4, 1] + z * geo[0, 1]
    at2 = x * geo[3, 2] + y * geo[4, 2] + z * geo[0, 2]
    t0 = tri[0]
    af0 = g[0, 0] - (at1 * r[t0, 2] - at2 * r[t0, 1])
    af1 = g[0, 1] - (at2 * r[t0, 0] - at0 * r[t0, 2])
    af2 = g[0, 2] - (at0 * r[t0, 1] - at1 * r[t0, 0])
    norm = math.sqrt(af0 * af0 + af1 * af1 + af2 * af2 + at0 * at0 + at1 * at1 + at2 * at2)
    if not norm > 1e-300 or not norm < np.inf:
        return np.inf
    return min(hmax, -hmin) / norm


@njit(cache=True, nogil=True)
def _geometry(tri, r, geo):
    """Fill geo (5,3) for triplet tri: N = d01 x d02, M = N x d01, norms, d01, d02."""
    for c in range(3):
        geo[3, c] = r[tri[0], c] - r[tri[1], c]
        geo[4, c] = r[tri[0], c] - r[tri[2], c]
    _cross(geo[3], geo[4], geo[0])
    _cross(geo[0], geo[3], geo[1])
    geo[2, 0] = _dot(geo[0], geo[0])
    geo[2, 1] = _dot(geo[1], geo[1])


@njit(cache=True, nogil=True)
def _poly_poly(tri, r, tips, stop, best, p_lo, p_hi):
    """Polygon + polygon candidates p in [p_lo, p_hi) (zero moment about the line through two contacts).

    Returns (running minimum, index of the candidate that reached stop or -1).
    """
    s = tips.shape[1]
    for p in range(p_lo, p_hi):
        a, b, kk = tri[p], tri[(p + 1) % 3], tri[(p + 2) % 3]
        d0, d1, d2 = r[b, 0] - r[a, 0], r[b, 1] - r[a, 1], r[b, 2] - r[a, 2]
        e0, e1, e2 = r[kk, 0] - r[a, 0], r[kk, 1] - r[a, 1], r[kk, 2] - r[a, 2]
        gk0, gk1, gk2 = d1 * e2 - d2 * e1, d2 * e0 - d0 * e2, d0 * e1 - d1 * e0
        f0 = r[a, 1] * d2 - r[a, 2] * d1
        f1 = r[a, 2] * d0 - r[a, 0] * d2
        f2 = r[a, 0] * d1 - r[a, 1] * d0
        norm = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2 + d0 * d0 + d1 * d1 + d2 * d2)
        hmax = 0.0
        hmin = 0.0
        for k in range(s):
            v = gk0 * tips[kk, k, 0] + gk1 * tips[kk, k, 1] + gk2 * tips[kk, k, 2]
            hmax = max(hmax, v)
            hmin = min(hmin, v)
        best = min(best, min(hmax, -hmin) / norm)
        if best <= stop:
            return best, p
    return best, -1


@njit(cache=True, nogil=True)
def _edge3(tri, r, eq, ee, qf, ef, geo, g, m, stop, best, lo, hi):
    """Edge + edge + edge candidates (e0, e1, e2) in the box [lo, hi); unknowns (mu0, mu1, mu2, b).

    Returns (running minimum, candidate index 3 + 6 s^2 + (e0 s + e1) s + e2 that reached stop, or -1).

    Row (i, j) of the 3x4 system is (g_i - g_j) . (r_i - r_j) = 0 with g_c = b q_c + mu_c e_c.
    """
    s = eq.shape[1]
    ed = np.empty((3, 2, s))  # e . d_row for the row's two contacts
    qd = np.empty((3, 2, s))  # q . d_row
    for row in range(3):
        i, j = (0, 0, 1)[row], (1, 2, 2)[row]
        ci, cj = tri[i], tri[j]
        d0, d1, d2 = r[ci, 0] - r[cj, 0], r[ci, 1] - r[cj, 1], r[ci, 2] - r[cj, 2]
        for e in range(s):
            for side in range(2):
                cc = ci if side == 0 else cj
                ed[row, side, e] = ee[cc, e, 0] * d0 + ee[cc, e, 1] * d1 + ee[cc, e, 2] * d2
                qd[row, side, e] = eq[cc, e, 0] * d0 + eq[cc, e, 1] * d1 + eq[cc, e, 2] * d2
    for e0 in range(lo[0], hi[0]):
        for e1 in range(lo[1], hi[1]):
            a0 = ed[0, 0, e0]
            a1 = -ed[0, 1, e1]
            a3 = qd[0, 0, e0] - qd[0, 1, e1]
            b0 = ed[1, 0, e0]
            c1 = ed[2, 0, e1]
            for e2 in range(lo[2], hi[2]):
                # rows (mu0, mu1, mu2, b): [a0, a1, 0, a3], [b0, 0, b2, b3], [0, c1, c2, c3]
                b2 = -ed[1, 1, e2]
                b3 = qd[1, 0, e0] - qd[1, 1, e2]
                c2 = -ed[2, 1, e2]
                c3 = qd[2, 0, e1] - qd[2, 1, e2]
                n0, n1, n2, b = _null4s(a0, a1, 0.0, a3, b0, 0.0, b2, b3, 0.0, c1, c2, c3)
                tol = _FACET_TOL * (abs(n0) + abs(n1) + abs(n2) + abs(b))
                hmax = -np.inf
                hmin = np.inf
                both = False
                for c in range(3):
                    cc = tri[c]
                    ec = e0 if c == 0 else (e1 if c == 1 else e2)
                    mc = n0 if c == 0 else (n1 if c == 1 else n2)
                    for k in range(s):
                        v = b * qf[cc, ec, k] + mc * ef[cc, ec, k]
                        hmax = max(hmax, v)
                        hmin = min(hmin, v)
                    if hmax > b + tol and hmin < b - tol:
                        both = True  # wrenches strictly on both sides: no facet, and its v >= Q anyway
                        break
                if both:
                    continue
                for c in range(3):
                    cc = tri[c]
                    ec = e0 if c == 0 else (e1 if c == 1 else e2)
                    mc = n0 if c == 0 else (n1 if c == 1 else n2)
                    for x in range(3):
                        g[c, x] = b * eq[cc, ec, x] + mc * ee[cc, ec, x]
                best = min(best, _finish(g, tri, r, geo, hmax, hmin))
                if best <= stop:
                    return best, 3 + 6 * s * s + (e0 * s + e1) * s + e2
    return best, -1


@njit(cache=True, nogil=True)
def _pdot(x, a, b):
    """(x . (r_a - r_b)) for 3-vectors x and rows a, b of r, without temporaries."""
    return x[0] * a[0] + x[1] * a[1] + x[2] * a[2] - x[0] * b[0] - x[1] * b[1] - x[2] * b[2]


@njit(cache=True, nogil=True)
def _poly_edge_vertex(tri, r, u, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, geo, g, m, stop, best,
                      lo, hi):
    """Polygon P + edge E + vertex V candidates (c, ke, kv) in the box [lo, hi), c = 2 pp + eo.

    Unknowns (lambda, mu_E, nu1, nu2). Returns (running minimum, candidate index
    3 + (c s + ke) s + kv that reached stop, or -1).

    Rows: (g_P - g_E).d_PE = 0, (g_P - g_V).d_PV = 0, (g_E - g_V).d_EV = 0 with g_P = lambda u_P,
    b = lambda cos(alpha), g_E = b q_E + mu_E e_E, g_V = b f_V + nu1 w1_V + nu2 w2_V.
    """
    s = tips.shape[1]
    vt = np.empty((6, s))  # tip, w1, w2 of vertex kv dotted with d_PV, then with d_EV
    for cc in range(lo[0], hi[0]):
        pp, eo = cc // 2, cc % 2
        pe = (pp + 1 + eo) % 3
        pv = (pp + 2 - eo) % 3
        cp, ce, cv = tri[pp], tri[pe], tri[pv]
        rp, re_, rv = r[cp], r[ce], r[cv]
        up_pe = _pdot(u[cp], rp, re_)
        up_pv = _pdot(u[cp], rp, rv)
        for kv in range(s):
            vt[0, kv] = _pdot(tips[cv, kv], rp, rv)
            vt[1, kv] = _pdot(w1[cv, kv], rp, rv)
            vt[2, kv] = _pdot(w2[cv, kv], rp, rv)
            vt[3, kv] = _pdot(tips[cv, kv], re_, rv)
            vt[4, kv] = _pdot(w1[cv, kv], re_, rv)
            vt[5, kv] = _pdot(w2[cv, kv], re_, rv)
        for ke in range(lo[1], hi[1]):
            qe_pe = _pdot(eq[ce, ke], rp, re_)
            fe_pe = _pdot(ee[ce, ke], rp, re_)
            qe_ev = _pdot(eq[ce, ke], re_, rv)
            fe_ev = _pdot(ee[ce, ke], re_, rv)
            a0 = up_pe - cos_a * qe_pe
            a1 = -fe_pe
            for kv in range(lo[2], hi[2]):
                # rows (lambda, mu_E, nu1, nu2): [a0, a1, 0, 0], [b0, 0, b2, b3], [c0, c1, c2, c3]
                lam, mu, nu1, nu2 = _null4s(a0, a1, 0.0, 0.0,
                                            up_pv - cos_a * vt[0, kv], 0.0, -vt[1, kv], -vt[2, kv],
                                            cos_a * (qe_ev - vt[3, kv]), fe_ev, -vt[4, kv], -vt[5, kv])
                lc = lam * cos_a
                tol = _FACET_TOL * (abs(lam) + abs(mu) + abs(nu1) + abs(nu2))
                hmax = lc
                hmin = lc
                both = False
                for k in range(s):
                    v = lc * qf[ce, ke, k] + mu * ef[ce, ke, k]
                    hmax = max(hmax, v)
                    hmin = min(hmin, v)
                    v = lc * ff[cv, kv, k] + nu1 * w1f[cv, kv, k] + nu2 * w2f[cv, kv, k]
                    hmax = max(hmax, v)
                    hmin = min(hmin, v)
                    if hmax > lc + tol and hmin < lc - tol:
                        both = True  # wrenches strictly on both sides: no facet, and its v >= Q anyway
                        break
                if both:
                    continue
                for x in range(3):
                    g[pp, x] = lam * u[cp, x]
                    g[pe, x] = lc * eq[ce, ke, x] + mu * ee[ce, ke, x]
                    g[pv, x] = lc * tips[cv, kv, x] + nu1 * w1[cv, kv, x] + nu2 * w2[cv, kv, x]
                best = min(best, _finish(g, tri, r, geo, hmax, hmin))
                if best <= stop:
                    return best, 3 + (cc * s + ke) * s + kv
    return best, -1


@njit(cache=True, nogil=True)
def _candidates(tri, r, u, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, stop, geo, g, m, best, lo, hi):
    """Evaluate the candidates with index in [lo, hi) (lo + 1 == hi: that one alone) in the order
    polygon-polygon (3), polygon-edge-vertex (6 s^2), edge^3 (s^3).

    Polygon-edge-vertex comes before edge^3 because it holds the nearest facet of most grasps
    (95 % on sphere-like parts, measured), so the loop reaches a value below q sooner.
    """
    s = tips.shape[1]
    n2 = 6 * s * s
    exit_ = -1
    if lo < 3:
        best, exit_ = _poly_poly(tri, r, tips, stop, best, lo, min(hi, 3))
        if exit_ >= 0 or hi <= 3:
            return best, exit_
    _geometry(tri, r, geo)
    a = np.zeros(3, dtype=np.int64)
    b = np.empty(3, dtype=np.int64)
    if lo < 3 + n2 and hi > 3:
        b[0], b[1], b[2] = 6, s, s
        if hi - lo == 1:
            x = lo - 3
            a[0], a[1], a[2] = x // (s * s), (x // s) % s, x % s
            b[0], b[1], b[2] = a[0] + 1, a[1] + 1, a[2] + 1
        best, exit_ = _poly_edge_vertex(tri, r, u, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, geo, g, m,
                                        stop, best, a, b)
        if exit_ >= 0 or hi <= 3 + n2:
            return best, exit_
    a[0], a[1], a[2] = 0, 0, 0
    b[0], b[1], b[2] = s, s, s
    if hi - lo == 1:
        x = lo - 3 - n2
        a[0], a[1], a[2] = x // (s * s), (x // s) % s, x % s
        b[0], b[1], b[2] = a[0] + 1, a[1] + 1, a[2] + 1
    return _edge3(tri, r, eq, ee, qf, ef, geo, g, m, stop, best, a, b)


@njit(cache=True, nogil=True)
def _triplet_q(tri, r, u, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, stop, geo, g, m, hint):
    """Minimum of v over all 3 + s^3 + 6 s^2 candidates (278 for s = 5); stops once it is <= stop.

    geo (5,3), g (3,3), m (3,4) are scratch buffers; hint is a candidate index tried
    first (the one that stopped the previous triplet), or -1. The order changes only
    where the loop stops, never the minimum. Returns (value, index that stopped it or -1):
    the value is exactly Q when it is > stop and the grasp is in force closure, and
    <= stop otherwise (then Q <= stop).
    """
    s = tips.shape[1]
    total = 3 + s * s * s + 6 * s * s
    best = np.inf
    if hint >= 0:
        best, ex = _candidates(tri, r, u, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, stop, geo, g, m,
                               best, hint, hint + 1)
        if best <= stop:
            return best, hint
    return _candidates(tri, r, u, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, stop, geo, g, m, best, 0,
                       total)


@njit(cache=True, nogil=True)
def _prefilter(tri, r, u, t1, t2, cos_a, sin_a, ang_c, ang_s, span, nf):
    """DESIGN.md's necessary conditions for 3-contact force closure, as a margin.

    Returns the smallest of: sin(alpha) - |u_i . n_f| (normal within atan(mu) of the
    contact plane) and, per pyramid, the straddle margins max_k f_ik . n_f and
    -min_k f_ik . n_f. A negative margin means a condition fails (not FC); -inf is
    returned for collinear contacts or triplets outside the gripper limits
    span = (rho, max_span_mm, min_spacing_mm) (0 = off). Writes the unit plane normal to nf.
    """
    a, b, c = tri[0], tri[1], tri[2]
    d10, d11, d12 = r[b, 0] - r[a, 0], r[b, 1] - r[a, 1], r[b, 2] - r[a, 2]
    d20, d21, d22 = r[c, 0] - r[a, 0], r[c, 1] - r[a, 1], r[c, 2] - r[a, 2]
    d30, d31, d32 = r[c, 0] - r[b, 0], r[c, 1] - r[b, 1], r[c, 2] - r[b, 2]
    l1 = d10 * d10 + d11 * d11 + d12 * d12
    l2 = d20 * d20 + d21 * d21 + d22 * d22
    l3 = d30 * d30 + d31 * d31 + d32 * d32
    rho = span[0]
    if span[1] > 0.0 and max(l1, max(l2, l3)) * rho * rho > span[1] * span[1]:
        return -np.inf
    if span[2] > 0.0 and min(l1, min(l2, l3)) * rho * rho < span[2] * span[2]:
        return -np.inf
    nf[0] = d11 * d22 - d12 * d21
    nf[1] = d12 * d20 - d10 * d22
    nf[2] = d10 * d21 - d11 * d20
    nn = math.sqrt(nf[0] * nf[0] + nf[1] * nf[1] + nf[2] * nf[2])
    if nn <= 1e-12 * math.sqrt(l1 * l2):
        return -np.inf
    for x in range(3):
        nf[x] /= nn
    margin = np.inf
    for q in range(3):
        cq = tri[q]
        un = u[cq, 0] * nf[0] + u[cq, 1] * nf[1] + u[cq, 2] * nf[2]
        margin = min(margin, sin_a - abs(un))
        if margin < -_PREFILTER_SLACK:
            return margin
        x = t1[cq, 0] * nf[0] + t1[cq, 1] * nf[1] + t1[cq, 2] * nf[2]
        y = t2[cq, 0] * nf[0] + t2[cq, 1] * nf[1] + t2[cq, 2] * nf[2]
        hi = -np.inf
        lo = np.inf
        for k in range(ang_c.shape[0]):
            v = cos_a * un + sin_a * (ang_c[k] * x + ang_s[k] * y)
            hi = max(hi, v)
            lo = min(lo, v)
        margin = min(margin, min(hi, -lo))
        if margin < -_PREFILTER_SLACK:
            return margin
    return margin


@njit(cache=True, nogil=True)
def _planar_q(tri, r, tips, nf):
    """Planar force-closure margin of the in-plane sections of the three pyramids.

    Each pyramid that straddles the contact plane (normal nf) meets it in a sector
    bounded by two rays; with the 6 planar wrenches (f_x, f_y, p x f) about the
    triangle's centroid, the result is min over the planes through 3 of them of
    min(h(n), h(-n)) / |n|: > 0 iff the origin is strictly inside their hull.
    """
    s = tips.shape[1]
    ex = r[tri[1]] - r[tri[0]]
    ex /= math.sqrt(_dot(ex, ex))
    ey = np.empty(3)
    _cross(nf, ex, ey)
    cen = (r[tri[0]] + r[tri[1]] + r[tri[2]]) / 3.0
    w = np.zeros((6, 3))
    nw = 0
    for c in range(3):
        cc = tri[c]
        px = _dot(r[cc] - cen, ex)
        py = _dot(r[cc] - cen, ey)
        for k in range(s):
            va = _dot(tips[cc, k], nf)
            vb = _dot(tips[cc, (k + 1) % s], nf)
            if (va > 0.0 and vb <= 0.0) or (va <= 0.0 and vb > 0.0):
                if nw >= 6 or nw >= 2 * (c + 1):
                    return -np.inf
                t = va / (va - vb)
                f = tips[cc, k] + t * (tips[cc, (k + 1) % s] - tips[cc, k])
                fx = _dot(f, ex)
                fy = _dot(f, ey)
                w[nw, 0] = fx
                w[nw, 1] = fy
                w[nw, 2] = px * fy - py * fx
                nw += 1
    if nw < 6:
        return -np.inf
    best = np.inf
    nrm = np.empty(3)
    for i in range(6):
        for j in range(i + 1, 6):
            for k in range(j + 1, 6):
                a0, a1, a2 = w[j, 0] - w[i, 0], w[j, 1] - w[i, 1], w[j, 2] - w[i, 2]
                b0, b1, b2 = w[k, 0] - w[i, 0], w[k, 1] - w[i, 1], w[k, 2] - w[i, 2]
                nrm[0] = a1 * b2 - a2 * b1
                nrm[1] = a2 * b0 - a0 * b2
                nrm[2] = a0 * b1 - a1 * b0
                nn = math.sqrt(_dot(nrm, nrm))
                if nn < 1e-14:
                    continue
                hmax = -np.inf
                hmin = np.inf
                for q in range(6):
                    v = _dot(nrm, w[q])
                    hmax = max(hmax, v)
                    hmin = min(hmin, v)
                best = min(best, min(hmax, -hmin) / nn)
    return best


_ROBUST = 1e-7  # margins above this let the planar criterion decide FC without the full candidate loop


@njit(cache=True, nogil=True)
def _decide(tri, r, u, t1, t2, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, sin_a, ang_c, ang_s,
            span, q_keep, geo, g, m, nf, hint):
    """Decide one triplet: returns (Q or a value <= q_keep, is_fc, next hint).

    Kept iff the value > q_keep (then it is the exact Q). FC iff Q > 1e-9: decided by the
    candidate loop when it runs to its end or drops to 1e-9, else by DESIGN.md's criterion
    (necessary conditions + planar force closure of the in-plane sectors) when every margin
    exceeds _ROBUST, else by finishing the candidate loop down to 1e-9.
    """
    margin = _prefilter(tri, r, u, t1, t2, cos_a, sin_a, ang_c, ang_s, span, nf)
    if margin < -_PREFILTER_SLACK:
        return 0.0, False, hint
    stop = max(q_keep, FC_EPS)
    q, ex = _triplet_q(tri, r, u, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, stop, geo, g, m, hint)
    if ex >= 0:
        hint = ex
    if q > stop:
        return q, True, hint
    if q <= FC_EPS:
        return q, False, hint
    if margin > _ROBUST:
        pq = _planar_q(tri, r, tips, nf)
        if pq > _ROBUST:
            return q, True, hint
        if pq < -_ROBUST:
            return q, False, hint
    q, ex = _triplet_q(tri, r, u, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, FC_EPS, geo, g, m, -1)
    return q, q > FC_EPS, hint


@njit(cache=True, nogil=True)
def _decide_block(i0, i1, r, u, t1, t2, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, sin_a,
                  ang_c, ang_s, span, q_keep, out_tri, out_q):
    """Decide every triplet i < j < k with i in [i0, i1), in lexicographic order.

    Writes kept triplets (Q > q_keep) to out_tri (cap, 3) int32 / out_q (cap,).
    Returns (n_kept, n_fc); n_kept = -1 when the buffer overflowed.
    """
    n = r.shape[0]
    kept = 0
    n_fc = 0
    cap = out_q.shape[0]
    tri = np.empty(3, dtype=np.int64)
    geo = np.zeros((5, 3))
    g = np.zeros((3, 3))
    m = np.zeros((3, 4))
    nf = np.zeros(3)
    hint = -1
    for i in range(i0, i1):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                tri[0] = i
                tri[1] = j
                tri[2] = k
                q, fc, hint = _decide(tri, r, u, t1, t2, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, sin_a,
                                      ang_c, ang_s, span, q_keep, geo, g, m, nf, hint)
                if fc:
                    n_fc += 1
                if q > q_keep and fc:
                    if kept >= cap:
                        return -1, n_fc
                    out_tri[kept, 0] = i
                    out_tri[kept, 1] = j
                    out_tri[kept, 2] = k
                    out_q[kept] = q
                    kept += 1
    return kept, n_fc


@njit(cache=True, nogil=True)
def _quality_many(tris, r, u, t1, t2, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, sin_a, ang_c, ang_s):
    """Exact Q (0 when not FC) for each row of tris (m, 3) int64: the full candidate loop."""
    out = np.zeros(tris.shape[0])
    span = np.array([1.0, 0.0, 0.0])
    geo = np.zeros((5, 3))
    g = np.zeros((3, 3))
    m = np.zeros((3, 4))
    nf = np.zeros(3)
    for i in range(tris.shape[0]):
        tri = tris[i]
        if _prefilter(tri, r, u, t1, t2, cos_a, sin_a, ang_c, ang_s, span, nf) < -_PREFILTER_SLACK:
            continue
        q, ex = _triplet_q(tri, r, u, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, FC_EPS, geo, g, m, -1)
        out[i] = q if q > FC_EPS else 0.0
    return out


def _args(cd: "ContactData") -> tuple:
    """The kernel's array arguments in order (r, u, t1, t2, tips, eq, ee, w1, w2, tables, cos, sin, angles)."""
    s = cd.tips.shape[1]
    ang = pyramid_angles(s)
    return (cd.r, cd.u, cd.t1, cd.t2, cd.tips, cd.eq, cd.ee, cd.w1, cd.w2, cd.qf, cd.ef, cd.ff, cd.w1f, cd.w2f,
            cd.cos_a, cd.sin_a, np.cos(ang), np.sin(ang))


def triplet_quality(cd: "ContactData", triplets: np.ndarray) -> np.ndarray:
    """Exact Q (0 when not FC) of triplets (m, 3) of contact ids into ContactData cd: (m,) float64."""
    tris = np.ascontiguousarray(np.asarray(triplets).reshape(-1, 3), dtype=np.int64)
    return _quality_many(tris, *_args(cd))


def triplet_decisions(cd: "ContactData", triplets: np.ndarray, q_keep: float) -> tuple[np.ndarray, np.ndarray]:
    """The enumeration's per-triplet decisions (value, is_fc) for triplets (m, 3): for tests and benchmarks."""
    tris = np.ascontiguousarray(np.asarray(triplets).reshape(-1, 3), dtype=np.int64)
    return _decide_many(tris, q_keep, *_args(cd))


@njit(cache=True, nogil=True)
def _decide_many(tris, q_keep, r, u, t1, t2, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, sin_a, ang_c, ang_s):
    vals = np.zeros(tris.shape[0])
    fcs = np.zeros(tris.shape[0], dtype=np.bool_)
    span = np.array([1.0, 0.0, 0.0])
    geo = np.zeros((5, 3))
    g = np.zeros((3, 3))
    m = np.zeros((3, 4))
    nf = np.zeros(3)
    hint = -1
    for i in range(tris.shape[0]):
        v, fc, hint = _decide(tris[i], r, u, t1, t2, tips, eq, ee, w1, w2, qf, ef, ff, w1f, w2f, cos_a, sin_a,
                              ang_c, ang_s, span, q_keep, geo, g, m, nf, hint)
        vals[i] = v
        fcs[i] = fc
    return vals, fcs


def grasp_quality(points, normals, tangents, com, rho, mu, s) -> np.ndarray:
    """Exact Ferrari-Canny Q of grasps given by their three contacts.

    points, normals, tangents: (m, 3, 3) float64, part frame (mm; outward unit
    normals; unit t1 per the tangent rule); com: (3,) mm; rho: mm; mu, s as in
    DESIGN.md. Returns (m,) float64: Q, or 0 where the grasp is not in force
    closure (Q <= 1e-9).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cd = contact_data(points, np.asarray(normals, dtype=np.float64).reshape(-1, 3),
                      np.asarray(tangents, dtype=np.float64).reshape(-1, 3), com, rho, mu, s)
    return triplet_quality(cd, np.arange(points.shape[0]).reshape(-1, 3))


@dataclass(frozen=True)
class Enumeration:
    """Result of deciding every triplet of a part's contacts.

    triplets: (k, 3) int32 contact ids i < j < k in lexicographic order;
    quality: (k,) float64 exact Q (> q_keep); n_triplets: C(n, 3); n_fc: number
    with Q > 1e-9 (among those inside the gripper limits).
    """

    triplets: np.ndarray
    quality: np.ndarray
    n_triplets: int
    n_fc: int


def triplet_blocks(n: int, target: int = 200_000) -> list[tuple[int, int]]:
    """Split first indices 0..n-1 into ranges of about ``target`` triplets each.

    Depends on n alone, so results never depend on the number of workers.
    """
    blocks, start, acc = [], 0, 0
    for i in range(n):
        acc += (n - i - 1) * (n - i - 2) // 2
        if acc >= target or i == n - 1:
            blocks.append((start, i + 1))
            start, acc = i + 1, 0
    return blocks


def enumerate_fcgs(cd: "ContactData", q_keep: float, max_span_mm: float = 0.0, min_spacing_mm: float = 0.0,
                   rho: float = 1.0, workers: int | None = None, progress=None) -> Enumeration:
    """Decide all C(n,3) triplets; keep those with Q > q_keep (exact).

    cd: ContactData of the part's n contacts; rho: the torque scale in mm (for the
    gripper limits, in mm; 0 = off); workers: threads (default: all cores);
    progress(done_triplets, total) is called after each block, in block order.
    """
    n = cd.r.shape[0]
    total = n * (n - 1) * (n - 2) // 6
    args = _args(cd)
    span = np.array([float(rho), float(max_span_mm), float(min_spacing_mm)])

    def run(block):
        i0, i1 = block
        size = sum((n - i - 1) * (n - i - 2) // 2 for i in range(i0, i1))
        cap = max(1024, size // 8)
        while True:
            out_tri = np.empty((cap, 3), dtype=np.int32)
            out_q = np.empty(cap)
            kept, n_fc = _decide_block(i0, i1, *args, span, float(q_keep), out_tri, out_q)
            if kept >= 0:
                return out_tri[:kept].copy(), out_q[:kept].copy(), n_fc, size
            cap = max(size, 1)

    workers = workers or os.cpu_count() or 1
    tris, qs, fc, done = [], [], 0, 0
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for t, q, f, size in pool.map(run, triplet_blocks(n)):
            tris.append(t)
            qs.append(q)
            fc += f
            done += size
            if progress is not None:
                progress(done, total)
    triplets = np.concatenate(tris) if tris else np.empty((0, 3), dtype=np.int32)
    quality = np.concatenate(qs) if qs else np.empty(0)
    return Enumeration(triplets=triplets, quality=quality, n_triplets=total, n_fc=int(fc))
