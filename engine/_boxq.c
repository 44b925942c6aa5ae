/* gripdesign.engine._boxq: compiled box queries on a part's labelings for the common-design search.

   engine/boxtree.py builds the tree (a packed R-tree over the labelings in the scaled space of
   engine.match.scaled, every node with its bounding box and its best row) and engine/probe.py asks
   it; the same questions answered by numpy in boxtree.BoxTree.query are the slow twin in the tests.
   Two questions, each for a batch of hulls (lo, hi) with their boxes (centre c, half-widths w):

   - find: a row of the part that fits the hull (engine.match.hull_add's ok), or -1 when none does;
     mode 0 stops at the first one found (the child nearer the box's centre visited first), mode 1 the
     fitting row of highest stored Q (ties: the lower row), by branch and bound on the nodes' best Q.
   - suppress: non-maximum suppression of configurations (engine.match.suppress), over a tree of them.
   - complete (engine/_boxdfs.h, included at the end): the exhaustive search's depth-first walk over
     three other parts or more, built on find and pair.
   - pair: a row a of part A and a row b of part B such that the hull grown by a, then by b, fits
     (so the three together are in a solution), or -1, -1 when no such pair exists: a traversal of
     the two trees at once that drops a pair of nodes when either misses the box or when they lie
     more than 2 (+ MARGIN) apart in some scaled dimension (two labelings of a solution differ by at
     most 2 in every scaled coordinate, up to rounding, which MARGIN covers).

   Pruning is in the scaled space with MARGIN to spare; every answer is decided by the exact test,
   written here operation for operation as hull_add writes it (so the same IEEE results: built with
   -ffp-contract=off, no fast-math). docs/search.md explains the stages that use these. The GIL is
   released around the loops; nothing allocated outlives a call.
*/
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define DIM 9
#define LEAF 32
#define MARGIN 1e-6
#define MAXHOLD 32

static const int LIN[5] = {0, 1, 3, 4, 5}; /* engine.match.LIN */
#define DD 2                                /* engine.match.D */
static const int THETA[3] = {6, 7, 8};      /* engine.match.THETA */

typedef struct {
    double two[5];   /* 2 eps per LIN dimension */
    double r;        /* (1 + eps_d)^2 */
    double two_theta; /* 2 eps_theta */
    double two_pi;   /* 2 pi as Python's 2.0 * math.pi */
} Tol;

typedef struct {
    const double *nlo, *nhi, *ntop; /* (N, 9), (N, 9), (N,): every level, leaves first */
    const int64_t *nbest, *off;     /* (N,), (L + 1,) level j is nodes off[j] .. off[j + 1] - 1 */
    Py_ssize_t levels;
    const double *leaf_u;           /* (leaves * LEAF, 9) scaled points */
    const int64_t *leaf_rows;       /* (leaves * LEAF,) row of each point, n for padding */
    const double *feats, *q;        /* (n, 9), (n,) by row */
    Py_ssize_t n;
    const double *period;           /* (9,), 0 where not periodic */
} Tree;

typedef struct {
    Py_buffer b[MAXHOLD];
    int n;
} Held;

static void release(Held *h)
{
    for (int i = 0; i < h->n; i++)
        PyBuffer_Release(&h->b[i]);
    h->n = 0;
}

/* A C-contiguous array of the struct format letter fmt ('d' or 'q') and ndim dims, or NULL with an
   error. *len gets shape[0]; cols (if >= 0) must equal shape[1]. */
static void *hold(Held *h, PyObject *obj, const char *name, char fmt, int writable, int ndim, Py_ssize_t cols,
                  Py_ssize_t *len)
{
    if (h->n >= MAXHOLD) {
        PyErr_SetString(PyExc_RuntimeError, "_boxq: too many arrays");
        return NULL;
    }
    Py_buffer *v = &h->b[h->n];
    if (PyObject_GetBuffer(obj, v, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0) {
        PyErr_Format(PyExc_TypeError, "%s must be a C-contiguous array", name);
        return NULL;
    }
    h->n++;
    const char *f = v->format ? v->format : "B";
    if (*f == '<' || *f == '=' || *f == '@')
        f++;
    int ok = v->ndim == ndim && f[1] == 0 && (f[0] == fmt || (fmt == 'q' && f[0] == 'l' && v->itemsize == 8));
    if (ok && ndim == 2 && cols >= 0 && v->shape[1] != cols)
        ok = 0;
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous %s array of %d dimensions", name,
                     fmt == 'd' ? "float64" : "int64", ndim);
        return NULL;
    }
    *len = v->shape[0];
    return v->buf;
}

