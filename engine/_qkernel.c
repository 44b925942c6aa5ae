/* gripdesign.engine._qkernel: the compiled exact Ferrari-Canny kernel of engine.quality.

   The math (candidate facets, facet test, force-closure rules, pruning, remembered candidates and
   their proofs) is in engine/quality.py's docstring; the layout in _qlayout.h, the pair scans and
   force-closure tests in _qscan.h, the candidate loop and the decisions in _qloop.h, the loops over
   triplets in _qvariant.h (compiled four times: _qbase.c, _qbase5.c, _qavx2.c, _qavx2_5.c). This
   file is the CPython module: it takes numpy arrays through the buffer protocol (checked: dtype, C
   order, shapes, indices, no overlap with what it writes), runs the compiled copy for this CPU and
   pyramid, releases the GIL around every loop (engine.quality.ThreadExecutor runs blocks on several
   threads at once) and allocates nothing that outlives a call. C99; built by `pip install .`
   (setup.py) with -O3 and -ffp-contract=off (no fused multiply-adds), so every value is the IEEE
   double result of the formulas as written.
*/
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <stdlib.h>
#include <string.h>

#include "_qlayout.h"

/* The compiled copies (_qlayout.h) the module can run: for any pyramid, and (where not NULL) the one
   for 5-sided pyramids, which it runs when s = 5. */
typedef struct {
    const char *name;
    const Kernel *any, *fixed;
    int avx2;
} Choice;

static const Choice CHOICES[] = {
    {"baseline", &qk_kernel_base, NULL, 0},
    {"baseline/s5", &qk_kernel_base, &qk_kernel_base5, 0},
#if QK_HAVE_AVX2
    {"avx2", &qk_kernel_avx2, NULL, 1},
    {"avx2/s5", &qk_kernel_avx2, &qk_kernel_avx2_5, 1},
#endif
};
enum { NCHOICES = sizeof(CHOICES) / sizeof(CHOICES[0]) };

static const Choice *CHOSEN = &CHOICES[1]; /* set at import (PyInit__qkernel), or by _select */

/* The copy for contact arrays P (its pyramid's sides). */
static const Kernel *kernel_for(const Parts *P)
{
    return CHOSEN->fixed && P->s == CHOSEN->fixed->sides ? CHOSEN->fixed : CHOSEN->any;
}

/* ------------------------------------------------------------------------------------------ buffers */
enum { MAXHELD = 16 };
typedef struct {
    Py_buffer b[MAXHELD];
    int written[MAXHELD]; /* the kernel writes to b[i] */
    int n;
} Held;

static void release(Held *h)
{
    for (int i = 0; i < h->n; i++)
        PyBuffer_Release(&h->b[i]);
    h->n = 0;
}

/* The buffer's format is kind ('d' float64, 'q' int64, 'i' int32, '?' bool), native order. */
static int format_is(const Py_buffer *v, char kind)
{
    const char *f = v->format ? v->format : "B";
    if (*f == '@' || *f == '=' || *f == '<')
        f++;
    if (f[0] == 0 || f[1] != 0)
        return 0;
    switch (kind) {
    case 'd': return f[0] == 'd' && v->itemsize == 8;
    case 'q': return (f[0] == 'q' || f[0] == 'l') && v->itemsize == 8;
    case 'i': return (f[0] == 'i' || f[0] == 'l') && v->itemsize == 4;
    case '?': return f[0] == '?' && v->itemsize == 1;
    default: return 0;
    }
}

static const char *kind_name(char kind)
{
    return kind == 'd' ? "float64" : kind == 'q' ? "int64" : kind == 'i' ? "int32" : "bool";
}

/* A C-contiguous array of dtype kind and ndim dims from obj, held until release(h); shape[d] < 0 is
   any size and is filled in with the array's. Returns its data, or NULL with a ValueError / TypeError. */
