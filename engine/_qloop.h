/* The candidate facets of the quality kernel: the loop over them, remembered candidates, decisions.

   The math (candidates, facet test, force-closure rules and their proofs, array layout) is in
   engine/quality.py's docstring, the layout in _qlayout.h. C99, included by _qvariant.h.
   Candidate index: (cc s + ke) s + kv for polygon + edge + vertex, 6 s^2 + (e0 s + e1) s + e2 for
   edge + edge + edge.
*/
#ifndef GRIPDESIGN_QLOOP_H
#define GRIPDESIGN_QLOOP_H

#include "_qscan.h"

/* a[c, row, k] . d for fv */
static inline double dv(const Parts *P, int64_t c, int row, int64_t k, double d0, double d1, double d2)
{
    return FV(P, c, row, k, 0) * d0 + FV(P, c, row, k, 1) * d1 + FV(P, c, row, k, 2) * d2;
}

/* ru[c, row] . d */
static inline double du(const Parts *P, int64_t c, int row, double d0, double d1, double d2)
{
    return RU(P, c, row, 0) * d0 + RU(P, c, row, 1) * d1 + RU(P, c, row, 2) * d2;
}

/* r_a - r_b */
#define DR(P, a, b, x0, x1, x2)                  \
    double x0 = RU(P, a, R, 0) - RU(P, b, R, 0); \
    double x1 = RU(P, a, R, 1) - RU(P, b, R, 1); \
    double x2 = RU(P, a, R, 2) - RU(P, b, R, 2)

/* Fill s3[GEO:GEO+5] for triplet tri: N = d01 x d02, M = N x d01, (1/|N|^2, 1/|M|^2, 0), d01, d02. */
static void geometry(const int64_t *tri, const Parts *P, double *restrict s3)
{
    DR(P, tri[0], tri[1], d0, d1, d2);
    DR(P, tri[0], tri[2], e0, e1, e2);
    double n0 = d1 * e2 - d2 * e1, n1 = d2 * e0 - d0 * e2, n2 = d0 * e1 - d1 * e0;
    double m0 = n1 * d2 - n2 * d1, m1 = n2 * d0 - n0 * d2, m2 = n0 * d1 - n1 * d0;
    S3(GEO, 0) = n0, S3(GEO, 1) = n1, S3(GEO, 2) = n2;
    S3(GEO + 1, 0) = m0, S3(GEO + 1, 1) = m1, S3(GEO + 1, 2) = m2;
    S3(GEO + 2, 0) = 1.0 / (n0 * n0 + n1 * n1 + n2 * n2), S3(GEO + 2, 1) = 1.0 / (m0 * m0 + m1 * m1 + m2 * m2);
    S3(GEO + 3, 0) = d0, S3(GEO + 3, 1) = d1, S3(GEO + 3, 2) = d2;
    S3(GEO + 4, 0) = e0, S3(GEO + 4, 1) = e1, S3(GEO + 4, 2) = e2;
}

/* |a|^2 of the direction whose per-contact normals g are rows G..G+2 of s3. a_t is recovered from
   g0 - g1 = a_t x d01 and g0 - g2 = a_t x d02 in the basis (d01, d02, N) of geometry();
   a_f = g0 - a_t x r0. */
static inline double a_norm2(const int64_t *tri, const Parts *P, const double *restrict s3)
{
    double x = 0.0, y = 0.0, z = 0.0;
    for (int c = 0; c < 3; c++) {
        x += (S3(G, c) - S3(G + 2, c)) * S3(GEO, c);
        y -= (S3(G, c) - S3(G + 1, c)) * S3(GEO, c);
        z += (S3(G, c) - S3(G + 1, c)) * S3(GEO + 1, c);
    }
    x *= S3(GEO + 2, 0);
    y *= S3(GEO + 2, 0);
    z *= S3(GEO + 2, 1);
    double at0 = x * S3(GEO + 3, 0) + y * S3(GEO + 4, 0) + z * S3(GEO, 0);
    double at1 = x * S3(GEO + 3, 1) + y * S3(GEO + 4, 1) + z * S3(GEO, 1);
    double at2 = x * S3(GEO + 3, 2) + y * S3(GEO + 4, 2) + z * S3(GEO, 2);
    int64_t t0 = tri[0];
    double af0 = S3(G, 0) - (at1 * RU(P, t0, R, 2) - at2 * RU(P, t0, R, 1));
    double af1 = S3(G, 1) - (at2 * RU(P, t0, R, 0) - at0 * RU(P, t0, R, 2));
    double af2 = S3(G, 2) - (at0 * RU(P, t0, R, 1) - at1 * RU(P, t0, R, 0));
    return af0 * af0 + af1 * af1 + af2 * af2 + at0 * at0 + at1 * at1 + at2 * at2;
}