static int hold_tree(Held *h, PyObject *t, Tree *T)
{
    PyObject *a[10];
    Py_ssize_t N, N2, N3, N4, L, P, P2, n, n2, np_;
    if (!PyArg_ParseTuple(t, "OOOOOOOOOO;a tree is BoxTree.flat()'s 10 arrays", &a[0], &a[1], &a[2], &a[3], &a[4],
                          &a[5], &a[6], &a[7], &a[8], &a[9]))
        return -1;
    if (!(T->nlo = hold(h, a[0], "nlo", 'd', 0, 2, DIM, &N)) || !(T->nhi = hold(h, a[1], "nhi", 'd', 0, 2, DIM, &N2))
        || !(T->ntop = hold(h, a[2], "ntop", 'd', 0, 1, -1, &N3))
        || !(T->nbest = hold(h, a[3], "nbest", 'q', 0, 1, -1, &N4)) || !(T->off = hold(h, a[4], "off", 'q', 0, 1, -1, &L))
        || !(T->leaf_u = hold(h, a[5], "leaf_u", 'd', 0, 2, DIM, &P))
        || !(T->leaf_rows = hold(h, a[6], "leaf_rows", 'q', 0, 1, -1, &P2))
        || !(T->feats = hold(h, a[7], "feats", 'd', 0, 2, DIM, &n)) || !(T->q = hold(h, a[8], "q", 'd', 0, 1, -1, &n2))
        || !(T->period = hold(h, a[9], "period", 'd', 0, 1, -1, &np_)))
        return -1;
    T->levels = L - 1;
    T->n = n;
    if (N != N2 || N != N3 || N != N4 || L < 2 || T->off[0] != 0 || T->off[L - 1] != N || P != P2 || n != n2
        || np_ != DIM || P != (T->off[1] - T->off[0]) * LEAF) {
        PyErr_SetString(PyExc_ValueError, "inconsistent tree arrays (BoxTree.flat())");
        return -1;
    }
    return 0; /* the row indices are BoxTree.flat()'s, checked there once (0 <= row <= n) */
}

static int parse_tol(PyObject *o, Tol *t)
{
    return PyArg_ParseTuple(o, "dddddddd;tol is (two x 5, r, two_theta, two_pi)", &t->two[0], &t->two[1], &t->two[2],
                            &t->two[3], &t->two[4], &t->r, &t->two_theta, &t->two_pi);
}

static inline double wrap(double v, double two_pi) { return v < 0.0 ? v + two_pi : v; }

/* hull_add's ok of x joined to the hull lo, hi; with grow, the grown hull in lo2, hi2. */
static inline int fits(const Tol *t, const double *lo, const double *hi, const double *x, double *lo2, double *hi2)
{
    for (int k = 0; k < 5; k++) {
        int d = LIN[k];
        if (!(x[d] - lo[d] <= t->two[k] && hi[d] - x[d] <= t->two[k]))
            return 0;
    }
    if (!(x[DD] <= lo[DD] * t->r && hi[DD] <= x[DD] * t->r))
        return 0;
    for (int k = 0; k < 3; k++) {
        int d = THETA[k];
        double f = wrap(x[d] - lo[d], t->two_pi), b = wrap(hi[d] - x[d], t->two_pi);
        if (!((f < b ? f : b) <= t->two_theta))
            return 0;
    }
    if (lo2) {
        for (int k = 0; k < 5; k++) {
            int d = LIN[k];
            lo2[d] = x[d] < lo[d] ? x[d] : lo[d];
            hi2[d] = x[d] > hi[d] ? x[d] : hi[d];
        }
        lo2[DD] = x[DD] < lo[DD] ? x[DD] : lo[DD];
        hi2[DD] = x[DD] > hi[DD] ? x[DD] : hi[DD];
        for (int k = 0; k < 3; k++) {
            int d = THETA[k];
            double len = wrap(hi[d] - lo[d], t->two_pi), f = wrap(x[d] - lo[d], t->two_pi);
            double b = wrap(hi[d] - x[d], t->two_pi);
            int inside = f <= len, fwd = !inside && f <= b, bwd = !inside && !fwd;
            lo2[d] = bwd ? x[d] : lo[d];
            hi2[d] = fwd ? x[d] : hi[d];
        }
    }
    return 1;
}