static void *hold(Held *h, PyObject *obj, const char *name, char kind, int writable, int ndim, Py_ssize_t *shape)
{
    Py_buffer *v = &h->b[h->n];
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, v, flags) < 0) {
        PyErr_Format(PyExc_TypeError, "%s must be a C-contiguous%s %s array", name, writable ? ", writable" : "",
                     kind_name(kind));
        return NULL;
    }
    h->written[h->n++] = writable;
    int ok = format_is(v, kind) && v->ndim == ndim;
    for (int d = 0; ok && d < ndim; d++) {
        if (shape[d] >= 0 && v->shape[d] != shape[d])
            ok = 0;
        else
            shape[d] = v->shape[d];
    }
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous %s array of %d dimensions in the kernel's layout "
                     "(engine.quality.pack)", name, kind_name(kind), ndim);
        return NULL;
    }
    for (int i = 0; i < h->n - 1; i++) { /* the kernel writes through restrict pointers: no overlap with a write */
        const Py_buffer *o = &h->b[i];
        const char *a = v->buf, *b = o->buf;
        if ((writable || h->written[i]) && a < b + o->len && b < a + v->len && v->len > 0 && o->len > 0) {
            PyErr_Format(PyExc_ValueError, "%s shares memory with another argument", name);
            return NULL;
        }
    }
    return v->buf;
}

/* Hold ru (n, 2, 3) and, where given, fv (n, 5, s, 3), ft (n, 5, s, s), ck (n, s, 8) into *P. */
static int hold_parts(Held *h, Parts *P, PyObject *ru, PyObject *fv, PyObject *ft, PyObject *ck)
{
    Py_ssize_t sr[3] = {-1, 2, 3};
    memset(P, 0, sizeof(*P));
    if (!(P->ru = hold(h, ru, "ru", 'd', 0, 3, sr)))
        return -1;
    P->n = sr[0];
    if (fv) {
        Py_ssize_t sf[4] = {sr[0], 5, -1, 3};
        if (!(P->fv = hold(h, fv, "fv", 'd', 0, 4, sf)))
            return -1;
        P->s = sf[2];
        if (P->s < 3) {
            PyErr_SetString(PyExc_ValueError, "fv: a friction pyramid needs at least 3 sides");
            return -1;
        }
    }
    if (ft) {
        Py_ssize_t st[4] = {sr[0], 5, P->s, P->s};
        if (!(P->ft = hold(h, ft, "ft", 'd', 0, 4, st)))
            return -1;
    }
    if (ck) {
        Py_ssize_t sc[3] = {sr[0], P->s, 8};
        if (!(P->ck = hold(h, ck, "ck", 'd', 0, 3, sc)))
            return -1;
    }
    return 0;
}

/* Hold the scratch s3 (16, 3), ss (20, s) (where given) and tri (at least min_tri int64). */
static int hold_scratch(Held *h, const Parts *P, PyObject *s3o, PyObject *sso, PyObject *trio, Py_ssize_t min_tri,
                        double **s3, double **ss, int64_t **tri)
{
    Py_ssize_t s3s[2] = {16, 3}, sss[2] = {20, P->s}, ts[1] = {-1};
    if (s3o && !(*s3 = hold(h, s3o, "s3", 'd', 1, 2, s3s)))
        return -1;
    if (sso && !(*ss = hold(h, sso, "ss", 'd', 1, 2, sss)))
        return -1;
    if (!(*tri = hold(h, trio, "tri", 'q', 1, 1, ts)))
        return -1;
    if (ts[0] < min_tri) {
        PyErr_Format(PyExc_ValueError, "tri must hold at least %zd int64 entries", min_tri);
        return -1;
    }
    return 0;
}

static int triplet_in_range(const int64_t *t, int64_t n)
{
    return t[0] >= 0 && t[0] < n && t[1] >= 0 && t[1] < n && t[2] >= 0 && t[2] < n;
}

/* Holds tris (m, 3) int64 of contact ids < n (sorted: i < j < k); returns m, or -1. */
static Py_ssize_t hold_triplets(Held *h, PyObject *obj, int64_t n, int sorted, const int64_t **tris)
{
    Py_ssize_t sh[2] = {-1, 3};
    if (!(*tris = hold(h, obj, "tris", 'q', 0, 2, sh)))
        return -1;
    for (Py_ssize_t r = 0; r < sh[0]; r++) {
        const int64_t *t = *tris + 3 * r;
        if (!triplet_in_range(t, n) || (sorted && !(t[0] < t[1] && t[1] < t[2]))) {
            PyErr_Format(PyExc_ValueError, sorted ? "kept_decisions needs sorted triplets (i < j < k) of contact ids "
                                                    "below %lld" : "triplet contact ids must lie in [0, %lld)",
                         (long long)n);
            return -1;
        }
    }
    return sh[0];
}

static int parse_span(PyObject *obj, Span *span)
{
    return PyArg_ParseTuple(obj, "ddd;span must be (rho_mm, max_span_mm, min_spacing_mm)", &span->rho,
                            &span->max_span, &span->min_spacing);
}

