/* gripdesign.engine._clip: triangles clipped by half-spaces, compiled (engine/clipping.py): the
   riser corridor's reach and the pad-thickness probe's depth.

   slab_reach(tris, y_lo, y_hi, z_hi) -> float: the largest x of the triangles tris ((T,3,3)
   float64, C-contiguous, mm) inside the slab y_lo <= y <= y_hi, z <= z_hi, -inf when none
   meets it. Each triangle is clipped by Sutherland and Hodgman's method (Comm. ACM 17(1),
   1974) to y <= y_hi, then -y <= -y_lo, then z <= z_hi, operation for operation as
   engine/clipping.py's clip writes it: f = sign * p[axis] - bound (> 0 outside; here as the
   plane's n . p - d with n = sign times a unit axis, whose zero products add nothing), a vertex
   with f <= 0 kept, an edge whose ends differ cut at t = f(a) / (f(a) - f(b)) into
   a + t (b - a) with its own coordinate set to sign * bound, the kept vertices and cuts in
   cyclic order. Built with -ffp-contract=off and no fast-math, so every value is the IEEE
   double numpy computes: tests/test_clipping.py compares the two bit for bit. A triangle
   that numpy's prefilter skips (every vertex outside one bound) clips to nothing here, and
   one with every vertex inside clips to itself, so the two agree on those too.

   halfspace_reach(tris, planes, u) -> float: the largest u . x over the triangles ((T,3,3))
   inside every half-space n . x <= d of planes ((P,4): n, d; at most MAXP), -inf when none
   meets them all: the same clipping with f = n . p - d (x, y, z summed left to right) and
   no coordinate set exactly (a plane need not be axis-aligned). tests/test_clipping.py
   compares it with a linear program per triangle.
*/
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <string.h>

#define MAXP 64          /* planes of halfspace_reach */
#define MAXV (3 + MAXP)   /* a clip adds at most one vertex to a convex polygon */

/* One clip of the polygon a (na vertices) to pl[0..2] . p <= pl[3] into b; returns nb. snap >= 0:
   the plane is axis-aligned (pl[snap] = +-1, the others 0) and each cut point's coordinate snap is
   set to pl[snap] * pl[3], the bound exactly (the slab; f is then sign * p[axis] - bound bit for
   bit, the zero products adding nothing). */
static int clip(double (*a)[3], int na, double (*b)[3], const double *pl, int snap)
{
    double f[MAXV];
    int nb = 0;
    for (int i = 0; i < na; i++)
        f[i] = a[i][0] * pl[0] + a[i][1] * pl[1] + a[i][2] * pl[2] - pl[3];
    for (int i = 0; i < na; i++) {
        int j = i + 1 < na ? i + 1 : 0;
        int in_a = f[i] <= 0.0, in_b = f[j] <= 0.0;
        if (in_a) {
            b[nb][0] = a[i][0], b[nb][1] = a[i][1], b[nb][2] = a[i][2];
            nb++;
        }
        if (in_a != in_b) {
            double t = f[i] / (f[i] - f[j]);
            for (int c = 0; c < 3; c++)
                b[nb][c] = a[i][c] + t * (a[j][c] - a[i][c]);
            if (snap >= 0)
                b[nb][snap] = pl[snap] * pl[3];
            nb++;
        }
    }
    return nb;
}

/* The largest u . x over the triangles clipped to the planes (np_ rows of 4), -inf when none is
   left; snaps[h] as clip's snap for plane h (NULL: none). */