/* Whether node box [a, b] meets the query box c +- w (by MARGIN), and (*inside) lies within it by MARGIN. */
static inline int relation(const double *per, const double *a, const double *b, const double *c, const double *w,
                           int *inside)
{
    int in = 1;
    for (int k = 0; k < DIM; k++) {
        double ql = c[k] - w[k], qh = c[k] + w[k];
        if (per[k] > 0) {
            int m = 0, i2 = 0;
            for (int s = 0; s < 3; s++) {
                double sh = s == 0 ? 0.0 : s == 1 ? -per[k] : per[k];
                double l = ql + sh, h = qh + sh;
                m |= a[k] <= h + MARGIN && b[k] >= l - MARGIN;
                i2 |= a[k] >= l + MARGIN && b[k] <= h - MARGIN;
            }
            if (!m)
                return 0;
            in &= i2;
        } else {
            if (!(a[k] <= qh + MARGIN && b[k] >= ql - MARGIN))
                return 0;
            in &= a[k] >= ql + MARGIN && b[k] <= qh - MARGIN;
        }
    }
    *inside = in;
    return 1;
}

/* Whether point u may lie in the box c +- w (within MARGIN). */
static inline int point_maybe(const double *per, const double *u, const double *c, const double *w)
{
    for (int k = 0; k < DIM; k++) {
        double d = fabs(u[k] - c[k]);
        if (per[k] > 0 && per[k] - d < d)
            d = per[k] - d;
        if (!(d <= w[k] + MARGIN))
            return 0;
    }
    return 1;
}

/* Whether two node boxes may hold points at most 2 apart in every scaled dimension. */
static inline int nodes_near(const double *per, const double *a0, const double *a1, const double *b0, const double *b1)
{
    const double lim = 2.0 + MARGIN;
    for (int k = 0; k < DIM; k++) {
        if (per[k] > 0) {
            int m = 0;
            for (int s = 0; s < 3 && !m; s++) {
                double sh = s == 0 ? 0.0 : s == 1 ? -per[k] : per[k];
                m = b0[k] + sh <= a1[k] + lim && b1[k] + sh >= a0[k] - lim;
            }
            if (!m)
                return 0;
        } else if (!(b0[k] <= a1[k] + lim && b1[k] >= a0[k] - lim))
            return 0;
    }
    return 1;
}

static inline int points_near(const double *per, const double *u, const double *v)
{
    for (int k = 0; k < DIM; k++) {
        double d = fabs(u[k] - v[k]);
        if (per[k] > 0 && per[k] - d < d)
            d = per[k] - d;
        if (!(d <= 2.0 + MARGIN))
            return 0;
    }
    return 1;
}

/* Level of global node g. */
static inline Py_ssize_t level_of(const Tree *T, int64_t g)
{
    Py_ssize_t j = 0;
    while (g >= T->off[j + 1])
        j++;
    return j;
}

/* The children (global indices, at most 2) of global node g at level j >= 1, best Q first. */
static inline int children(const Tree *T, Py_ssize_t j, int64_t g, int64_t *kid)
{
    int64_t i = g - T->off[j], size = T->off[j] - T->off[j - 1], nk = 0;
    for (int64_t c = 2 * i; c < 2 * i + 2 && c < size; c++)
        kid[nk++] = T->off[j - 1] + c;
    if (nk == 2 && T->ntop[kid[1]] > T->ntop[kid[0]]) {
        int64_t s = kid[0];
        kid[0] = kid[1];
        kid[1] = s;
    }
    return (int)nk;
}