static int parse_limits(PyObject *obj, Limits *lim)
{
    return PyArg_ParseTuple(obj, "dddd;lim must be scan_limits()'s 4 floats", &lim->thr, &lim->coll, &lim->hi,
                            &lim->lo);
}

/* rt, ut (3, n): the transposed r and u of ru; ok (n,): the pair scan's flags (zeroed). */
static int scan_alloc(Scan *sc, const Parts *P)
{
    int64_t n = P->n;
    sc->rt = PyMem_RawMalloc(sizeof(double) * 3 * (size_t)(n > 0 ? n : 1));
    sc->ut = PyMem_RawMalloc(sizeof(double) * 3 * (size_t)(n > 0 ? n : 1));
    sc->ok = PyMem_RawCalloc((size_t)(n > 0 ? n : 1), sizeof(int64_t));
    if (!sc->rt || !sc->ut || !sc->ok) {
        PyMem_RawFree(sc->rt), PyMem_RawFree(sc->ut), PyMem_RawFree(sc->ok);
        PyErr_NoMemory();
        return -1;
    }
    for (int64_t c = 0; c < n; c++)
        for (int x = 0; x < 3; x++) {
            sc->rt[x * n + c] = RU(P, c, R, x);
            sc->ut[x * n + c] = RU(P, c, U, x);
        }
    return 0;
}

static void scan_free(Scan *sc)
{
    PyMem_RawFree(sc->rt), PyMem_RawFree(sc->ut), PyMem_RawFree(sc->ok);
}

/* ------------------------------------------------------------------------------------------ the loops */
PyDoc_STRVAR(decide_block_doc,
"_decide_block(i0, i1, j0, ru, fv, ft, ck, cos_a, sin_a, span, q_keep, count_fc, out_tri, out_q, s3, ss, tri)\n"
"-> (n_kept, n_fc, i, j)\n\n"
"Decide every triplet i < j < k with i in [i0, i1), in lexicographic order, from pair (i0, j0).\n"
"count_fc: also decide force closure of every triplet (n_fc; pair_scan, then the exhaustive decision),\n"
"else decide only \"Q > q_keep\" (n_fc = -1; pair_scan_q, then the kept-only decision): the same kept set.\n"
"Writes kept triplets (Q > q_keep) to out_tri (cap, 3) int32 / out_q (cap,) float64, cap >= n. Returns\n"
"(n_kept, n_fc, i, j): the block ended (i = i1) or the buffer might not hold pair (i, j), which is then\n"
"undecided: resume there. span = (rho mm, max_span_mm, min_spacing_mm); s3, ss, tri: scratch\n"
"(engine.quality._block_scratch). Releases the GIL.");

static PyObject *py_decide_block(PyObject *self, PyObject *args)
{
    long long i0, i1, j0;
    double cos_a, sin_a, q_keep;
    int count_fc;
    PyObject *ru, *fv, *ft, *ck, *spo, *oto, *oqo, *s3o, *sso, *trio;
    Held h = {.n = 0};
    Parts P;
    Span span;
    Scan sc;
    double *s3 = NULL, *ss = NULL;
    int64_t *tri = NULL;
    if (!PyArg_ParseTuple(args, "LLLOOOOddOdpOOOOO:_decide_block", &i0, &i1, &j0, &ru, &fv, &ft, &ck, &cos_a, &sin_a,
                          &spo, &q_keep, &count_fc, &oto, &oqo, &s3o, &sso, &trio)
        || !parse_span(spo, &span) || hold_parts(&h, &P, ru, fv, ft, ck) < 0
        || hold_scratch(&h, &P, s3o, sso, trio, SCRATCH_INTS, &s3, &ss, &tri) < 0)
        goto fail;
    Py_ssize_t so[2] = {-1, 3}, sq[1] = {-1};
    int32_t *out_tri = hold(&h, oto, "out_tri", 'i', 1, 2, so);
    double *out_q = out_tri ? hold(&h, oqo, "out_q", 'd', 1, 1, sq) : NULL;
    if (!out_q)
        goto fail;
    if (sq[0] != so[0] || sq[0] < P.n || P.n > INT32_MAX) {
        PyErr_SetString(PyExc_ValueError, "out_tri (cap, 3) and out_q (cap,) need cap >= n (n < 2^31)");
        goto fail;
    }
    if (!(0 <= i0 && i0 <= i1 && i1 <= P.n && (i0 == i1 || (i0 < j0 && j0 <= P.n)))) {
        PyErr_SetString(PyExc_ValueError, "the block needs 0 <= i0 <= i1 <= n and i0 < j0 <= n");
        goto fail;
    }
    if (scan_alloc(&sc, &P) < 0)
        goto fail;
    BlockEnd end;
    Py_BEGIN_ALLOW_THREADS
    end = kernel_for(&P)->decide_block(i0, i1, j0, &P, &sc, cos_a, sin_a, span, q_keep, count_fc, out_tri, out_q, sq[0], s3, ss,
                          tri);
    Py_END_ALLOW_THREADS
    scan_free(&sc);
    release(&h);
    return Py_BuildValue("LLLL", (long long)end.kept, (long long)end.n_fc, (long long)end.i, (long long)end.j);
fail:
    release(&h);
    return NULL;
}