static double clipped_max(const double *tris, Py_ssize_t n, const double *planes, int np_, const int *snaps,
                          const double *u)
{
    double best = -INFINITY;
    double p[MAXV][3], q[MAXV][3];
    for (Py_ssize_t t = 0; t < n; t++) {
        const double *v = tris + 9 * t;
        int out = 0;
        for (int h = 0; h < np_ && !out; h++) {
            const double *pl = planes + 4 * h;
            out = 1;
            for (int k = 0; k < 3 && out; k++)
                out = v[3 * k] * pl[0] + v[3 * k + 1] * pl[1] + v[3 * k + 2] * pl[2] - pl[3] > 0.0;
        }
        if (out)
            continue; /* every vertex outside one plane: it clips to nothing */
        int na = 3;
        for (int i = 0; i < 9; i++)
            p[i / 3][i % 3] = v[i];
        for (int h = 0; h < np_ && na > 0; h++) {
            int nb = clip(p, na, q, planes + 4 * h, snaps ? snaps[h] : -1);
            for (int i = 0; i < nb; i++)
                p[i][0] = q[i][0], p[i][1] = q[i][1], p[i][2] = q[i][2];
            na = nb;
        }
        for (int i = 0; i < na; i++) {
            double x = p[i][0] * u[0] + p[i][1] * u[1] + p[i][2] * u[2];
            if (x > best)
                best = x;
        }
    }
    return best;
}

static double reach(const double *tris, Py_ssize_t n, double y_lo, double y_hi, double z_hi)
{
    const double planes[12] = {0.0, 1.0, 0.0, y_hi, 0.0, -1.0, 0.0, -y_lo, 0.0, 0.0, 1.0, z_hi};
    const int snaps[3] = {1, 1, 2};
    const double u[3] = {1.0, 0.0, 0.0};
    return clipped_max(tris, n, planes, 3, snaps, u);
}

static PyObject *halfspace_reach(PyObject *self, PyObject *args)
{
    PyObject *to, *po;
    double u[3];
    if (!PyArg_ParseTuple(args, "OO(ddd):halfspace_reach", &to, &po, &u[0], &u[1], &u[2]))
        return NULL;
    Py_buffer b, c;
    if (PyObject_GetBuffer(to, &b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return NULL;
    if (PyObject_GetBuffer(po, &c, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        PyBuffer_Release(&b);
        return NULL;
    }
    int ok = b.ndim == 3 && b.shape[1] == 3 && b.shape[2] == 3 && b.itemsize == 8 && b.format && !strcmp(b.format, "d")
             && c.ndim == 2 && c.shape[1] == 4 && c.shape[0] <= MAXP && c.itemsize == 8 && c.format
             && !strcmp(c.format, "d");
    double out = ok ? clipped_max((const double *)b.buf, b.shape[0], (const double *)c.buf, (int)c.shape[0], NULL, u)
                    : 0.0;
    PyBuffer_Release(&b);
    PyBuffer_Release(&c);
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "halfspace_reach: tris (T, 3, 3) and planes (P <= 64, 4), C-contiguous float64");
        return NULL;
    }
    return PyFloat_FromDouble(out);
}

static PyObject *slab_reach(PyObject *self, PyObject *args)
{
    PyObject *obj;
    double y_lo, y_hi, z_hi;
    if (!PyArg_ParseTuple(args, "Oddd:slab_reach", &obj, &y_lo, &y_hi, &z_hi))
        return NULL;
    Py_buffer b;
    if (PyObject_GetBuffer(obj, &b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return NULL;
    if (b.ndim != 3 || b.shape[1] != 3 || b.shape[2] != 3 || b.itemsize != 8 || !b.format || b.format[0] != 'd'
        || b.format[1] != '\0') {
        PyBuffer_Release(&b);
        PyErr_SetString(PyExc_ValueError, "slab_reach: tris must be a C-contiguous (T, 3, 3) float64 array");
        return NULL;
    }
    double out = reach((const double *)b.buf, b.shape[0], y_lo, y_hi, z_hi);
    PyBuffer_Release(&b);
    return PyFloat_FromDouble(out);
}

static PyMethodDef methods[] = {
    {"slab_reach", slab_reach, METH_VARARGS, "The largest x of triangles (T,3,3) inside y_lo <= y <= y_hi, z <= z_hi."},
    {"halfspace_reach", halfspace_reach, METH_VARARGS, "The largest u . x of triangles (T,3,3) inside planes (P,4)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_clip",
                                    "Compiled triangle clipping (engine/clipping.py).", -1, methods};

PyMODINIT_FUNC PyInit__clip(void)
{
    return PyModule_Create(&module);
}