static inline int better(const Tree *T, int64_t row, int64_t cur)
{
    return cur < 0 || T->q[row] > T->q[cur] || (T->q[row] == T->q[cur] && row < cur);
}

/* A lower bound of the Chebyshev distance in the scaled space from c to node box [a, b]. */
static inline double node_dist(const double *per, const double *a, const double *b, const double *c)
{
    double m = 0.0;
    for (int k = 0; k < DIM; k++) {
        double g = HUGE_VAL;
        for (int s = 0; s < (per[k] > 0 ? 3 : 1); s++) {
            double x = c[k] + (s == 0 ? 0.0 : s == 1 ? -per[k] : per[k]);
            double e = x < a[k] ? a[k] - x : x > b[k] ? x - b[k] : 0.0;
            g = e < g ? e : g;
        }
        m = g > m ? g : m;
    }
    return m;
}

/* One find query (module docstring). stack: room for 2 (levels + 1) node indices. */
static int64_t find_one(const Tree *T, const Tol *t, const double *lo, const double *hi, const double *c,
                        const double *w, int best, int64_t *stack)
{
    int64_t got = -1;
    Py_ssize_t top = 0, root = T->off[T->levels] - 1;
    if (T->n == 0)
        return -1;
    stack[top++] = root;
    while (top) {
        int64_t g = stack[--top];
        if (best && got >= 0) { /* bound: nothing under g beats got */
            double qt = T->ntop[g];
            if (qt < T->q[got] || (qt == T->q[got] && T->nbest[g] >= got))
                continue;
        }
        int inside;
        if (!relation(T->period, T->nlo + g * DIM, T->nhi + g * DIM, c, w, &inside))
            continue;
        Py_ssize_t j = level_of(T, g);
        int64_t b = T->nbest[g];
        if (inside && b < T->n && fits(t, lo, hi, T->feats + b * DIM, NULL, NULL)) {
            if (!best)
                return b;
            if (better(T, b, got))
                got = b;
            continue; /* b is the best row under g */
        }
        if (j == 0) {
            int64_t leaf = g - T->off[0];
            for (int p = 0; p < LEAF; p++) {
                int64_t row = T->leaf_rows[leaf * LEAF + p];
                if (row >= T->n || (best && !better(T, row, got)))
                    continue;
                if (point_maybe(T->period, T->leaf_u + (leaf * LEAF + p) * DIM, c, w)
                    && fits(t, lo, hi, T->feats + row * DIM, NULL, NULL)) {
                    if (!best)
                        return row;
                    got = row;
                }
            }
            continue;
        }
        int64_t kid[2];
        int nk = children(T, j, g, kid); /* best Q first */
        if (!best && nk == 2 && node_dist(T->period, T->nlo + kid[1] * DIM, T->nhi + kid[1] * DIM, c)
                                    < node_dist(T->period, T->nlo + kid[0] * DIM, T->nhi + kid[0] * DIM, c)) {
            int64_t x = kid[0]; /* existence: the child nearer the box's centre first */
            kid[0] = kid[1];
            kid[1] = x;
        }
        for (int i = nk - 1; i >= 0; i--)
            stack[top++] = kid[i];
    }
    return got;
}

static const char find_doc[] = "find(tree, tol, lo, hi, c, w, mode, out): per hull i a fitting row, or -1; mode 0 the "
                               "first found, 1 the best by stored Q (module docstring).";