PyDoc_STRVAR(decide_many_doc,
"_decide_many(tris, q_keep, ru, fv, ft, ck, cos_a, sin_a, s3, ss, tri, out_vals, out_fc) -> None\n\n"
"The exhaustive decision on each row of tris (m, 3) int64 (no gripper limits): out_vals (m,) float64\n"
"gets the value (Q where > q_keep), out_fc (m,) bool whether the triplet is in force closure.\n"
"Releases the GIL.");

static PyObject *py_decide_many(PyObject *self, PyObject *args)
{
    double q_keep, cos_a, sin_a;
    PyObject *tro, *ru, *fv, *ft, *ck, *s3o, *sso, *trio, *ovo, *ofo;
    Held h = {.n = 0};
    Parts P;
    double *s3 = NULL, *ss = NULL;
    int64_t *tri = NULL;
    const int64_t *tris = NULL;
    Py_ssize_t m;
    if (!PyArg_ParseTuple(args, "OdOOOOddOOOOO:_decide_many", &tro, &q_keep, &ru, &fv, &ft, &ck, &cos_a, &sin_a, &s3o,
                          &sso, &trio, &ovo, &ofo)
        || hold_parts(&h, &P, ru, fv, ft, ck) < 0
        || hold_scratch(&h, &P, s3o, sso, trio, SCRATCH_INTS, &s3, &ss, &tri) < 0
        || (m = hold_triplets(&h, tro, P.n, 0, &tris)) < 0)
        goto fail;
    Py_ssize_t sv[1] = {m}, sf[1] = {m};
    double *vals = hold(&h, ovo, "out_vals", 'd', 1, 1, sv);
    uint8_t *fcs = vals ? hold(&h, ofo, "out_fc", '?', 1, 1, sf) : NULL;
    if (!fcs)
        goto fail;
    Py_BEGIN_ALLOW_THREADS
    kernel_for(&P)->decide_many(tris, m, &P, cos_a, sin_a, q_keep, s3, ss, tri, vals, fcs);
    Py_END_ALLOW_THREADS
    release(&h);
    Py_RETURN_NONE;
fail:
    release(&h);
    return NULL;
}

PyDoc_STRVAR(kept_many_doc,
"_kept_many(tris, q_keep, ru, fv, ft, ck, cos_a, sin_a, s3, ss, tri, out_vals) -> None\n\n"
"The enumeration's kept-only decision (pair_scan_q, then the kept-only decision) on each row of tris\n"
"(m, 3) int64 with i < j < k (ValueError otherwise): out_vals (m,) float64 gets values > max(q_keep, 1e-9)\n"
"exactly for the kept. The remembered candidates stay in tri. Releases the GIL.");

static PyObject *py_kept_many(PyObject *self, PyObject *args)
{
    double q_keep, cos_a, sin_a;
    PyObject *tro, *ru, *fv, *ft, *ck, *s3o, *sso, *trio, *ovo;
    Held h = {.n = 0};
    Parts P;
    Scan sc;
    double *s3 = NULL, *ss = NULL;
    int64_t *tri = NULL;
    const int64_t *tris = NULL;
    Py_ssize_t m;
    if (!PyArg_ParseTuple(args, "OdOOOOddOOOO:_kept_many", &tro, &q_keep, &ru, &fv, &ft, &ck, &cos_a, &sin_a, &s3o,
                          &sso, &trio, &ovo)
        || hold_parts(&h, &P, ru, fv, ft, ck) < 0
        || hold_scratch(&h, &P, s3o, sso, trio, SCRATCH_INTS, &s3, &ss, &tri) < 0
        || (m = hold_triplets(&h, tro, P.n, 1, &tris)) < 0)
        goto fail;
    Py_ssize_t sv[1] = {m};
    double *vals = hold(&h, ovo, "out_vals", 'd', 1, 1, sv);
    if (!vals || scan_alloc(&sc, &P) < 0)
        goto fail;
    Py_BEGIN_ALLOW_THREADS
    kernel_for(&P)->kept_many(tris, m, &P, &sc, cos_a, sin_a, q_keep, s3, ss, tri, vals);
    Py_END_ALLOW_THREADS
    scan_free(&sc);
    release(&h);
    Py_RETURN_NONE;
fail:
    release(&h);
    return NULL;
}

