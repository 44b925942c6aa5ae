/* One compiled copy of the quality kernel: its loops over triplets and its function table.

   Included once by each of _qbase.c, _qbase5.c, _qavx2.c and _qavx2_5.c, which define QK_TABLE (the
   table's name) and QK_NAME first, QK_AVX2 for the AVX2 copies and QK_SIDES for the 5-sided ones:
   the same source, four builds (_qlayout.h). C99.
*/
#include <math.h>
#include <stdint.h>

#include "_qlayout.h"

#if !defined(QK_AVX2) || QK_HAVE_AVX2
#if defined(QK_AVX2) && defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2"))), apply_to = function)
#elif defined(QK_AVX2)
#pragma GCC target("avx2")
#endif
#ifndef QK_SIDES
#define QK_SIDES 0
#endif

#include "_qloop.h"

/* Decide every triplet i < j < k with i in [i0, i1), in lexicographic order, from pair (i0, j0):
   count_fc also decides force closure of every triplet (pair_scan, then decide()), else only
   "Q > q_keep" (pair_scan_q, then decide_kept()): the same kept set. Kept triplets go to out_tri
   (cap, 3) / out_q (cap,); the block ends early where the buffer might not hold pair (i, j). */
static BlockEnd decide_block(int64_t i0, int64_t i1, int64_t j0, const Parts *P, const Scan *sc, double cos_a,
                             double sin_a, Span span, double q_keep, int count_fc, int32_t *out_tri, double *out_q,
                             int64_t cap, double *restrict s3, double *restrict ss, int64_t *tri)
{
    int64_t n = P->n, kept = 0, n_fc = count_fc ? 0 : -1;
    Limits lim = scan_limits(sin_a, span);
    double tq = fmax2(q_keep, FC_EPS) * (1.0 - SCAN_SLACK);
    int64_t *ok = sc->ok;
    forget(tri);
    for (int64_t i = i0; i < i1; i++) {
        for (int64_t j = (i == i0 ? j0 : i + 1); j < n; j++) {
            if (kept + n - j - 1 > cap)
                return (BlockEnd){kept, n_fc, i, j};
            if (count_fc)
                pair_scan(i, j, sc->rt, sc->ut, n, lim, ok);
            else
                pair_scan_q(i, j, sc->rt, sc->ut, n, lim, tq, ok);
            for (int64_t k = j + 1; k < n; k++) {
                if (!ok[k])
                    continue;
                double q;
                tri[0] = i, tri[1] = j, tri[2] = k;
                if (count_fc) {
                    int fc;
                    q = decide(tri, P, cos_a, sin_a, span, q_keep, s3, ss, &fc);
                    n_fc += fc;
                    q = fc ? q : 0.0;
                } else {
                    q = decide_kept(tri, P, cos_a, span, q_keep, s3, ss);
                }
                if (q > q_keep && q > FC_EPS) {
                    out_tri[3 * kept] = (int32_t)i, out_tri[3 * kept + 1] = (int32_t)j;
                    out_tri[3 * kept + 2] = (int32_t)k;
                    out_q[kept] = q;
                    kept += 1;
                }
            }
        }
    }
    return (BlockEnd){kept, n_fc, i1, 0};
}

static const Span NO_SPAN = {1.0, 0.0, 0.0}; /* gripper limits off */

/* decide() on each of the m rows of tris (contact ids < n): vals (m,), fcs (m,). */
static void decide_many(const int64_t *tris, int64_t m, const Parts *P, double cos_a, double sin_a, double q_keep,
                        double *restrict s3, double *restrict ss, int64_t *tri, double *vals, uint8_t *fcs)
{
    for (int64_t r = 0; r < m; r++) {
        int fc;
        tri[0] = tris[3 * r], tri[1] = tris[3 * r + 1], tri[2] = tris[3 * r + 2];
        vals[r] = decide(tri, P, cos_a, sin_a, NO_SPAN, q_keep, s3, ss, &fc);
        fcs[r] = (uint8_t)fc;
    }
}

/* The enumeration's kept-only decision (pair_scan_q, then decide_kept()) on each of the m sorted
   rows of tris (i < j < k < n): vals (m,); the remembered candidates stay in tri. */
static void kept_many(const int64_t *tris, int64_t m, const Parts *P, const Scan *sc, double cos_a, double sin_a,
                      double q_keep, double *restrict s3, double *restrict ss, int64_t *tri, double *vals)
{
    Limits lim = scan_limits(sin_a, NO_SPAN);
    double tq = fmax2(q_keep, FC_EPS) * (1.0 - SCAN_SLACK);
    forget(tri);
    for (int64_t r = 0; r < m; r++) {
        tri[0] = tris[3 * r], tri[1] = tris[3 * r + 1], tri[2] = tris[3 * r + 2];
        pair_scan_q(tri[0], tri[1], sc->rt, sc->ut, P->n, lim, tq, sc->ok);
        vals[r] = sc->ok[tri[2]] ? decide_kept(tri, P, cos_a, NO_SPAN, q_keep, s3, ss) : 0.0;
    }
}

const Kernel QK_TABLE = {
    QK_NAME, QK_SIDES, decide_block, decide_many, kept_many, scan_limits, prefilter, pair_scan, pair_scan_q, geometry,
    pev_one, e3_one, triplet_q, poly_poly,
};

#if defined(QK_AVX2) && defined(__clang__)
#pragma clang attribute pop
#endif
#else
typedef int qk_no_avx2_copy; /* not x86 with GCC or clang: the baseline copies only */
#endif