static PyObject *py_find(PyObject *self, PyObject *args)
{
    PyObject *to, *tolo, *loo, *hio, *co, *wo, *outo;
    int mode;
    Held h = {.n = 0};
    Tree T;
    Tol t;
    Py_ssize_t m, m2, m3, m4, m5;
    if (!PyArg_ParseTuple(args, "OOOOOOiO:find", &to, &tolo, &loo, &hio, &co, &wo, &mode, &outo))
        return NULL;
    const double *lo, *hi, *c, *w;
    int64_t *out;
    if (hold_tree(&h, to, &T) < 0 || parse_tol(tolo, &t) == 0 || !(lo = hold(&h, loo, "lo", 'd', 0, 2, DIM, &m))
        || !(hi = hold(&h, hio, "hi", 'd', 0, 2, DIM, &m2)) || !(c = hold(&h, co, "c", 'd', 0, 2, DIM, &m3))
        || !(w = hold(&h, wo, "w", 'd', 0, 2, DIM, &m4)) || !(out = hold(&h, outo, "out", 'q', 1, 1, -1, &m5))) {
        release(&h);
        return NULL;
    }
    if (m2 != m || m3 != m || m4 != m || m5 != m) {
        release(&h);
        return PyErr_Format(PyExc_ValueError, "lo, hi, c, w and out must have the same rows");
    }
    int64_t *stack = malloc(sizeof(int64_t) * (2 * T.levels + 4));
    if (!stack) {
        release(&h);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < m; i++)
        out[i] = find_one(&T, &t, lo + i * DIM, hi + i * DIM, c + i * DIM, w + i * DIM, mode == 1, stack);
    Py_END_ALLOW_THREADS
    free(stack);
    release(&h);
    Py_RETURN_NONE;
}

/* Per-query memo of a tree's leaves: bit p of mask[leaf] is set when the leaf's point p may lie in the
   query's box and its row fits the query's hull; valid where stamp[leaf] == the query's number. */
typedef struct {
    uint32_t *mask;
    int64_t *stamp;
    int64_t *nstamp; /* per node: valid where == the query's number */
    char *nmeets;    /* per node: whether it meets the query's box */
} Memo;

/* Whether global node g of T meets the query's box (relation's first answer), memoised per query. */
static inline int node_meets(const Tree *T, Memo *M, int64_t g, int64_t query, const double *c, const double *w)
{
    if (M->nstamp[g] != query) {
        int in;
        M->nstamp[g] = query;
        M->nmeets[g] = (char)relation(T->period, T->nlo + g * DIM, T->nhi + g * DIM, c, w, &in);
    }
    return M->nmeets[g];
}

static void free_memo(Memo *M)
{
    free(M->mask), free(M->stamp), free(M->nstamp), free(M->nmeets);
}

static uint32_t leaf_mask(const Tree *T, Memo *M, int64_t leaf, int64_t query, const Tol *t, const double *lo,
                          const double *hi, const double *c, const double *w)
{
    if (M->stamp[leaf] == query)
        return M->mask[leaf];
    uint32_t mask = 0;
    for (int p = 0; p < LEAF; p++) {
        int64_t row = T->leaf_rows[leaf * LEAF + p];
        if (row < T->n && point_maybe(T->period, T->leaf_u + (leaf * LEAF + p) * DIM, c, w)
            && fits(t, lo, hi, T->feats + row * DIM, NULL, NULL))
            mask |= (uint32_t)1 << p;
    }
    M->stamp[leaf] = query;
    M->mask[leaf] = mask;
    return mask;
}

/* Leaf against leaf: the first (a, b) (a in leaf la of A, b in leaf lb of B) completing the hull. */
static int leaf_pair(const Tree *A, const Tree *B, Memo *MA, Memo *MB, int64_t query, const Tol *t, const double *lo,
                     const double *hi, const double *c, const double *w, int64_t la, int64_t lb, int64_t *ra,
                     int64_t *rb)
{
    uint32_t ma = leaf_mask(A, MA, la, query, t, lo, hi, c, w);
    if (!ma)
        return 0;
    uint32_t mb = leaf_mask(B, MB, lb, query, t, lo, hi, c, w);
    if (!mb)
        return 0;
    double lo2[DIM], hi2[DIM];
    const double *per = A->period;
    for (int p = 0; p < LEAF; p++) {
        if (!(ma >> p & 1))
            continue;
        int64_t a = A->leaf_rows[la * LEAF + p];
        const double *ua = A->leaf_u + (la * LEAF + p) * DIM;
        fits(t, lo, hi, A->feats + a * DIM, lo2, hi2);
        for (int s = 0; s < LEAF; s++) {
            if (!(mb >> s & 1))
                continue;
            int64_t b = B->leaf_rows[lb * LEAF + s];
            if (points_near(per, ua, B->leaf_u + (lb * LEAF + s) * DIM) && fits(t, lo2, hi2, B->feats + b * DIM, NULL, NULL)) {
                *ra = a;
                *rb = b;
                return 1;
            }
        }
    }
    return 0;
}