/* min(best, num / sqrt(n2)), the square root taken only when the candidate can win; a degenerate
   direction (n2 not in (0, inf)) is ignored. */
static inline double lower(double best, double num, double n2)
{
    if (!((n2 > 0.0) & (n2 < INFINITY)))
        return best;
    if ((num <= 0.0) | (best == INFINITY) | ((best > 0.0) & (num * num < best * best * n2)))
        return fmin2(best, num / sqrt(n2));
    return best;
}

/* v of polygon + polygon candidate p (0..2): zero moment about the line through contacts p, p+1. */
static inline double poly_poly(const int64_t *tri, const Parts *P, int p)
{
    int64_t a = tri[p], b = tri[(p + 1) % 3], kk = tri[(p + 2) % 3];
    DR(P, b, a, d0, d1, d2);
    DR(P, kk, a, e0, e1, e2);
    double gk0 = d1 * e2 - d2 * e1, gk1 = d2 * e0 - d0 * e2, gk2 = d0 * e1 - d1 * e0;
    double f0 = RU(P, a, R, 1) * d2 - RU(P, a, R, 2) * d1;
    double f1 = RU(P, a, R, 2) * d0 - RU(P, a, R, 0) * d2;
    double f2 = RU(P, a, R, 0) * d1 - RU(P, a, R, 1) * d0;
    double norm = sqrt(f0 * f0 + f1 * f1 + f2 * f2 + d0 * d0 + d1 * d1 + d2 * d2);
    double hmax = 0.0, hmin = 0.0;
    for (int64_t k = 0; k < SIDES(P); k++) {
        double v = dv(P, kk, TIP, k, gk0, gk1, gk2);
        hmax = fmax2(hmax, v);
        hmin = fmin2(hmin, v);
    }
    return fmin2(hmax, -hmin) / norm;
}

/* Positions in tri (pp, pe, pv) and contact ids (cp, ce, cv) of the polygon, edge and vertex
   contacts of role assignment cc = 2 pp + eo. */
typedef struct { int pp, pe, pv; int64_t cp, ce, cv; } Roles;

static inline Roles pev_roles(const int64_t *tri, int cc)
{
    Roles o;
    int eo = cc % 2;
    o.pp = cc / 2;
    o.pe = (o.pp + 1 + eo) % 3;
    o.pv = (o.pp + 2 - eo) % 3;
    o.cp = tri[o.pp], o.ce = tri[o.pe], o.cv = tri[o.pv];
    return o;
}

/* Null vector (lambda, mu, nu1, nu2) of rows [a0, a1, 0, 0], [b0, 0, b2, b3], [c0, c1, c2, c3]:
   the signed 3x3 minors with the structural zeros dropped (same values as the full formula). */
static inline void pev_null(double a0, double a1, double b0, double b2, double b3, double c0, double c1, double c2,
                            double c3, double m23, double *lam, double *mu, double *nu1, double *nu2)
{
    double m02 = b0 * c2 - b2 * c0;
    double m03 = b0 * c3 - b3 * c0;
    double m12 = -(b2 * c1);
    double m13 = -(b3 * c1);
    *lam = a1 * m23;
    *mu = -(a0 * m23);
    *nu1 = a0 * m13 - a1 * m03;
    *nu2 = -(a0 * m12 - a1 * m02);
}

