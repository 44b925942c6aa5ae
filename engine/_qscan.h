/* Pair scans and force-closure tests of the quality kernel (C99; engine/_qkernel.c).

   The math is in engine/quality.py's docstring ("Force closure", "Pruning by the bound"); the
   layout in _qlayout.h. Every function evaluates its expressions in the order written, operation
   for operation, and the build forbids contraction into fused multiply-adds (setup.py): the results
   are the IEEE double results of exactly these formulas, the same bits on every machine.
*/
#ifndef GRIPDESIGN_QSCAN_H
#define GRIPDESIGN_QSCAN_H

#include "_qlayout.h"

/* Python's max(a, b) and min(a, b) for floats (the kernel's definition): b if b > a (b < a), else a. */
static inline double fmax2(double a, double b) { return b > a ? b : a; }
static inline double fmin2(double a, double b) { return b < a ? b : a; }

/* pair_scan's thresholds, each looser than prefilter's by a relative 1e-9 or more. */
static inline Limits scan_limits(double sin_a, Span span)
{
    double rho = span.rho, t;
    Limits lim;
    lim.thr = sin_a + SCAN_SLACK;
    lim.coll = 0.5e-12;
    if (span.max_span <= 0.0) {
        lim.hi = INFINITY;
    } else {
        t = span.max_span / rho;
        lim.hi = t * t * (1.0 + SCAN_SLACK);
    }
    if (span.min_spacing <= 0.0) {
        lim.lo = -1.0;
    } else {
        t = span.min_spacing / rho;
        lim.lo = t * t * (1.0 - SCAN_SLACK);
    }
    return lim;
}

/* Contact k against the pair (i, j) of a pair scan (rx, ry, rz: the rows of rt; d = r_j - r_i):
   e = r_k - r_i, the triangle's normal N = d x e, and the squared edge lengths l2 = |e|^2 and
   l3 = |r_k - r_j|^2, in the scans' order of operations. */
typedef struct {
    double e0, e1, e2, n0, n1, n2, l2, l3;
} Third;

static inline Third third_contact(const double *restrict rx, const double *restrict ry, const double *restrict rz,
                                  int64_t i, int64_t j, int64_t k, double d0, double d1, double d2)
{
    Third t;
    double f0 = rx[k] - rx[j], f1 = ry[k] - ry[j], f2 = rz[k] - rz[j];
    t.e0 = rx[k] - rx[i];
    t.e1 = ry[k] - ry[i];
    t.e2 = rz[k] - rz[i];
    t.n0 = d1 * t.e2 - d2 * t.e1;
    t.n1 = d2 * t.e0 - d0 * t.e2;
    t.n2 = d0 * t.e1 - d1 * t.e0;
    t.l2 = t.e0 * t.e0 + t.e1 * t.e1 + t.e2 * t.e2;
    t.l3 = f0 * f0 + f1 * f1 + f2 * f2;
    return t;
}

/* ok[k] (k > j): (i, j, k) passes a looser, branch-free (vectorised) copy of prefilter's normal,
   collinearity and gripper-limit tests. rt, ut: (3, n) r and u. The normal test
   |u . N| <= sin(alpha) |N| (N = d x e) gets the slack 1e-13 |d| |e|, far above the rounding of
   these products (~1e-15 |d| |e|): near-collinear triplets stay prefilter's call. */