typedef struct {
    int64_t a, b;
} Pair;

/* One pair query (module docstring); stack: room for 2 (levels of A + levels of B + 2) pairs. */
static void pair_one(const Tree *A, const Tree *B, Memo *MA, Memo *MB, int64_t query, const Tol *t, const double *lo,
                     const double *hi, const double *c, const double *w, Pair *stack, int64_t *ra, int64_t *rb)
{
    Py_ssize_t top = 0;
    int in;
    *ra = *rb = -1;
    if (A->n == 0 || B->n == 0)
        return;
    int64_t r0 = A->off[A->levels] - 1, s0 = B->off[B->levels] - 1;
    if (!relation(A->period, A->nlo + r0 * DIM, A->nhi + r0 * DIM, c, w, &in)
        || !relation(B->period, B->nlo + s0 * DIM, B->nhi + s0 * DIM, c, w, &in))
        return;
    stack[top++] = (Pair){r0, s0};
    while (top) {
        Pair p = stack[--top];
        Py_ssize_t ja = level_of(A, p.a), jb = level_of(B, p.b);
        if (ja == 0 && jb == 0) {
            if (leaf_pair(A, B, MA, MB, query, t, lo, hi, c, w, p.a - A->off[0], p.b - B->off[0], ra, rb))
                return;
            continue;
        }
        int split_a = ja >= jb;
        const Tree *S = split_a ? A : B;
        int64_t kid[2];
        int nk = children(S, split_a ? ja : jb, split_a ? p.a : p.b, kid);
        for (int i = nk - 1; i >= 0; i--) {
            int64_t k = kid[i], o = split_a ? p.b : p.a;
            const Tree *O = split_a ? B : A;
            if (!node_meets(S, split_a ? MA : MB, k, query, c, w)
                || !nodes_near(S->period, S->nlo + k * DIM, S->nhi + k * DIM, O->nlo + o * DIM, O->nhi + o * DIM))
                continue;
            stack[top++] = split_a ? (Pair){k, o} : (Pair){o, k};
        }
    }
}

static const char pair_doc[] = "pair(tree_a, tree_b, tol, lo, hi, c, w, out_a, out_b): per hull i rows (a, b) "
                               "completing it, or (-1, -1) (module docstring).";