/* Write the per-contact normals g of the polygon + edge + vertex hyperplane with null vector
   (lam, mu, nu1, nu2) to s3[G:G+3]; return |a|^2 (its offset is b = lam cos(alpha)). */
static inline double pev_g(const int64_t *tri, const Parts *P, double *restrict s3, double cos_a, Roles o, int64_t ke,
                           int64_t kv, double lam, double mu, double nu1, double nu2)
{
    double lc = lam * cos_a;
    for (int x = 0; x < 3; x++) {
        S3(G + o.pp, x) = lam * RU(P, o.cp, U, x);
        S3(G + o.pe, x) = lc * FV(P, o.ce, EQ, ke, x) + mu * FV(P, o.ce, EE, ke, x);
        S3(G + o.pv, x) = lc * FV(P, o.cv, TIP, kv, x) + nu1 * FV(P, o.cv, W1, kv, x) + nu2 * FV(P, o.cv, W2, kv, x);
    }
    return a_norm2(tri, P, s3);
}

/* min(h(a), h(-a)) over all 3s tips for that hyperplane (b = lc); used when side() is 0. */
static inline double pev_h(const Parts *P, Roles o, int64_t ke, int64_t kv, double lc, double mu, double nu1,
                           double nu2)
{
    double hmax = lc, hmin = lc;
    for (int64_t k = 0; k < SIDES(P); k++) {
        double v = lc * FT(P, o.ce, QF, ke, k) + mu * FT(P, o.ce, EF, ke, k);
        hmax = fmax2(hmax, v);
        hmin = fmin2(hmin, v);
        v = lc * FT(P, o.cv, FF, kv, k) + nu1 * FT(P, o.cv, W1F, kv, k) + nu2 * FT(P, o.cv, W2F, kv, k);
        hmax = fmax2(hmax, v);
        hmin = fmin2(hmin, v);
    }
    return fmin2(hmax, -hmin);
}

/* +1 / -1 when the three facet-test values are all strictly below / above -tol / tol, else 0. */
static inline double side(double d0, double d1, double d2, double tol)
{
    if ((d0 < -tol) & (d1 < -tol) & (d2 < -tol))
        return 1.0;
    if ((d0 > tol) & (d1 > tol) & (d2 > tol))
        return -1.0;
    return 0.0;
}

/* Test values strictly on both sides: no facet (engine/quality.py, "Facet test"). */
static inline int no_facet(double d0, double d1, double d2, double tol)
{
    return (fmax2(d0, fmax2(d1, d2)) > tol) & (fmin2(d0, fmin2(d1, d2)) < -tol);
}

/* v of the one polygon + edge + vertex candidate (cc, ke, kv), inf when no facet: pev_loop's
   arithmetic for it, operation for operation, so the same bits (tests/test_pruning.py). */