/* ------------------------------------------------------------------------------------------ the pieces
   The kernel's own functions one call at a time, for the tests that pin each piece to its slow twin. */

static int tri_in_range(const int64_t *tri, const Parts *P)
{
    if (triplet_in_range(tri, P->n))
        return 1;
    PyErr_SetString(PyExc_ValueError, "tri[:3] must be contact ids in [0, n)");
    return 0;
}

PyDoc_STRVAR(prefilter_doc, "prefilter(tri, ru, fv, sin_a, span, s3) -> margin of the necessary conditions "
                            "(< 0: not FC); writes n_f to s3[NF].");

static PyObject *py_prefilter(PyObject *self, PyObject *args)
{
    double sin_a, *s3 = NULL, out;
    PyObject *trio, *ru, *fv, *spo, *s3o;
    Held h = {.n = 0};
    Parts P;
    Span span;
    int64_t *tri = NULL;
    if (!PyArg_ParseTuple(args, "OOOdOO:prefilter", &trio, &ru, &fv, &sin_a, &spo, &s3o) || !parse_span(spo, &span)
        || hold_parts(&h, &P, ru, fv, NULL, NULL) < 0 || hold_scratch(&h, &P, s3o, NULL, trio, 3, &s3, NULL, &tri) < 0
        || !tri_in_range(tri, &P))
        goto fail;
    out = kernel_for(&P)->prefilter(tri, &P, sin_a, span, s3);
    release(&h);
    return PyFloat_FromDouble(out);
fail:
    release(&h);
    return NULL;
}

PyDoc_STRVAR(scan_limits_doc, "scan_limits(sin_a, span) -> (normal, collinear, longest edge^2, shortest edge^2): "
                              "pair_scan's thresholds in r units; span = (rho mm, max_span_mm, min_spacing_mm).");

static PyObject *py_scan_limits(PyObject *self, PyObject *args)
{
    double sin_a;
    PyObject *spo;
    Span span;
    if (!PyArg_ParseTuple(args, "dO:scan_limits", &sin_a, &spo) || !parse_span(spo, &span))
        return NULL;
    Limits lim = CHOSEN->any->scan_limits(sin_a, span);
    return Py_BuildValue("dddd", lim.thr, lim.coll, lim.hi, lim.lo);
}

/* pair_scan / pair_scan_q: (i, j, rt (3, n), ut (3, n), lim[, tq], ok (n,) bool) */
static PyObject *scan_call(PyObject *args, int with_q)
{
    long long i, j;
    double tq = 0.0;
    PyObject *rto, *uto, *limo, *oko;
    Held h = {.n = 0};
    Limits lim;
    int parsed = with_q ? PyArg_ParseTuple(args, "LLOOOdO:pair_scan_q", &i, &j, &rto, &uto, &limo, &tq, &oko)
                        : PyArg_ParseTuple(args, "LLOOOO:pair_scan", &i, &j, &rto, &uto, &limo, &oko);
    if (!parsed || !parse_limits(limo, &lim))
        return NULL;
    Py_ssize_t sr[2] = {3, -1}, su[2] = {3, -1}, so[1] = {-1};
    double *rt = hold(&h, rto, "rt", 'd', 0, 2, sr);
    double *ut = rt ? hold(&h, uto, "ut", 'd', 0, 2, su) : NULL;
    uint8_t *ok = ut ? hold(&h, oko, "ok", '?', 1, 1, so) : NULL;
    if (!ok)
        goto fail;
    if (su[1] != sr[1] || so[0] != sr[1] || !(0 <= i && i < j && j < sr[1])) {
        PyErr_SetString(PyExc_ValueError, "pair scan: rt, ut (3, n), ok (n,) and 0 <= i < j < n");
        goto fail;
    }
    int64_t n = sr[1], *flags = PyMem_RawCalloc((size_t)n, sizeof(int64_t)); /* the kernel's int64 flags */
    if (!flags) {
        PyErr_NoMemory();
        goto fail;
    }
    Py_BEGIN_ALLOW_THREADS
    if (with_q)
        CHOSEN->any->pair_scan_q(i, j, rt, ut, n, lim, tq, flags);
    else
        CHOSEN->any->pair_scan(i, j, rt, ut, n, lim, flags);
    Py_END_ALLOW_THREADS
    for (int64_t k = j + 1; k < n; k++)
        ok[k] = flags[k] != 0;
    PyMem_RawFree(flags);
    release(&h);
    Py_RETURN_NONE;
fail:
    release(&h);
    return NULL;
}