static void pair_scan(int64_t i, int64_t j, const double *restrict rt, const double *restrict ut, int64_t n,
                      Limits lim, int64_t *restrict ok)
{
    const double *rx = rt, *ry = rt + n, *rz = rt + 2 * n, *ux = ut, *uy = ut + n, *uz = ut + 2 * n;
    double thr = lim.thr, coll = lim.coll, hi = lim.hi, lo = lim.lo;
    double d0 = rx[j] - rx[i], d1 = ry[j] - ry[i], d2 = rz[j] - rz[i];
    double ui0 = ux[i], ui1 = uy[i], ui2 = uz[i];
    double uj0 = ux[j], uj1 = uy[j], uj2 = uz[j];
    double ci0 = ui1 * d2 - ui2 * d1, ci1 = ui2 * d0 - ui0 * d2, ci2 = ui0 * d1 - ui1 * d0;
    double cj0 = uj1 * d2 - uj2 * d1, cj1 = uj2 * d0 - uj0 * d2, cj2 = uj0 * d1 - uj1 * d0;
    double l1 = d0 * d0 + d1 * d1 + d2 * d2;
    for (int64_t k = j + 1; k < n; k++) {
        Third t = third_contact(rx, ry, rz, i, j, k, d0, d1, d2);
        double l2 = t.l2, l3 = t.l3;
        double nn = t.n0 * t.n0 + t.n1 * t.n1 + t.n2 * t.n2;
        double si = t.e0 * ci0 + t.e1 * ci1 + t.e2 * ci2;
        double sj = t.e0 * cj0 + t.e1 * cj1 + t.e2 * cj2;
        double sk = ux[k] * t.n0 + uy[k] * t.n1 + uz[k] * t.n2;
        double worst = fmax2(fabs(si), fmax2(fabs(sj), fabs(sk)));
        double nl = sqrt(nn);
        double de = sqrt(l1 * l2);
        ok[k] = (int64_t)((worst <= thr * nl + 1e-13 * de) & (nl > coll * de) & (fmax2(l1, fmax2(l2, l3)) <= hi)
                          & (fmin2(l1, fmin2(l2, l3)) >= lo));
    }
}

static inline double sq_dist(const Parts *P, int64_t a, int64_t b)
{
    double d0 = RU(P, b, R, 0) - RU(P, a, R, 0), d1 = RU(P, b, R, 1) - RU(P, a, R, 1);
    double d2 = RU(P, b, R, 2) - RU(P, a, R, 2);
    return d0 * d0 + d1 * d1 + d2 * d2;
}

/* The triplet's edges lie within the gripper limits, exactly (squared lengths in r units times rho^2). */
static inline int in_limits(const int64_t *tri, const Parts *P, Span span)
{
    if (span.max_span <= 0.0 && span.min_spacing <= 0.0)
        return 1;
    int64_t a = tri[0], b = tri[1], c = tri[2];
    double l1 = sq_dist(P, a, b), l2 = sq_dist(P, a, c), l3 = sq_dist(P, b, c);
    double rho = span.rho;
    if (span.max_span > 0.0 && fmax2(l1, fmax2(l2, l3)) * rho * rho > span.max_span * span.max_span)
        return 0;
    return !(span.min_spacing > 0.0 && fmin2(l1, fmin2(l2, l3)) * rho * rho < span.min_spacing * span.min_spacing);
}

/* The necessary conditions for force closure as a margin: the smallest of sin(alpha) - |u_i . n_f|
   and the straddle margins max_k f_ik . n_f, -min_k f_ik . n_f (< 0: not FC; -inf: collinear, or
   outside the gripper limits). Writes n_f = unit((r_1 - r_0) x (r_2 - r_0)) to s3[NF]. */