static double pev_one(const int64_t *tri, const Parts *P, double cos_a, double *restrict s3, int cc, int64_t ke, int64_t kv)
{
    Roles o = pev_roles(tri, cc);
    int64_t ce = o.ce, cv = o.cv;
    DR(P, o.cp, cv, p0, p1, p2);
    DR(P, ce, cv, e0, e1, e2);
    DR(P, o.cp, ce, q0, q1, q2);
    double w1 = dv(P, cv, W1, kv, p0, p1, p2), w2 = dv(P, cv, W2, kv, p0, p1, p2);
    double w1e = dv(P, cv, W1, kv, e0, e1, e2), w2e = dv(P, cv, W2, kv, e0, e1, e2);
    double a0 = du(P, o.cp, U, q0, q1, q2) - cos_a * dv(P, ce, EQ, ke, q0, q1, q2);
    double lam, mu, nu1, nu2;
    pev_null(a0, -dv(P, ce, EE, ke, q0, q1, q2), du(P, o.cp, U, p0, p1, p2) - cos_a * dv(P, cv, TIP, kv, p0, p1, p2),
             -w1, -w2, cos_a * (dv(P, ce, EQ, ke, e0, e1, e2) - dv(P, cv, TIP, kv, e0, e1, e2)),
             dv(P, ce, EE, ke, e0, e1, e2), -w1e, -w2e, w1 * w2e - w2 * w1e, &lam, &mu, &nu1, &nu2);
    double lc = lam * cos_a;
    double tol = FACET_TOL * (fabs(lam) + fabs(mu) + fabs(nu1) + fabs(nu2));
    double de = lc * CK(P, ce, ke, 0) + mu * CK(P, ce, ke, 1);
    double dv1 = lc * CK(P, cv, kv, 2) + nu1 * CK(P, cv, kv, 3) + nu2 * CK(P, cv, kv, 4);
    double dv2 = lc * CK(P, cv, kv, 5) + nu1 * CK(P, cv, kv, 6) + nu2 * CK(P, cv, kv, 7);
    if (no_facet(de, dv1, dv2, tol))
        return INFINITY;
    double n2 = pev_g(tri, P, s3, cos_a, o, ke, kv, lam, mu, nu1, nu2);
    double sd = side(de, dv1, dv2, tol);
    double num = sd == 0.0 ? pev_h(P, o, ke, kv, lc, mu, nu1, nu2) : sd * lc;
    return lower(INFINITY, num, n2);
}

/* Every polygon + edge + vertex candidate, skipping non-facets; the polygon contact runs over the
   positions order (a permutation of 0, 1, 2; polygon_order()).
   Unknowns (lambda, mu_E, nu1, nu2); rows (g_P - g_E).d_PE = 0, (g_P - g_V).d_PV = 0,
   (g_E - g_V).d_EV = 0 with g_P = lambda u_P, b = lambda cos(alpha), g_E = b q_E + mu_E e_E,
   g_V = b f_V + nu1 w1_V + nu2 w2_V. Returns the running minimum (once it is <= stop: at once,
   with that candidate's index in tri[STOP]). */
static double pev_loop(int64_t *tri, const Parts *P, double cos_a, double *restrict s3, double *restrict ss, double stop, double best,
                       const int order[3])
{
    int64_t s = SIDES(P);
    for (int r = 0; r < 6; r++) {
        int cc = 2 * order[r / 2] + r % 2;
        Roles o = pev_roles(tri, cc);
        int64_t ce = o.ce, cv = o.cv;
        DR(P, o.cp, cv, p0, p1, p2); /* d_PV */
        DR(P, ce, cv, e0, e1, e2);   /* d_EV */
        DR(P, o.cp, ce, q0, q1, q2); /* d_PE */
        for (int64_t kv = 0; kv < s; kv++) { /* rows b, c restricted to vertex kv (VT rows 0..6) */
            SS(VT, kv) = dv(P, cv, TIP, kv, p0, p1, p2);
            SS(VT + 1, kv) = dv(P, cv, W1, kv, p0, p1, p2);
            SS(VT + 2, kv) = dv(P, cv, W2, kv, p0, p1, p2);
            SS(VT + 3, kv) = dv(P, cv, TIP, kv, e0, e1, e2);
            SS(VT + 4, kv) = dv(P, cv, W1, kv, e0, e1, e2);
            SS(VT + 5, kv) = dv(P, cv, W2, kv, e0, e1, e2);
            SS(VT + 6, kv) = SS(VT + 1, kv) * SS(VT + 5, kv) - SS(VT + 2, kv) * SS(VT + 4, kv); /* m23 */
        }
        double up_pe = du(P, o.cp, U, q0, q1, q2);
        double up_pv = du(P, o.cp, U, p0, p1, p2);
        for (int64_t ke = 0; ke < s; ke++) {
            double a0 = up_pe - cos_a * dv(P, ce, EQ, ke, q0, q1, q2);
            double a1 = -dv(P, ce, EE, ke, q0, q1, q2);
            double qe_ev = dv(P, ce, EQ, ke, e0, e1, e2);
            double c1 = dv(P, ce, EE, ke, e0, e1, e2);
            double eq2 = CK(P, ce, ke, 0), ee2 = CK(P, ce, ke, 1);
            for (int64_t kv = 0; kv < s; kv++) {
                double lam, mu, nu1, nu2;
                pev_null(a0, a1, up_pv - cos_a * SS(VT, kv), -SS(VT + 1, kv), -SS(VT + 2, kv),
                         cos_a * (qe_ev - SS(VT + 3, kv)), c1, -SS(VT + 4, kv), -SS(VT + 5, kv), SS(VT + 6, kv), &lam,
                         &mu, &nu1, &nu2);
                double lc = lam * cos_a;
                double tol = FACET_TOL * (fabs(lam) + fabs(mu) + fabs(nu1) + fabs(nu2));
                double de = lc * eq2 + mu * ee2;
                double dv1 = lc * CK(P, cv, kv, 2) + nu1 * CK(P, cv, kv, 3) + nu2 * CK(P, cv, kv, 4);
                double dv2 = lc * CK(P, cv, kv, 5) + nu1 * CK(P, cv, kv, 6) + nu2 * CK(P, cv, kv, 7);
                if (no_facet(de, dv1, dv2, tol))
                    continue;
                double n2 = pev_g(tri, P, s3, cos_a, o, ke, kv, lam, mu, nu1, nu2);
                double sd = side(de, dv1, dv2, tol);
                double num;
                if (sd == 0.0)
                    num = pev_h(P, o, ke, kv, lc, mu, nu1, nu2);
                else
                    num = sd * lc; /* h(a) = b (side +1) or h(-a) = -b (side -1): engine/quality.py */
                best = lower(best, num, n2);
                if (best <= stop) {
                    tri[STOP] = (cc * s + ke) * s + kv;
                    return best;
                }
            }
        }
    }
    return best;
}