static PyObject *py_pair(PyObject *self, PyObject *args)
{
    PyObject *tao, *tbo, *tolo, *loo, *hio, *co, *wo, *oao, *obo;
    Held h = {.n = 0};
    Tree A, B;
    Tol t;
    Py_ssize_t m, m2, m3, m4, m5, m6;
    if (!PyArg_ParseTuple(args, "OOOOOOOOO:pair", &tao, &tbo, &tolo, &loo, &hio, &co, &wo, &oao, &obo))
        return NULL;
    const double *lo, *hi, *c, *w;
    int64_t *oa, *ob;
    if (hold_tree(&h, tao, &A) < 0 || hold_tree(&h, tbo, &B) < 0 || parse_tol(tolo, &t) == 0
        || !(lo = hold(&h, loo, "lo", 'd', 0, 2, DIM, &m)) || !(hi = hold(&h, hio, "hi", 'd', 0, 2, DIM, &m2))
        || !(c = hold(&h, co, "c", 'd', 0, 2, DIM, &m3)) || !(w = hold(&h, wo, "w", 'd', 0, 2, DIM, &m4))
        || !(oa = hold(&h, oao, "out_a", 'q', 1, 1, -1, &m5)) || !(ob = hold(&h, obo, "out_b", 'q', 1, 1, -1, &m6))) {
        release(&h);
        return NULL;
    }
    if (m2 != m || m3 != m || m4 != m || m5 != m || m6 != m || oa == ob) {
        release(&h);
        return PyErr_Format(PyExc_ValueError, "lo, hi, c, w, out_a and out_b must have the same rows");
    }
    for (int k = 0; k < DIM; k++)
        if (A.period[k] != B.period[k]) {
            release(&h);
            return PyErr_Format(PyExc_ValueError, "the two trees must have the same periods");
        }
    int64_t la = A.off[1], lb = B.off[1];
    Pair *stack = malloc(sizeof(Pair) * (2 * (A.levels + B.levels) + 6));
    int64_t na = A.off[A.levels], nb = B.off[B.levels];
    Memo MA = {malloc(sizeof(uint32_t) * la), malloc(sizeof(int64_t) * la), malloc(sizeof(int64_t) * na), malloc(na)};
    Memo MB = {malloc(sizeof(uint32_t) * lb), malloc(sizeof(int64_t) * lb), malloc(sizeof(int64_t) * nb), malloc(nb)};
    if (!stack || !MA.mask || !MA.stamp || !MA.nstamp || !MA.nmeets || !MB.mask || !MB.stamp || !MB.nstamp
        || !MB.nmeets) {
        free(stack), free_memo(&MA), free_memo(&MB);
        release(&h);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    for (int64_t i = 0; i < la; i++)
        MA.stamp[i] = -1;
    for (int64_t i = 0; i < lb; i++)
        MB.stamp[i] = -1;
    for (int64_t i = 0; i < na; i++)
        MA.nstamp[i] = -1;
    for (int64_t i = 0; i < nb; i++)
        MB.nstamp[i] = -1;
    for (Py_ssize_t i = 0; i < m; i++)
        pair_one(&A, &B, &MA, &MB, i, &t, lo + i * DIM, hi + i * DIM, c + i * DIM, w + i * DIM, stack, oa + i, ob + i);
    Py_END_ALLOW_THREADS
    free(stack), free_memo(&MA), free_memo(&MB);
    release(&h);
    Py_RETURN_NONE;
}

/* Non-maximum suppression (engine.match.suppress): in ``order``, each row not yet owned starts a design and
   takes every free row within the tolerances of it: |f_r - f_s| <= eps per dimension, ln d (lnd) for d,
   the shorter way round for theta (engine.match.within, operation for operation). The tree is over the
   rows' scaled points; alive[node] counts the free rows under a node, so taken subtrees are skipped. */
typedef struct {
    const Tree *T;
    const double *f, *lnd, *eps;
    const int64_t *slot; /* row -> its place in the leaves */
    int64_t *alive, *owner;
    double two_pi;
} Nms;

static void nms_take(Nms *S, int64_t row, int64_t s)
{
    const Tree *T = S->T;
    S->owner[row] = s;
    int64_t i = S->slot[row] / LEAF;
    for (Py_ssize_t j = 0; j < T->levels; j++, i /= 2)
        S->alive[T->off[j] + i]--;
}

static inline int nms_within(const Nms *S, int64_t a, int64_t b)
{
    const double *fa = S->f + a * DIM, *fb = S->f + b * DIM;
    for (int k = 0; k < DIM; k++) {
        double d = k == DD ? fabs(S->lnd[a] - S->lnd[b]) : fabs(fa[k] - fb[k]);
        if (k >= THETA[0] && S->two_pi - d < d)
            d = S->two_pi - d;
        if (!(d <= S->eps[k]))
            return 0;
    }
    return 1;
}

static void nms_start(Nms *S, int64_t s, int64_t *stack)
{
    const Tree *T = S->T;
    double c[DIM], w[DIM];
    memcpy(c, T->leaf_u + S->slot[s] * DIM, sizeof c);
    for (int k = 0; k < DIM; k++)
        w[k] = 1.0 + 1e-7;
    nms_take(S, s, s);
    Py_ssize_t top = 0;
    stack[top++] = T->off[T->levels] - 1;
    while (top) {
        int64_t g = stack[--top];
        int inside;
        if (S->alive[g] == 0 || !relation(T->period, T->nlo + g * DIM, T->nhi + g * DIM, c, w, &inside))
            continue;
        Py_ssize_t j = level_of(T, g);
        if (j == 0) {
            int64_t leaf = g - T->off[0];
            for (int p = 0; p < LEAF; p++) {
                int64_t row = T->leaf_rows[leaf * LEAF + p];
                if (row < T->n && S->owner[row] < 0 && nms_within(S, s, row))
                    nms_take(S, row, s);
            }
            continue;
        }
        int64_t kid[2];
        int nk = children(T, j, g, kid);
        for (int i = 0; i < nk; i++)
            stack[top++] = kid[i];
    }
}

static const char suppress_doc[] = "suppress(tree, lnd, eps, two_pi, order, owner): non-maximum suppression of the "
                                   "tree's rows in order (module docstring); owner[r] = the row that took r.";

static PyObject *py_suppress(PyObject *self, PyObject *args)
{
    PyObject *to, *lo_, *eo, *oo, *ow;
    double two_pi;
    Held h = {.n = 0};
    Tree T;
    Py_ssize_t n1, ne, no, nw;
    if (!PyArg_ParseTuple(args, "OOOdOO:suppress", &to, &lo_, &eo, &two_pi, &oo, &ow))
        return NULL;
    const double *lnd, *eps;
    const int64_t *order;
    int64_t *owner;
    if (hold_tree(&h, to, &T) < 0 || !(lnd = hold(&h, lo_, "lnd", 'd', 0, 1, -1, &n1))
        || !(eps = hold(&h, eo, "eps", 'd', 0, 1, -1, &ne)) || !(order = hold(&h, oo, "order", 'q', 0, 1, -1, &no))
        || !(owner = hold(&h, ow, "owner", 'q', 1, 1, -1, &nw))) {
        release(&h);
        return NULL;
    }
    if (n1 != T.n || ne != DIM || no != T.n || nw != T.n) {
        release(&h);
        return PyErr_Format(PyExc_ValueError, "lnd, order and owner must have the tree's rows, eps 9 values");
    }
    for (Py_ssize_t i = 0; i < T.n; i++)
        if (order[i] < 0 || order[i] >= T.n) {
            release(&h);
            return PyErr_Format(PyExc_ValueError, "order out of range");
        }
    Py_ssize_t N = T.off[T.levels], P = T.off[1] * LEAF;
    int64_t *alive = calloc(N, sizeof(int64_t)), *slot = malloc(sizeof(int64_t) * (T.n + 1));
    int64_t *stack = malloc(sizeof(int64_t) * (2 * T.levels + 4));
    if (!alive || !slot || !stack) {
        free(alive), free(slot), free(stack);
        release(&h);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t p = 0; p < P; p++) {
        int64_t row = T.leaf_rows[p];
        if (row < T.n) {
            slot[row] = p;
            int64_t i = p / LEAF;
            for (Py_ssize_t j = 0; j < T.levels; j++, i /= 2)
                alive[T.off[j] + i]++;
        }
    }
    for (Py_ssize_t i = 0; i < T.n; i++)
        owner[i] = -1;
    Nms S = {&T, T.feats, lnd, eps, slot, alive, owner, two_pi};
    for (Py_ssize_t i = 0; i < T.n; i++)
        if (owner[order[i]] < 0)
            nms_start(&S, order[i], stack);
    Py_END_ALLOW_THREADS
    free(alive), free(slot), free(stack);
    release(&h);
    Py_RETURN_NONE;
}

#include "_boxdfs.h" /* complete: the exhaustive walk over four parts or more */

static PyMethodDef methods[] = {
    {"find", py_find, METH_VARARGS, find_doc},
    {"complete", py_complete, METH_VARARGS, complete_doc},
    {"pair", py_pair, METH_VARARGS, pair_doc},
    {"suppress", py_suppress, METH_VARARGS, suppress_doc},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_boxq", "Compiled box queries of the common-design search (engine/boxtree.py).", -1,
    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__boxq(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m && (PyModule_AddIntConstant(m, "LEAF", LEAF) < 0 || PyModule_AddObject(m, "MARGIN", PyFloat_FromDouble(MARGIN)) < 0)) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
