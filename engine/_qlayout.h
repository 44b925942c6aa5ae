/* The quality kernel's data layout, constants and function table (C99; engine/_qkernel.c).

   Arrays (all C-contiguous, float64 unless said; engine.quality.pack):
     ru (n, 2, 3)    rows R, U: r = (p - c) / rho and the inward axis u of each contact
     fv (n, 5, s, 3) rows TIP, EQ, EE, W1, W2
     ft (n, 5, s, s) rows QF, EF, FF, W1F, W2F
     ck (n, s, 8)    the facet test's tables
   Scratch (engine.quality._block_scratch): s3 (16, 3): GEO (5 rows), G (3), NF, W (6);
   ss (20, s): VT (7 rows), ED (12); tri (SCRATCH_INTS,) int64: the triplet, STOP (the index of the
   candidate where the loop last stopped), CALLS, HINTS (remembered candidates, -1 = none), and per
   position of that list TRIED and HITS.

   The kernel (_qscan.h, _qloop.h, _qvariant.h) is compiled four times from the same source: for
   the baseline of the target and, on x86-64 with GCC or clang, for AVX2 (the module picks AVX2
   when the CPU has it), each for any pyramid (s read at run time: _qbase.c, _qavx2.c) and for the
   default 5-sided one (QK_SIDES = 5: every index and loop bound a constant; _qbase5.c,
   _qavx2_5.c). Without contraction into fused multiply-adds (setup.py) all four compute the same
   IEEE double operations, so they give the same bits (tests/test_quality_kernel.py compares them).
*/
#ifndef GRIPDESIGN_QLAYOUT_H
#define GRIPDESIGN_QLAYOUT_H

#include <math.h>
#include <stdint.h>

#if defined(_MSC_VER) && !defined(__clang__) && !defined(restrict)
#define restrict __restrict /* MSVC's C spelling (untested here: the kernel is built with GCC 12 and tested on Linux) */
#endif

#ifdef __FAST_MATH__
#error "the gripdesign quality kernel must not be built with -ffast-math: it changes the exact results"
#endif

#define FC_EPS 1e-9            /* FC iff Q > 1e-9 */
#define PREFILTER_SLACK 1e-12  /* necessary conditions reject only when violated by more than this */
#define SCAN_SLACK 1e-9        /* the vectorised pair scan is looser still: it never rejects what prefilter passes */
#define FACET_TOL 1e-10        /* relative slack of the facet test (engine/quality.py) */
#define ROBUST 1e-7            /* margins above this let the planar criterion decide FC without the candidate loop */
#define NHINT 16               /* remembered candidates (engine/quality.py, "Remembered candidates") */
#define HINT_SLACK 1e-12       /* a remembered candidate decides only below stop (1 - this) */
#define PROBE 64               /* every PROBE-th call tries every position */
#define HALVE 1024             /* the counts halve at HALVE */

enum { R = 0, U = 1 };                             /* rows of ru */
enum { TIP = 0, EQ = 1, EE = 2, W1 = 3, W2 = 4 };  /* rows of fv */
enum { QF = 0, EF = 1, FF = 2, W1F = 3, W2F = 4 }; /* rows of ft */
enum { GEO = 0, G = 5, NF = 8, W = 9 };            /* first rows in s3 */
enum { VT = 0, ED = 8 };                           /* first rows in ss */
enum { STOP = 3, CALLS = 4, HINTS = 5, TRIED = HINTS + NHINT, HITS = HINTS + 2 * NHINT, SCRATCH_INTS = HINTS + 3 * NHINT };

/* The contact arrays of one part, read-only; s = pyramid sides. */
typedef struct {
    const double *restrict ru, *restrict fv, *restrict ft, *restrict ck;
    int64_t n, s;
} Parts;

/* (rho mm, max_span_mm, min_spacing_mm): the gripper limits, 0 = off */
typedef struct { double rho, max_span, min_spacing; } Span;

/* scan_limits(): (normal, collinear, longest edge^2, shortest edge^2) in r units */
typedef struct { double thr, coll, hi, lo; } Limits;