static const int E3_I[3] = {0, 0, 1}, E3_J[3] = {1, 2, 2}; /* the rows (i, j) of the edge + edge + edge system */

/* ss[ED + 3 plane + row, e]: per row (i, j) in ((0, 1), (0, 2), (1, 2)) with d = r_i - r_j, e . d and
   q . d of the first contact's edges (planes 0, 1), then of the second's (2, 3). */
static inline void e3_setup(const int64_t *tri, const Parts *P, double *restrict ss)
{
    int64_t s = SIDES(P);
    for (int row = 0; row < 3; row++) {
        int64_t ci = tri[E3_I[row]], cj = tri[E3_J[row]];
        DR(P, ci, cj, d0, d1, d2);
        for (int64_t e = 0; e < s; e++) {
            SS(ED + row, e) = dv(P, ci, EE, e, d0, d1, d2);
            SS(ED + 3 + row, e) = dv(P, ci, EQ, e, d0, d1, d2);
            SS(ED + 6 + row, e) = dv(P, cj, EE, e, d0, d1, d2);
            SS(ED + 9 + row, e) = dv(P, cj, EQ, e, d0, d1, d2);
        }
    }
}

/* e3_setup's entries of row (i, j) for edge ea of contact i and edge eb of contact j. */
static inline void e3_row(const int64_t *tri, const Parts *P, double *restrict ss, int row, int64_t ea, int64_t eb)
{
    int64_t s = SIDES(P), ci = tri[E3_I[row]], cj = tri[E3_J[row]];
    DR(P, ci, cj, d0, d1, d2);
    SS(ED + row, ea) = dv(P, ci, EE, ea, d0, d1, d2);
    SS(ED + 3 + row, ea) = dv(P, ci, EQ, ea, d0, d1, d2);
    SS(ED + 6 + row, eb) = dv(P, cj, EE, eb, d0, d1, d2);
    SS(ED + 9 + row, eb) = dv(P, cj, EQ, eb, d0, d1, d2);
}

/* Null vector (mu0, mu1, mu2, b) of rows [a0, a1, 0, a3], [b0, 0, b2, b3], [0, c1, c2, c3]
   (row (i, j): (g_i - g_j) . (r_i - r_j) = 0 with g_c = b q_c + mu_c e_c), structural zeros dropped. */