static inline double prefilter(const int64_t *tri, const Parts *P, double sin_a, Span span, double *restrict s3)
{
    int64_t a = tri[0], b = tri[1], c = tri[2];
    double d10 = RU(P, b, R, 0) - RU(P, a, R, 0), d11 = RU(P, b, R, 1) - RU(P, a, R, 1);
    double d12 = RU(P, b, R, 2) - RU(P, a, R, 2);
    double d20 = RU(P, c, R, 0) - RU(P, a, R, 0), d21 = RU(P, c, R, 1) - RU(P, a, R, 1);
    double d22 = RU(P, c, R, 2) - RU(P, a, R, 2);
    double l1 = d10 * d10 + d11 * d11 + d12 * d12;
    double l2 = d20 * d20 + d21 * d21 + d22 * d22;
    if (!in_limits(tri, P, span))
        return -INFINITY;
    double n0 = d11 * d22 - d12 * d21, n1 = d12 * d20 - d10 * d22, n2 = d10 * d21 - d11 * d20;
    double nn = sqrt(n0 * n0 + n1 * n1 + n2 * n2);
    if (nn <= 1e-12 * sqrt(l1 * l2))
        return -INFINITY;
    n0 = n0 / nn;
    n1 = n1 / nn;
    n2 = n2 / nn;
    S3(NF, 0) = n0;
    S3(NF, 1) = n1;
    S3(NF, 2) = n2;
    double margin = INFINITY;
    for (int q = 0; q < 3; q++) {
        int64_t cq = tri[q];
        double un = RU(P, cq, U, 0) * n0 + RU(P, cq, U, 1) * n1 + RU(P, cq, U, 2) * n2;
        margin = fmin2(margin, sin_a - fabs(un));
        if (margin < -PREFILTER_SLACK)
            return margin;
        double hi = -INFINITY, lo = INFINITY;
        for (int64_t k = 0; k < SIDES(P); k++) {
            double v = FV(P, cq, TIP, k, 0) * n0 + FV(P, cq, TIP, k, 1) * n1 + FV(P, cq, TIP, k, 2) * n2;
            hi = fmax2(hi, v);
            lo = fmin2(lo, v);
        }
        margin = fmin2(margin, fmin2(hi, -lo));
        if (margin < -PREFILTER_SLACK)
            return margin;
    }
    return margin;
}

/* The planar wrenches (f_x, f_y, p x f) about the centroid of the in-plane pyramid sections, in the
   frame ex = unit(r1 - r0), ey = n_f x ex, into s3[W:W+6]: how many (6 when each pyramid crosses
   the plane in two edges), -1 on more. */
static inline int sections(const int64_t *tri, const Parts *P, double *restrict s3)
{
    int64_t s = SIDES(P), t0 = tri[0], t1 = tri[1], t2 = tri[2];
    double nf0 = S3(NF, 0), nf1 = S3(NF, 1), nf2 = S3(NF, 2);
    double ex0 = RU(P, t1, R, 0) - RU(P, t0, R, 0), ex1 = RU(P, t1, R, 1) - RU(P, t0, R, 1);
    double ex2 = RU(P, t1, R, 2) - RU(P, t0, R, 2);
    double ln = sqrt(ex0 * ex0 + ex1 * ex1 + ex2 * ex2);
    ex0 = ex0 / ln;
    ex1 = ex1 / ln;
    ex2 = ex2 / ln;
    double ey0 = nf1 * ex2 - nf2 * ex1, ey1 = nf2 * ex0 - nf0 * ex2, ey2 = nf0 * ex1 - nf1 * ex0;
    int nw = 0;
    for (int c = 0; c < 3; c++) {
        int64_t cc = tri[c];
        double q0 = RU(P, cc, R, 0) - (RU(P, t0, R, 0) + RU(P, t1, R, 0) + RU(P, t2, R, 0)) / 3.0;
        double q1 = RU(P, cc, R, 1) - (RU(P, t0, R, 1) + RU(P, t1, R, 1) + RU(P, t2, R, 1)) / 3.0;
        double q2 = RU(P, cc, R, 2) - (RU(P, t0, R, 2) + RU(P, t1, R, 2) + RU(P, t2, R, 2)) / 3.0;
        double px = q0 * ex0 + q1 * ex1 + q2 * ex2, py = q0 * ey0 + q1 * ey1 + q2 * ey2;
        double vb = FV(P, cc, TIP, 0, 0) * nf0 + FV(P, cc, TIP, 0, 1) * nf1 + FV(P, cc, TIP, 0, 2) * nf2;
        for (int64_t k = 0; k < s; k++) {
            int64_t kn = (k + 1) % s;
            double va = vb;
            vb = FV(P, cc, TIP, kn, 0) * nf0 + FV(P, cc, TIP, kn, 1) * nf1 + FV(P, cc, TIP, kn, 2) * nf2;
            if ((va > 0.0) != (vb > 0.0)) {
                if (nw >= 6 || nw >= 2 * (c + 1))
                    return -1;
                double t = va / (va - vb);
                double f0 = FV(P, cc, TIP, k, 0) + t * (FV(P, cc, TIP, kn, 0) - FV(P, cc, TIP, k, 0));
                double f1 = FV(P, cc, TIP, k, 1) + t * (FV(P, cc, TIP, kn, 1) - FV(P, cc, TIP, k, 1));
                double f2 = FV(P, cc, TIP, k, 2) + t * (FV(P, cc, TIP, kn, 2) - FV(P, cc, TIP, k, 2));
                double fx = f0 * ex0 + f1 * ex1 + f2 * ex2, fy = f0 * ey0 + f1 * ey1 + f2 * ey2;
                S3(W + nw, 0) = fx;
                S3(W + nw, 1) = fy;
                S3(W + nw, 2) = px * fy - py * fx;
                nw += 1;
            }
        }
    }
    return nw;
}