/* The pair scans' inputs: rt, ut (3, n) the transposed r and u of ru; ok (n,) their flags. */
typedef struct {
    double *rt, *ut;
    int64_t *ok; /* int64, not bool: the vectorised scans then run 4 doubles per AVX2 vector, without packing */
} Scan;

/* Where a block stopped: kept triplets written, force-closure count (-1: not counted), and the pair
   (i, j) to resume from (i = i1: the block is done). */
typedef struct {
    int64_t kept, n_fc, i, j;
} BlockEnd;

#if defined(QK_SIDES) && QK_SIDES > 0
#define SIDES(P) ((int64_t)QK_SIDES) /* a copy for one pyramid: the module calls it only with s = QK_SIDES */
#else
#define SIDES(P) ((P)->s)
#endif
#define RU(P, c, row, x) ((P)->ru[((c) * 2 + (row)) * 3 + (x)])
#define FV(P, c, row, k, x) ((P)->fv[(((c) * 5 + (row)) * SIDES(P) + (k)) * 3 + (x)])
#define FT(P, c, row, e, k) ((P)->ft[(((c) * 5 + (row)) * SIDES(P) + (e)) * SIDES(P) + (k)])
#define CK(P, c, k, x) ((P)->ck[((c) * SIDES(P) + (k)) * 8 + (x)])
#define S3(row, x) s3[(row) * 3 + (x)]
#define SS(row, k) ss[(row) * s + (k)]

/* One compiled copy of the kernel: the loops the module runs and the pieces the tests call. */
typedef struct {
    const char *name; /* "baseline", "avx2", "baseline/s5", "avx2/s5" */
    int64_t sides;    /* the pyramid it is compiled for, 0 = any */
    BlockEnd (*decide_block)(int64_t i0, int64_t i1, int64_t j0, const Parts *P, const Scan *sc, double cos_a,
                             double sin_a, Span span, double q_keep, int count_fc, int32_t *out_tri, double *out_q,
                             int64_t cap, double *s3, double *ss, int64_t *tri);
    void (*decide_many)(const int64_t *tris, int64_t m, const Parts *P, double cos_a, double sin_a, double q_keep,
                        double *s3, double *ss, int64_t *tri, double *vals, uint8_t *fcs);
    void (*kept_many)(const int64_t *tris, int64_t m, const Parts *P, const Scan *sc, double cos_a, double sin_a,
                      double q_keep, double *s3, double *ss, int64_t *tri, double *vals);
    Limits (*scan_limits)(double sin_a, Span span);
    double (*prefilter)(const int64_t *tri, const Parts *P, double sin_a, Span span, double *s3);
    void (*pair_scan)(int64_t i, int64_t j, const double *rt, const double *ut, int64_t n, Limits lim, int64_t *ok);
    void (*pair_scan_q)(int64_t i, int64_t j, const double *rt, const double *ut, int64_t n, Limits lim, double tq,
                        int64_t *ok);
    void (*geometry)(const int64_t *tri, const Parts *P, double *s3);
    double (*pev_one)(const int64_t *tri, const Parts *P, double cos_a, double *s3, int cc, int64_t ke, int64_t kv);
    double (*e3_one)(const int64_t *tri, const Parts *P, double *s3, double *ss, int64_t e0, int64_t e1, int64_t e2);
    double (*triplet_q)(int64_t *tri, const Parts *P, double cos_a, double stop, double *s3, double *ss,
                        int use_hints);
    double (*poly_poly)(const int64_t *tri, const Parts *P, int p);
} Kernel;

/* The AVX2 copies: x86 with GCC or clang (CFLAGS=-DQK_NO_AVX2 builds the baseline copies only). */
#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__)) && !defined(QK_NO_AVX2)
#define QK_HAVE_AVX2 1
#else
#define QK_HAVE_AVX2 0
#endif

extern const Kernel qk_kernel_base, qk_kernel_base5;
#if QK_HAVE_AVX2
extern const Kernel qk_kernel_avx2, qk_kernel_avx2_5;
#endif

#endif