static inline void e3_null(const double *restrict ss, int64_t s, int64_t e0, int64_t e1, int64_t e2, double *n0, double *n1,
                           double *n2, double *b)
{
    double a0 = SS(ED, e0), a1 = -SS(ED + 6, e1), a3 = SS(ED + 3, e0) - SS(ED + 9, e1);
    double b0 = SS(ED + 1, e0), b2 = -SS(ED + 7, e2), b3 = SS(ED + 4, e0) - SS(ED + 10, e2);
    double c1 = SS(ED + 2, e1), c2 = -SS(ED + 8, e2), c3 = SS(ED + 5, e1) - SS(ED + 11, e2);
    double m02 = b0 * c2;
    double m03 = b0 * c3;
    double m12 = -(b2 * c1);
    double m13 = -(b3 * c1);
    double m23 = b2 * c3 - b3 * c2;
    *n0 = a1 * m23 + a3 * m12;
    *n1 = -(a0 * m23 + a3 * m02);
    *n2 = a0 * m13 - a1 * m03 + a3 * (b0 * c1);
    *b = -(a0 * m12 - a1 * m02);
}

/* Write the per-contact normals g of the edge + edge + edge hyperplane with null vector
   (mu0, mu1, mu2, b) to s3[G:G+3]; return |a|^2. */
static inline double e3_g(const int64_t *tri, const Parts *P, double *restrict s3, const int64_t e[3], const double m[3],
                          double b)
{
    for (int c = 0; c < 3; c++) {
        int64_t cc = tri[c];
        for (int x = 0; x < 3; x++)
            S3(G + c, x) = b * FV(P, cc, EQ, e[c], x) + m[c] * FV(P, cc, EE, e[c], x);
    }
    return a_norm2(tri, P, s3);
}

/* min(h(a), h(-a)) over all 3s tips for that hyperplane; used when side() is 0. */
static inline double e3_h(const int64_t *tri, const Parts *P, const int64_t e[3], const double m[3], double b)
{
    double hmax = -INFINITY, hmin = INFINITY;
    for (int c = 0; c < 3; c++) {
        int64_t cc = tri[c];
        for (int64_t k = 0; k < SIDES(P); k++) {
            double v = b * FT(P, cc, QF, e[c], k) + m[c] * FT(P, cc, EF, e[c], k);
            hmax = fmax2(hmax, v);
            hmin = fmin2(hmin, v);
        }
    }
    return fmin2(hmax, -hmin);
}

/* The candidate (e0, e1, e2) from its null vector: inf when no facet, else its v (best so far: inf). */
static inline double e3_value(const int64_t *tri, const Parts *P, double *restrict s3, const int64_t e[3], const double m[3],
                              double b, double best)
{
    double tol = FACET_TOL * (fabs(m[0]) + fabs(m[1]) + fabs(m[2]) + fabs(b));
    double d0 = b * CK(P, tri[0], e[0], 0) + m[0] * CK(P, tri[0], e[0], 1);
    double d1 = b * CK(P, tri[1], e[1], 0) + m[1] * CK(P, tri[1], e[1], 1);
    double d2 = b * CK(P, tri[2], e[2], 0) + m[2] * CK(P, tri[2], e[2], 1);
    if (no_facet(d0, d1, d2, tol))
        return best; /* test values strictly on both sides: no facet */
    double a2 = e3_g(tri, P, s3, e, m, b);
    double sd = side(d0, d1, d2, tol);
    double num;
    if (sd == 0.0)
        num = e3_h(tri, P, e, m, b);
    else
        num = sd * b; /* h(a) = b (side +1) or h(-a) = -b (side -1): engine/quality.py */
    return lower(best, num, a2);
}

/* v of the one edge + edge + edge candidate (e0, e1, e2), inf when no facet: e3_loop's arithmetic
   for it (only the rows it reads are filled), so the same bits (tests/test_pruning.py). */