/* planar_fc's 20 planes: three of the 6 planar wrenches, then the other three */
static const int PLANES[20][6] = {
    {0, 1, 2, 3, 4, 5}, {0, 1, 3, 2, 4, 5}, {0, 1, 4, 2, 3, 5}, {0, 1, 5, 2, 3, 4}, {0, 2, 3, 1, 4, 5},
    {0, 2, 4, 1, 3, 5}, {0, 2, 5, 1, 3, 4}, {0, 3, 4, 1, 2, 5}, {0, 3, 5, 1, 2, 4}, {0, 4, 5, 1, 2, 3},
    {1, 2, 3, 0, 4, 5}, {1, 2, 4, 0, 3, 5}, {1, 2, 5, 0, 3, 4}, {1, 3, 4, 0, 2, 5}, {1, 3, 5, 0, 2, 4},
    {1, 4, 5, 0, 2, 3}, {2, 3, 4, 0, 1, 5}, {2, 3, 5, 0, 1, 4}, {2, 4, 5, 0, 1, 3}, {3, 4, 5, 0, 1, 2}};

/* Planar force closure of the in-plane sections (two rays per pyramid, sections()), robustly.
   The margin is min over the planes through 3 of the 6 planar wrenches of min(h(n), h(-n)) / |n|
   (> 0 iff the origin is strictly inside their hull; |n| < 1e-14 skipped). Returns +1 / -1 when it
   is above robust / below -robust (or the sections are not 6), else 0; no square roots. */
static inline int planar_fc(const int64_t *tri, const Parts *P, double *restrict s3, double robust)
{
    if (sections(tri, P, s3) < 6)
        return -1;
    double r2 = robust * robust;
    int positive = 1;
    for (int p = 0; p < 20; p++) {
        int i = PLANES[p][0], j = PLANES[p][1], k = PLANES[p][2];
        double a0 = S3(W + j, 0) - S3(W + i, 0), a1 = S3(W + j, 1) - S3(W + i, 1), a2 = S3(W + j, 2) - S3(W + i, 2);
        double b0 = S3(W + k, 0) - S3(W + i, 0), b1 = S3(W + k, 1) - S3(W + i, 1), b2 = S3(W + k, 2) - S3(W + i, 2);
        double n0 = a1 * b2 - a2 * b1, n1 = a2 * b0 - a0 * b2, n2 = a0 * b1 - a1 * b0;
        double nn = n0 * n0 + n1 * n1 + n2 * n2;
        if (nn < 1e-28)
            continue;
        double hmax = n0 * S3(W + i, 0) + n1 * S3(W + i, 1) + n2 * S3(W + i, 2); /* the plane's three points */
        double hmin = hmax;
        for (int o = 3; o < 6; o++) {
            int q = PLANES[p][o];
            double v = n0 * S3(W + q, 0) + n1 * S3(W + q, 1) + n2 * S3(W + q, 2);
            hmax = fmax2(hmax, v);
            hmin = fmin2(hmin, v);
        }
        double m = fmin2(hmax, -hmin);
        if (m < 0.0 && m * m > r2 * nn)
            return -1;
        if (!(m > 0.0 && m * m > r2 * nn))
            positive = 0;
    }
    return positive ? 1 : 0;
}

