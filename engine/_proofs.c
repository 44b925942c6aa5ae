/* gripdesign.engine._proofs: engine/collide.py's separating-plane proofs, compiled.

   separation(verts, normals, offsets) -> float
       max over the piece's face planes (normals (F,3), offsets (F,)) of the least excess
       v . n - d over the points verts (V,3); -inf when either is empty (collide.separation).
   mesh_separation(pverts, normals, offsets, tris, lo, hi, box_lo, box_hi, separated) -> float
       collide.mesh_separation: a lower bound of the distance from the convex piece (its
       vertices pverts (V,3) and face planes) to the closed mesh tris (T,3,3) with triangle
       boxes lo, hi (T,3) and mesh box box_lo, box_hi (3,), or -inf when not proven apart.
       Each triangle is shown apart by its box distance, by a piece face plane with the
       triangle's three vertices beyond it, by its own plane with every piece vertex on one
       side, or else by FW_PROOF Frank-Wolfe steps (gap_bound's, below); the piece is then
       wholly inside or wholly outside the part, and a piece vertex outside the mesh box, or
       the first vertex's winding number (Van Oosterom and Strackee, IEEE Trans. Biomed. Eng.
       30, 1983) below 1/2, puts it outside.

   gap_bound(pverts, tris, lo, hi, need, iterations) -> float
       collide.gap_bound: a lower bound of the distance from the convex hull of pverts (V,3)
       to the triangles tris (T,3,3) (boxes lo, hi (T,3)), ROUNDING mm taken off. Each
       triangle's bound is the larger of its box distance and the best of Frank and Wolfe's
       steps on the Minkowski difference triangle - piece (Naval Res. Logist. Q. 3, 1956; as
       in Gilbert's distance algorithm, IEEE J. Robot. Autom. 4(2), 1988): from x in the
       difference, min over it of u . z for u = x / |x| (its least triangle vertex less the
       piece's greatest, along u) bounds the distance from below for any u (projection
       shortens no distance), and x moves to the point of [x, s] nearest the origin, s the
       difference's vertex least along x. Each step gives a valid bound, so the iteration
       count only decides how tight it is; a triangle stops once its bound reaches `need`,
       and the whole call returns -inf as soon as one triangle ends below it (not shown: the
       caller then measures). need = -inf: the full bound.

   Every test is that of the numpy code it replaced (tests/proofs_twin.py), in the same order,
   on the same thresholds; the dot products are summed x, y, z left to right (numpy's matrix
   products may sum them in another order or fused), so a bound may differ from numpy's in
   its last bits and a decision only where a bound lies within rounding of a threshold.
   tests/test_proofs.py compares the two on random, adversarial and near-touching cases;
   tests/test_collide_prefilter.py checks the proofs against manifold3d's booleans.
   Arrays C-contiguous float64, mm. Built with -ffp-contract=off, no fast-math.
*/
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>

#define PI 3.141592653589793
#define FW_PROOF 32 /* Frank-Wolfe steps for a triangle no plane separates (mesh_separation) */

typedef struct {
    Py_buffer b;
    int held;
} Buf;

/* A C-contiguous float64 buffer of ndim dims, every dim after the first of length 3. */
static int take(PyObject *o, Buf *out, int ndim, const char *name)
{
    out->held = 0;
    if (PyObject_GetBuffer(o, &out->b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return -1;
    out->held = 1;
    Py_buffer *b = &out->b;
    int ok = b->ndim == ndim && b->itemsize == 8 && b->format && b->format[0] == 'd' && b->format[1] == '\0';
    for (int i = 1; ok && i < ndim; i++)
        ok = b->shape[i] == 3;
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous float64 array of %d dims, (n%s)", name, ndim,
                     ndim == 1 ? "," : ndim == 2 ? ", 3" : ", 3, 3");
        return -1;
    }
    return 0;
}

static void drop(Buf *bufs, int n)
{
    for (int i = 0; i < n; i++)
        if (bufs[i].held)
            PyBuffer_Release(&bufs[i].b);
}