static double e3_one(const int64_t *tri, const Parts *P, double *restrict s3, double *restrict ss, int64_t e0, int64_t e1, int64_t e2)
{
    int64_t e[3] = {e0, e1, e2};
    double m[3], b;
    e3_row(tri, P, ss, 0, e0, e1);
    e3_row(tri, P, ss, 1, e0, e2);
    e3_row(tri, P, ss, 2, e1, e2);
    e3_null(ss, SIDES(P), e0, e1, e2, &m[0], &m[1], &m[2], &b);
    return e3_value(tri, P, s3, e, m, b, INFINITY);
}

/* Every edge + edge + edge candidate, skipping non-facets: the running minimum, as pev_loop. */
static double e3_loop(int64_t *tri, const Parts *P, double *restrict s3, double *restrict ss, double stop, double best)
{
    int64_t s = SIDES(P);
    e3_setup(tri, P, ss);
    for (int64_t e0 = 0; e0 < s; e0++) {
        for (int64_t e1 = 0; e1 < s; e1++) {
            for (int64_t e2 = 0; e2 < s; e2++) {
                int64_t e[3] = {e0, e1, e2};
                double m[3], b;
                e3_null(ss, s, e0, e1, e2, &m[0], &m[1], &m[2], &b);
                best = e3_value(tri, P, s3, e, m, b, best);
                if (best <= stop) {
                    tri[STOP] = 6 * s * s + (e0 * s + e1) * s + e2;
                    return best;
                }
            }
        }
    }
    return best;
}

/* Put candidate h first in tri's list of remembered candidates, dropping entry r. */
static inline void remember(int64_t *tri, int64_t h, int r)
{
    for (int x = r; x > 0; x--)
        tri[HINTS + x] = tri[HINTS + x - 1];
    tri[HINTS] = h;
}

/* Empty tri's list of remembered candidates and their counts. */
static inline void forget(int64_t *tri)
{
    tri[CALLS] = 0;
    for (int r = 0; r < NHINT; r++) {
        tri[HINTS + r] = -1;
        tri[TRIED + r] = 0;
        tri[HITS + r] = 0;
    }
}

/* The first remembered candidate's v below lim (moved to the front of the list), else inf.
   Position r is tried only while it pays: while at least 1 in 8 of its tries (tri[TRIED + r]) hit
   (tri[HITS + r]), and on every PROBE-th call; both counts halve at HALVE. */
static inline double hinted(int64_t *tri, const Parts *P, double cos_a, double *restrict s3, double *restrict ss, double lim)
{
    int64_t s = SIDES(P);
    tri[CALLS] += 1;
    int probe = tri[CALLS] % PROBE == 0;
    for (int r = 0; r < NHINT; r++) {
        int64_t h = tri[HINTS + r];
        if (h < 0 || !(probe || 8 * tri[HITS + r] >= tri[TRIED + r]))
            break;
        tri[TRIED + r] += 1;
        if (tri[TRIED + r] >= HALVE) {
            tri[TRIED + r] /= 2;
            tri[HITS + r] /= 2;
        }
        double v;
        if (h < 6 * s * s) {
            v = pev_one(tri, P, cos_a, s3, (int)(h / (s * s)), (h / s) % s, h % s);
        } else {
            int64_t x = h - 6 * s * s;
            v = e3_one(tri, P, s3, ss, x / (s * s), (x / s) % s, x % s);
        }
        if (v < lim) {
            tri[HITS + r] += 1;
            remember(tri, h, r);
            return v;
        }
    }
    return INFINITY;
}

/* The positions in tri to try as the polygon contact, in order: first the contact whose polygon +
   polygon value (the rotation about the line through the other two: candidate p moves contact
   p + 2) is largest. A measured heuristic (the early stop comes 1.2x-3x sooner on box-, bottle- and
   sphere-like parts); it changes only where the loop stops. */