PyDoc_STRVAR(pair_scan_doc, "pair_scan(i, j, rt, ut, lim, ok): ok[k] (k > j) = (i, j, k) passes the looser copy of "
                            "prefilter (rt, ut (3, n); lim = scan_limits()).");
static PyObject *py_pair_scan(PyObject *self, PyObject *args) { return scan_call(args, 0); }

PyDoc_STRVAR(pair_scan_q_doc, "pair_scan_q(i, j, rt, ut, lim, tq, ok): ok[k] (k > j) = (i, j, k) may have Q > q "
                              "(tq = q (1 - 1e-9); engine.quality, \"Pruning by the bound\").");
static PyObject *py_pair_scan_q(PyObject *self, PyObject *args) { return scan_call(args, 1); }

/* Release what an entry point holds and return result (NULL: the error already set). */
static PyObject *released(Held *h, PyObject *result)
{
    release(h);
    return result;
}

/* The arrays of _geometry, _pev_one, _e3_one, triplet_q, _poly_poly (those given), checked. */
static int hold_piece(Held *h, Parts *P, PyObject *trio, PyObject *ru, PyObject *fv, PyObject *ft, PyObject *ck,
                      PyObject *s3o, PyObject *sso, Py_ssize_t min_tri, double **s3, double **ss, int64_t **tri)
{
    if (hold_parts(h, P, ru, fv, ft, ck) < 0 || hold_scratch(h, P, s3o, sso, trio, min_tri, s3, ss, tri) < 0)
        return -1;
    return tri_in_range(*tri, P) ? 0 : -1;
}

PyDoc_STRVAR(geometry_doc, "_geometry(tri, ru, s3): the triplet's N, M, 1/|N|^2, 1/|M|^2, d01, d02 into s3[GEO:GEO+5].");

static PyObject *py_geometry(PyObject *self, PyObject *args)
{
    PyObject *trio, *ru, *s3o;
    Held h = {.n = 0};
    Parts P;
    double *s3 = NULL;
    int64_t *tri = NULL;
    if (!PyArg_ParseTuple(args, "OOO:_geometry", &trio, &ru, &s3o)
        || hold_piece(&h, &P, trio, ru, NULL, NULL, NULL, s3o, NULL, 3, &s3, NULL, &tri) < 0)
        goto fail;
    kernel_for(&P)->geometry(tri, &P, s3);
    release(&h);
    Py_RETURN_NONE;
fail:
    release(&h);
    return NULL;
}

PyDoc_STRVAR(pev_one_doc, "_pev_one(tri, ru, fv, ft, ck, cos_a, s3, cc, ke, kv) -> v of that polygon + edge + vertex "
                          "candidate (inf: no facet); needs _geometry first.");

PyDoc_STRVAR(e3_one_doc, "_e3_one(tri, ru, fv, ft, ck, s3, ss, e0, e1, e2) -> v of that edge + edge + edge "
                         "candidate (inf: no facet); needs _geometry first.");