/* take() each of the n objects into b; on failure every buffer is released and -1 returned. */
static int take_all(PyObject **o, Buf *b, int n, const char *const *names, const int *dims)
{
    for (int i = 0; i < n; i++)
        b[i].held = 0;
    for (int i = 0; i < n; i++)
        if (take(o[i], &b[i], dims[i], names[i]) < 0) {
            drop(b, n);
            return -1;
        }
    return 0;
}

static double dot(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* The bounding box (lo, hi) of the points v (nv, 3). */
static void box_of(const double *v, Py_ssize_t nv, double *lo, double *hi)
{
    for (int k = 0; k < 3; k++)
        lo[k] = INFINITY, hi[k] = -INFINITY;
    for (Py_ssize_t i = 0; i < nv; i++)
        for (int k = 0; k < 3; k++) {
            double x = v[3 * i + k];
            if (x < lo[k])
                lo[k] = x;
            if (x > hi[k])
                hi[k] = x;
        }
}

/* The distance between the boxes (alo, ahi) and (blo, bhi): collide.py's
   norm(max(0, max(alo - bhi, blo - ahi))), the squares summed x, y, z. */
static double box_distance(const double *alo, const double *ahi, const double *blo, const double *bhi)
{
    double s = 0.0;
    for (int k = 0; k < 3; k++) {
        double g = alo[k] - bhi[k], h = blo[k] - ahi[k];
        double e = g > h ? g : h;
        if (e > 0.0)
            s += e * e;
    }
    return sqrt(s);
}

static double sep(const double *v, Py_ssize_t nv, const double *n, const double *d, Py_ssize_t nf)
{
    if (nv == 0 || nf == 0)
        return -INFINITY;
    double best = -INFINITY;
    for (Py_ssize_t f = 0; f < nf; f++) {
        double least = INFINITY;
        for (Py_ssize_t i = 0; i < nv; i++) {
            double e = dot(v + 3 * i, n + 3 * f) - d[f];
            if (e < least)
                least = e;
        }
        if (least > best)
            best = least;
    }
    return best;
}

/* collide.winding: solid angle sum / 2 pi of the triangles about p. */
static double winding(const double *p, const double *tris, Py_ssize_t nt)
{
    double total = 0.0;
    for (Py_ssize_t t = 0; t < nt; t++) {
        const double *q = tris + 9 * t;
        double a[3], b[3], c[3], bc[3];
        for (int k = 0; k < 3; k++)
            a[k] = q[k] - p[k], b[k] = q[3 + k] - p[k], c[k] = q[6 + k] - p[k];
        double la = sqrt(dot(a, a)), lb = sqrt(dot(b, b)), lc = sqrt(dot(c, c));
        bc[0] = b[1] * c[2] - b[2] * c[1], bc[1] = b[2] * c[0] - b[0] * c[2], bc[2] = b[0] * c[1] - b[1] * c[0];
        double num = dot(a, bc);
        double den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
        total += atan2(num, den);
    }
    return total / (2.0 * PI);
}

#define ROUNDING 1e-9 /* mm: the dot products' rounding, for parts up to metres */

static double fw_tri(const double *q, const double *v, Py_ssize_t nv, double need, int iterations)
{
    double x[3], best = -INFINITY;
    for (int k = 0; k < 3; k++) {
        double mv = 0.0;
        for (Py_ssize_t i = 0; i < nv; i++)
            mv += v[3 * i + k];
        x[k] = (q[k] + q[3 + k] + q[6 + k]) / 3.0 - mv / (double)nv;
    }
    for (int it = 0; it < iterations; it++) {
        double norm = sqrt(dot(x, x));
        if (!(norm > 0.0))
            break;
        Py_ssize_t ia = 0;
        double amax = -INFINITY;
        for (Py_ssize_t i = 0; i < nv; i++) {
            double e = dot(v + 3 * i, x);
            if (e > amax)
                amax = e, ia = i;
        }
        int ib = 0;
        double bmin = INFINITY;
        for (int k = 0; k < 3; k++) {
            double e = dot(q + 3 * k, x);
            if (e < bmin)
                bmin = e, ib = k;
        }
        double lb = (bmin - amax) / norm;
        if (lb > best)
            best = lb;
        if (best - ROUNDING >= need)
            break;
        double d[3];
        for (int k = 0; k < 3; k++)
            d[k] = x[k] - (q[3 * ib + k] - v[3 * ia + k]);
        double dd = dot(d, d);
        if (!(dd > 0.0))
            break;
        double step = dot(x, d) / dd;
        step = step < 0.0 ? 0.0 : step > 1.0 ? 1.0 : step;
        for (int k = 0; k < 3; k++)
            x[k] -= step * d[k];
    }
    return best;
}

/* One triangle's lower bound (> separated: apart), or -INFINITY when it is not proven apart. */
static double tri_bound(const double *q, const double *v, Py_ssize_t nv, const double *n, const double *d,
                        Py_ssize_t nf, double separated)
{
    double by_piece = -INFINITY;
    for (Py_ssize_t f = 0; f < nf; f++) {
        double least = INFINITY;
        for (int k = 0; k < 3; k++) {
            double e = dot(q + 3 * k, n + 3 * f) - d[f];
            if (e < least)
                least = e;
        }
        if (least > by_piece)
            by_piece = least;
    }
    if (by_piece > separated)
        return by_piece;
    double e1[3], e2[3], m[3];
    for (int k = 0; k < 3; k++)
        e1[k] = q[3 + k] - q[k], e2[k] = q[6 + k] - q[k];
    m[0] = e1[1] * e2[2] - e1[2] * e2[1], m[1] = e1[2] * e2[0] - e1[0] * e2[2], m[2] = e1[0] * e2[1] - e1[1] * e2[0];
    double norm = sqrt(dot(m, m));
    if (norm <= 1e-12)
        return -INFINITY;
    for (int k = 0; k < 3; k++)
        m[k] /= norm;
    double own = dot(m, q), hi = -INFINITY, lo = INFINITY;
    for (Py_ssize_t i = 0; i < nv; i++) {
        double h = dot(v + 3 * i, m) - own;
        if (h > hi)
            hi = h;
        if (h < lo)
            lo = h;
    }
    double gap = -hi > lo ? -hi : lo; /* all behind, or all in front */
    if (gap > separated)
        return gap;
    gap = fw_tri(q, v, nv, separated + ROUNDING, FW_PROOF) - ROUNDING; /* a direction no plane test tried */
    return gap > separated ? gap : -INFINITY;
}

static double mesh_sep(const double *v, Py_ssize_t nv, const double *n, const double *d, Py_ssize_t nf,
                       const double *tris, const double *tlo, const double *thi, Py_ssize_t nt, const double *blo,
                       const double *bhi, double separated)
{
    double plo[3], phi[3];
    box_of(v, nv, plo, phi);
    double bound = INFINITY;
    for (Py_ssize_t t = 0; t < nt; t++) {
        double box = box_distance(tlo + 3 * t, thi + 3 * t, plo, phi);
        double b = box > separated ? box : tri_bound(tris + 9 * t, v, nv, n, d, nf, separated);
        if (b == -INFINITY)
            return -INFINITY;
        if (b < bound)
            bound = b;
    }
    int inside = 1;
    for (Py_ssize_t i = 0; i < nv && inside; i++)
        for (int k = 0; k < 3; k++)
            if (!(v[3 * i + k] >= blo[k] && v[3 * i + k] <= bhi[k]))
                inside = 0;
    if (nv > 0 && inside && fabs(winding(v, tris, nt)) >= 0.5)
        return -INFINITY;
    return bound;
}

static double gap_b(const double *v, Py_ssize_t nv, const double *tris, const double *tlo, const double *thi,
                    Py_ssize_t nt, double need, int iterations)
{
    if (nv == 0)
        return -INFINITY;
    double plo[3], phi[3];
    box_of(v, nv, plo, phi);
    double bound = INFINITY;
    for (Py_ssize_t t = 0; t < nt; t++) {
        double b = box_distance(tlo + 3 * t, thi + 3 * t, plo, phi);
        if (b - ROUNDING < need) {
            double f = fw_tri(tris + 9 * t, v, nv, need, iterations);
            if (f > b)
                b = f;
        }
        b -= ROUNDING;
        if (b < bound)
            bound = b;
        if (bound < need)
            return -INFINITY; /* not shown: the caller measures */
    }
    return bound;
}

static PyObject *py_gap_bound(PyObject *self, PyObject *args)
{
    PyObject *o[4];
    double need;
    int iterations;
    if (!PyArg_ParseTuple(args, "OOOOdi:gap_bound", &o[0], &o[1], &o[2], &o[3], &need, &iterations))
        return NULL;
    static const char *const names[4] = {"pverts", "tris", "lo", "hi"};
    static const int dims[4] = {2, 3, 2, 2};
    Buf b[4];
    if (take_all(o, b, 4, names, dims) < 0)
        return NULL;
    Py_ssize_t nt = b[1].b.shape[0];
    if (b[2].b.shape[0] != nt || b[3].b.shape[0] != nt) {
        drop(b, 4);
        PyErr_SetString(PyExc_ValueError, "gap_bound: one box per triangle");
        return NULL;
    }
    double out = gap_b(b[0].b.buf, b[0].b.shape[0], b[1].b.buf, b[2].b.buf, b[3].b.buf, nt, need, iterations);
    drop(b, 4);
    return PyFloat_FromDouble(out);
}

static PyObject *py_separation(PyObject *self, PyObject *args)
{
    PyObject *o[3];
    if (!PyArg_ParseTuple(args, "OOO:separation", &o[0], &o[1], &o[2]))
        return NULL;
    static const char *const names[3] = {"verts", "normals", "offsets"};
    static const int dims[3] = {2, 2, 1};
    Buf b[3];
    if (take_all(o, b, 3, names, dims) < 0)
        return NULL;
    if (b[2].b.shape[0] != b[1].b.shape[0]) {
        drop(b, 3);
        PyErr_SetString(PyExc_ValueError, "separation: one offset per normal");
        return NULL;
    }
    double out = sep(b[0].b.buf, b[0].b.shape[0], b[1].b.buf, b[2].b.buf, b[1].b.shape[0]);
    drop(b, 3);
    return PyFloat_FromDouble(out);
}

static PyObject *py_mesh_separation(PyObject *self, PyObject *args)
{
    PyObject *o[8];
    double separated;
    if (!PyArg_ParseTuple(args, "OOOOOOOOd:mesh_separation", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7],
                          &separated))
        return NULL;
    static const char *const names[8] = {"pverts", "normals", "offsets", "tris", "lo", "hi", "box_lo", "box_hi"};
    static const int dims[8] = {2, 2, 1, 3, 2, 2, 1, 1};
    Buf b[8];
    if (take_all(o, b, 8, names, dims) < 0)
        return NULL;
    Py_ssize_t nt = b[3].b.shape[0];
    if (b[2].b.shape[0] != b[1].b.shape[0] || b[4].b.shape[0] != nt || b[5].b.shape[0] != nt || b[6].b.shape[0] != 3
        || b[7].b.shape[0] != 3) {
        drop(b, 8);
        PyErr_SetString(PyExc_ValueError, "mesh_separation: mismatched array lengths");
        return NULL;
    }
    double out = mesh_sep(b[0].b.buf, b[0].b.shape[0], b[1].b.buf, b[2].b.buf, b[1].b.shape[0], b[3].b.buf, b[4].b.buf,
                          b[5].b.buf, nt, b[6].b.buf, b[7].b.buf, separated);
    drop(b, 8);
    return PyFloat_FromDouble(out);
}

static PyMethodDef methods[] = {
    {"separation", py_separation, METH_VARARGS, "collide.separation on arrays: verts, normals, offsets."},
    {"mesh_separation", py_mesh_separation, METH_VARARGS,
     "collide.mesh_separation on arrays: pverts, normals, offsets, tris, lo, hi, box_lo, box_hi, separated."},
    {"gap_bound", py_gap_bound, METH_VARARGS, "collide.gap_bound on arrays: pverts, tris, lo, hi, need, iterations."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_proofs",
                                    "Compiled separating-plane proofs (engine/collide.py).", -1, methods};

PyMODINIT_FUNC PyInit__proofs(void)
{
    return PyModule_Create(&module);
}