static inline void polygon_order(double v0, double v1, double v2, int order[3])
{
    int a = 2, b = 0, c = 1, t; /* moving contacts of candidates 0, 1, 2, ranked by value (descending, stable) */
    double tv;
    if (v1 > v0) {
        t = a, a = b, b = t;
        tv = v0, v0 = v1, v1 = tv;
    }
    if (v2 > v1) {
        t = b, b = c, c = t;
        tv = v1, v1 = v2, v2 = tv;
        if (v1 > v0)
            t = a, a = b, b = t;
    }
    order[0] = a, order[1] = b, order[2] = c;
}

/* Minimum of v over all 3 + 6 s^2 + s^3 candidates (278 for s = 5); stops once it is <= stop.
   The value is exactly Q when it is > stop and the grasp is in force closure, and <= stop otherwise
   (then Q <= stop). The candidate order changes only where the loop stops, never the minimum.
   use_hints: first try the remembered candidates in tri (engine/quality.py, "Remembered candidates"):
   one below stop (1 - HINT_SLACK) decides "Q <= stop" at once; else the loop runs as without them,
   and where it stops is remembered. */
static double triplet_q(int64_t *tri, const Parts *P, double cos_a, double stop, double *restrict s3, double *restrict ss,
                        int use_hints)
{
    double v0 = poly_poly(tri, P, 0), v1 = poly_poly(tri, P, 1), v2 = poly_poly(tri, P, 2);
    double best = fmin2(v0, fmin2(v1, v2));
    int order[3];
    if (best <= stop)
        return best;
    geometry(tri, P, s3);
    if (use_hints) {
        double v = hinted(tri, P, cos_a, s3, ss, stop * (1.0 - HINT_SLACK));
        if (v < INFINITY)
            return v;
        tri[STOP] = -1;
    }
    polygon_order(v0, v1, v2, order);
    best = pev_loop(tri, P, cos_a, s3, ss, stop, best, order);
    if (best > stop)
        best = e3_loop(tri, P, s3, ss, stop, best);
    if (use_hints && best <= stop && tri[STOP] >= 0)
        remember(tri, tri[STOP], NHINT - 1);
    return best;
}

/* Decide one triplet: Q or a value <= q_keep; *fc: in force closure.
   Kept iff the value > q_keep (then it is the exact Q). FC iff Q > 1e-9: decided by the necessary
   conditions + planar force closure of the in-plane sectors when every margin exceeds ROBUST (not
   FC: no candidate loop at all), else by the candidate loop when it runs to its end or drops to
   1e-9, else by finishing it down to 1e-9. */
static inline double decide(int64_t *tri, const Parts *P, double cos_a, double sin_a, Span span, double q_keep,
                            double *restrict s3, double *restrict ss, int *fc)
{
    double margin = prefilter(tri, P, sin_a, span, s3);
    *fc = 0;
    if (margin < -PREFILTER_SLACK)
        return 0.0;
    int planar = margin > ROBUST ? planar_fc(tri, P, s3, ROBUST) : 0;
    if (planar < 0)
        return 0.0; /* robustly not in planar force closure: not FC (engine/quality.py) */
    double stop = fmax2(q_keep, FC_EPS);
    double q = triplet_q(tri, P, cos_a, stop, s3, ss, 0);
    if (q > stop) {
        *fc = 1;
        return q;
    }
    if (q <= FC_EPS)
        return q;
    if (planar > 0) {
        *fc = 1;
        return q;
    }
    q = triplet_q(tri, P, cos_a, FC_EPS, s3, ss, 0);
    *fc = q > FC_EPS;
    return q;
}

/* The kept decision alone (no force-closure count), after pair_scan_q: a value > max(q_keep, 1e-9)
   iff Q is, and then it is the exact Q. The gripper limits exactly, then the candidate loop stopping
   at the bound (a grasp not in force closure has a candidate with v <= 0; prefilter's other tests
   are implied by pair_scan_q and the first candidates). */
static inline double decide_kept(int64_t *tri, const Parts *P, double cos_a, Span span, double q_keep, double *restrict s3,
                                 double *restrict ss)
{
    if (!in_limits(tri, P, span))
        return 0.0;
    return triplet_q(tri, P, cos_a, fmax2(q_keep, FC_EPS), s3, ss, 1);
}

#endif