/* _pev_one (e3 = 0) and _e3_one (e3 = 1): the v of one candidate, its indices (a, b, c) checked. */
static PyObject *candidate_call(PyObject *args, int e3)
{
    PyObject *trio, *ru, *fv, *ft, *ck, *s3o, *sso = NULL;
    double cos_a = 0.0, *s3 = NULL, *ss = NULL;
    long long a, b, c;
    Held h = {.n = 0};
    Parts P;
    int64_t *tri = NULL;
    int parsed = e3 ? PyArg_ParseTuple(args, "OOOOOOOLLL:_e3_one", &trio, &ru, &fv, &ft, &ck, &s3o, &sso, &a, &b, &c)
                    : PyArg_ParseTuple(args, "OOOOOdOLLL:_pev_one", &trio, &ru, &fv, &ft, &ck, &cos_a, &s3o, &a, &b,
                                       &c);
    if (!parsed || hold_piece(&h, &P, trio, ru, fv, ft, ck, s3o, sso, 3, &s3, e3 ? &ss : NULL, &tri) < 0)
        return released(&h, NULL);
    if (!(0 <= a && a < (e3 ? P.s : 6) && 0 <= b && b < P.s && 0 <= c && c < P.s)) {
        PyErr_SetString(PyExc_ValueError, e3 ? "_e3_one needs 0 <= e0, e1, e2 < s"
                                             : "_pev_one needs 0 <= cc < 6 and 0 <= ke, kv < s");
        return released(&h, NULL);
    }
    return released(&h, PyFloat_FromDouble(e3 ? kernel_for(&P)->e3_one(tri, &P, s3, ss, a, b, c)
                                              : kernel_for(&P)->pev_one(tri, &P, cos_a, s3, (int)a, b, c)));
}

static PyObject *py_pev_one(PyObject *self, PyObject *args) { return candidate_call(args, 0); }
static PyObject *py_e3_one(PyObject *self, PyObject *args) { return candidate_call(args, 1); }

PyDoc_STRVAR(triplet_q_doc, "triplet_q(tri, ru, fv, ft, ck, cos_a, stop, s3, ss, hinted) -> the candidate loop's "
                            "minimum down to stop (hinted: remembered candidates in tri first).");

static PyObject *py_triplet_q(PyObject *self, PyObject *args)
{
    PyObject *trio, *ru, *fv, *ft, *ck, *s3o, *sso;
    double cos_a, stop, *s3 = NULL, *ss = NULL, out;
    int use_hints;
    Held h = {.n = 0};
    Parts P;
    int64_t *tri = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOddOOp:triplet_q", &trio, &ru, &fv, &ft, &ck, &cos_a, &stop, &s3o, &sso,
                          &use_hints)
        || hold_piece(&h, &P, trio, ru, fv, ft, ck, s3o, sso, SCRATCH_INTS, &s3, &ss, &tri) < 0)
        goto fail;
    for (int r = 0; r < NHINT; r++)
        if (tri[HINTS + r] >= 6 * P.s * P.s + P.s * P.s * P.s) {
            PyErr_SetString(PyExc_ValueError, "tri holds a remembered candidate out of range");
            goto fail;
        }
    out = kernel_for(&P)->triplet_q(tri, &P, cos_a, stop, s3, ss, use_hints);
    release(&h);
    return PyFloat_FromDouble(out);
fail:
    release(&h);
    return NULL;
}

PyDoc_STRVAR(poly_poly_doc, "_poly_poly(tri, ru, fv, p) -> v of polygon + polygon candidate p (0..2).");

static PyObject *py_poly_poly(PyObject *self, PyObject *args)
{
    PyObject *trio, *ru, *fv;
    int p;
    double out;
    Held h = {.n = 0};
    Parts P;
    int64_t *tri = NULL;
    if (!PyArg_ParseTuple(args, "OOOi:_poly_poly", &trio, &ru, &fv, &p)
        || hold_piece(&h, &P, trio, ru, fv, NULL, NULL, NULL, NULL, 3, NULL, NULL, &tri) < 0)
        goto fail;
    if (p < 0 || p > 2) {
        PyErr_SetString(PyExc_ValueError, "_poly_poly needs 0 <= p < 3");
        goto fail;
    }
    out = kernel_for(&P)->poly_poly(tri, &P, p);
    release(&h);
    return PyFloat_FromDouble(out);
fail:
    release(&h);
    return NULL;
}

/* ------------------------------------------------------------------------------------------ the copies */
static int cpu_has_avx2(void)
{
#if QK_HAVE_AVX2
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2");
#else
    return 0;
#endif
}

/* The fastest copies this CPU runs: AVX2 where it has it, the 5-sided copy for s = 5. */
static const Choice *best_choice(void)
{
    const Choice *best = &CHOICES[1];
    for (int i = 0; i < NCHOICES; i++)
        if (CHOICES[i].fixed && (!CHOICES[i].avx2 || cpu_has_avx2()))
            best = &CHOICES[i];
    return best;
}

PyDoc_STRVAR(kernels_doc, "_kernels() -> the names of the compiled copies this CPU can run (_qlayout.h).");