/* |N| sin(alpha - beta) for a unit u at angle beta = asin(|u . N| / |N|) out of the plane normal
   to N (can be < 0): sin(alpha) |N x u| - cos(alpha) |N . u|. */
static inline double cone_slack(double n0, double n1, double n2, double u0, double u1, double u2, double sin_a,
                                double cos_a)
{
    double c0 = n1 * u2 - n2 * u1, c1 = n2 * u0 - n0 * u2, c2 = n0 * u1 - n1 * u0;
    return sin_a * sqrt(c0 * c0 + c1 * c1 + c2 * c2) - cos_a * fabs(n0 * u0 + n1 * u1 + n2 * u2);
}

/* ok[k] (k > j): (i, j, k) may have Q > q (engine.quality, "Pruning by the bound"): for each
   contact c, sin(alpha) |N x u_c| - cos(alpha) |N . u_c| >= tq |e_c| (N = d x e, e_c the edge
   opposite c), looser by 1e-13 |d| |e| than exact arithmetic (the terms are well conditioned:
   |N x u| is not formed as a difference); plus pair_scan's collinearity and gripper limits.
   tq = q (1 - 1e-9). Vectorised, branch-free. */
static void pair_scan_q(int64_t i, int64_t j, const double *restrict rt, const double *restrict ut, int64_t n,
                        Limits lim, double tq, int64_t *restrict ok)
{
    const double *rx = rt, *ry = rt + n, *rz = rt + 2 * n, *ux = ut, *uy = ut + n, *uz = ut + 2 * n;
    double sin_a = lim.thr, coll = lim.coll, hi = lim.hi, lo = lim.lo; /* sin(alpha) + 1e-9: looser */
    double cos_a = sqrt(1.0 - sin_a * sin_a);
    double d0 = rx[j] - rx[i], d1 = ry[j] - ry[i], d2 = rz[j] - rz[i];
    double l1 = d0 * d0 + d1 * d1 + d2 * d2;
    double tk = tq * sqrt(l1);
    double ui0 = ux[i], ui1 = uy[i], ui2 = uz[i], uj0 = ux[j], uj1 = uy[j], uj2 = uz[j];
    for (int64_t k = j + 1; k < n; k++) {
        Third t = third_contact(rx, ry, rz, i, j, k, d0, d1, d2);
        double n0 = t.n0, n1 = t.n1, n2 = t.n2, l2 = t.l2, l3 = t.l3;
        double nl = sqrt(n0 * n0 + n1 * n1 + n2 * n2);
        double de = sqrt(l1 * l2);
        double slack = 1e-13 * de;
        double mi = cone_slack(n0, n1, n2, ui0, ui1, ui2, sin_a, cos_a) - tq * sqrt(l3);
        double mj = cone_slack(n0, n1, n2, uj0, uj1, uj2, sin_a, cos_a) - tq * sqrt(l2);
        double mk = cone_slack(n0, n1, n2, ux[k], uy[k], uz[k], sin_a, cos_a) - tk;
        ok[k] = (int64_t)((fmin2(mi, fmin2(mj, mk)) >= -slack) & (nl > coll * de) & (fmax2(l1, fmax2(l2, l3)) <= hi)
                          & (fmin2(l1, fmin2(l2, l3)) >= lo));
    }
}

#endif