static PyObject *py_kernels(PyObject *self, PyObject *noargs)
{
    PyObject *out = PyList_New(0);
    for (int i = 0; out && i < NCHOICES; i++) {
        PyObject *name = (!CHOICES[i].avx2 || cpu_has_avx2()) ? PyUnicode_FromString(CHOICES[i].name) : NULL;
        if (name && PyList_Append(out, name) < 0)
            Py_CLEAR(out);
        Py_XDECREF(name);
    }
    return out;
}

PyDoc_STRVAR(kernel_doc, "_kernel() -> the name of the compiled copy in use (\"avx2/s5\": AVX2, with the 5-sided "
                         "copy for s = 5).");

static PyObject *py_kernel(PyObject *self, PyObject *noargs) { return PyUnicode_FromString(CHOSEN->name); }

PyDoc_STRVAR(select_doc,
"_select(name) -> the previous name: run the compiled copy name (one of _kernels(); \"best\": the one chosen\n"
"at import). All copies give the same bits; for the tests that compare them. Not thread-safe against\n"
"running kernels.");

static PyObject *py_select(PyObject *self, PyObject *args)
{
    const char *name, *before = CHOSEN->name;
    if (!PyArg_ParseTuple(args, "s:_select", &name))
        return NULL;
    const Choice *pick = strcmp(name, "best") == 0 ? best_choice() : NULL;
    for (int i = 0; !pick && i < NCHOICES; i++)
        if (strcmp(name, CHOICES[i].name) == 0 && (!CHOICES[i].avx2 || cpu_has_avx2()))
            pick = &CHOICES[i];
    if (!pick)
        return PyErr_Format(PyExc_ValueError, "no compiled kernel copy %s for this CPU (see _kernels())", name);
    CHOSEN = pick;
    return PyUnicode_FromString(before);
}

/* ------------------------------------------------------------------------------------------ the module */
static PyMethodDef methods[] = {
    {"_decide_block", py_decide_block, METH_VARARGS, decide_block_doc},
    {"_decide_many", py_decide_many, METH_VARARGS, decide_many_doc},
    {"_kept_many", py_kept_many, METH_VARARGS, kept_many_doc},
    {"prefilter", py_prefilter, METH_VARARGS, prefilter_doc},
    {"scan_limits", py_scan_limits, METH_VARARGS, scan_limits_doc},
    {"pair_scan", py_pair_scan, METH_VARARGS, pair_scan_doc},
    {"pair_scan_q", py_pair_scan_q, METH_VARARGS, pair_scan_q_doc},
    {"_geometry", py_geometry, METH_VARARGS, geometry_doc},
    {"_pev_one", py_pev_one, METH_VARARGS, pev_one_doc},
    {"_e3_one", py_e3_one, METH_VARARGS, e3_one_doc},
    {"triplet_q", py_triplet_q, METH_VARARGS, triplet_q_doc},
    {"_poly_poly", py_poly_poly, METH_VARARGS, poly_poly_doc},
    {"_select", py_select, METH_VARARGS, select_doc},
    {"_kernel", py_kernel, METH_NOARGS, kernel_doc},
    {"_kernels", py_kernels, METH_NOARGS, kernels_doc},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_qkernel",
    "The compiled exact Ferrari-Canny kernel of engine.quality (C99; math and layout in engine/quality.py).", -1,
    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__qkernel(void)
{
    PyObject *m = PyModule_Create(&module);
    CHOSEN = best_choice();
    if (!m)
        return NULL;
    if (PyModule_AddObject(m, "FC_EPS", PyFloat_FromDouble(FC_EPS)) < 0
        || PyModule_AddObject(m, "_PREFILTER_SLACK", PyFloat_FromDouble(PREFILTER_SLACK)) < 0
        || PyModule_AddObject(m, "_SCAN_SLACK", PyFloat_FromDouble(SCAN_SLACK)) < 0
        || PyModule_AddIntConstant(m, "STOP", STOP) < 0 || PyModule_AddIntConstant(m, "CALLS", CALLS) < 0
        || PyModule_AddIntConstant(m, "HINTS", HINTS) < 0 || PyModule_AddIntConstant(m, "TRIED", TRIED) < 0
        || PyModule_AddIntConstant(m, "HITS", HITS) < 0 || PyModule_AddIntConstant(m, "_NHINT", NHINT) < 0
        || PyModule_AddIntConstant(m, "SCRATCH_INTS", SCRATCH_INTS) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
