/* gripdesign.engine._polish: the pose search's Nelder-Mead polish, compiled.

   engine/pose.py polishes each seed of its grid with Nelder-Mead (Nelder and Mead, Comput. J. 7,
   1965; the variant of scipy.optimize.minimize(method="Nelder-Mead"), adaptive=False, no bounds)
   over the gripper axis, minimising the worst angle between a closing direction and an inward
   contact normal. In Python each of its ~800 objective calls per design costs ~40 us of
   interpreter work; here the method and both objectives are written operation for operation as
   engine/neldermead.py and engine/pose.py write them (_axis_frame, _free_worst with value_only,
   _finger_best, _objective), so the results are the same IEEE doubles (built with
   -ffp-contract=off, no fast-math; cos, sin, atan2, acos and sqrt are the C library's, which
   Python's math module calls too). The simplex is ordered by a stable sort, NaN last, as
   engine.neldermead.nelder_mead orders it. tests/test_check_twins.py compares the two bit for bit.

   free(x0, side, u, m) -> (tilt, azimuth): free closing directions about the axis (x0: 2 floats);
   centric(x0, side, u, m, offsets) -> (tilt, azimuth, spin): 120-deg jaws (x0, offsets: 3 floats).
   u: 9 m floats, the inward normals finger by finger, part by part ((3, m, 3) row-major: the
   pose search's per_finger lists); side: +1 or -1; m: 1 to MAXM parts.
*/
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <string.h>

#define MAXM 4                           /* parts: pose.py polishes more with numpy's objective */
#define MAXC (MAXM + MAXM * (MAXM - 1))  /* candidate azimuths of _finger_best */
#define XATOL 1e-9
#define FATOL 1e-12
#define MAXITER 4000
#define PI 3.141592653589793             /* math.pi */

typedef struct {
    int side, m, centric;
    double u[3 * MAXM * 3]; /* [finger][part][xyz] */
    double off[3];          /* centric: the jaws' azimuth offsets from the spin */
} Obj;

/* pose._axis_frame: (a, b) for the axis y = (tilt, azimuth) on one side. */
static void axis_frame(const double *y, int side, double *a, double *b)
{
    double st = sin(y[0]), ct = cos(y[0]);
    double ex = st * cos(y[1]), ey = st * sin(y[1]), ez = (double)side * ct;
    double r = 1.0 - ex * ex;
    double norm = sqrt(1e-300 > r ? 1e-300 : r); /* Python's max(r, 1e-300) */
    a[0] = (1.0 - ex * ex) / norm, a[1] = -ex * ey / norm, a[2] = -ex * ez / norm;
    b[0] = ey * a[2] - ez * a[1], b[1] = ez * a[0] - ex * a[2], b[2] = ex * a[1] - ey * a[0];
}

/* pose._finger_best: max over t of min_i (p_i cos t + q_i sin t) over _envelope_max's
   candidates in their order, returning as soon as the best reaches stop. */
static double finger_best(const double *p, const double *q, int m, double stop)
{
    double cands[MAXC];
    int nc = 0;
    for (int i = 0; i < m; i++)
        cands[nc++] = atan2(q[i], p[i]);
    for (int i = 0; i < m; i++)
        for (int j = i + 1; j < m; j++) {
            double r = atan2(-(p[i] - p[j]), q[i] - q[j]);
            cands[nc++] = r;
            cands[nc++] = r + PI;
        }
    double best_v = -2.0;
    for (int k = 0; k < nc; k++) {
        double c = cos(cands[k]), s = sin(cands[k]), v = 2.0;
        for (int i = 0; i < m; i++) {
            double w = p[i] * c + q[i] * s;
            if (w < v) {
                v = w;
                if (v <= best_v)
                    break;
            }
        }
        if (v > best_v) {
            best_v = v;
            if (best_v >= stop)
                break;
        }
    }
    return best_v;
}

/* acos(max(-1.0, min(1.0, v))) as Python evaluates it */
static double clipped_acos(double v)
{
    double lo = 1.0 < v ? 1.0 : v;
    return acos(-1.0 > lo ? -1.0 : lo);
}

/* pose._free_worst(y, side, inward, per_finger, value_only=True)[0] */
static double free_worst(const double *y, const Obj *o)
{
    double a[3], b[3], p[MAXM], q[MAXM], least = 1.0;
    axis_frame(y, o->side, a, b);
    for (int k = 0; k < 3; k++) {
        for (int i = 0; i < o->m; i++) {
            const double *u = o->u + (k * o->m + i) * 3;
            p[i] = u[0] * a[0] + u[1] * a[1] + u[2] * a[2];
            q[i] = u[0] * b[0] + u[1] * b[1] + u[2] * b[2];
        }
        double best = finger_best(p, q, o->m, least);
        if (best < least)
            least = best;
    }
    return clipped_acos(least);
}

/* pose._objective: the worst angle of 120-deg jaws for x = (tilt, azimuth, spin) */
static double centric_worst(const double *x, const Obj *o)
{
    double a[3], b[3], least = 1.0;
    axis_frame(x, o->side, a, b);
    for (int k = 0; k < 3; k++) {
        double theta = x[2] + o->off[k], c = cos(theta), s = sin(theta);
        double dx = c * a[0] + s * b[0], dy = c * a[1] + s * b[1], dz = c * a[2] + s * b[2];
        for (int i = 0; i < o->m; i++) {
            const double *u = o->u + (k * o->m + i) * 3;
            double v = u[0] * dx + u[1] * dy + u[2] * dz;
            if (v < least)
                least = v;
        }
    }
    return clipped_acos(least);
}

static double objective(const double *x, const Obj *o)
{
    return o->centric ? centric_worst(x, o) : free_worst(x, o);
}

/* numpy's float order: a < b, NaN after every number */
static int before(double a, double b)
{
    return a < b || (isnan(b) && !isnan(a));
}

/* Stable insertion sort of the simplex by value (engine.neldermead: a stable sort). */
static void order(double sim[][3], double *fsim, int n)
{
    for (int i = 1; i <= n; i++) {
        double f = fsim[i], v[3];
        memcpy(v, sim[i], sizeof v);
        int j = i - 1;
        while (j >= 0 && before(f, fsim[j])) {
            fsim[j + 1] = fsim[j];
            memcpy(sim[j + 1], sim[j], sizeof v);
            j--;
        }
        fsim[j + 1] = f;
        memcpy(sim[j + 1], v, sizeof v);
    }
}

static int converged(double sim[][3], const double *fsim, int n)
{
    double dx = -INFINITY, df = -INFINITY; /* Python's max over the generators */
    for (int j = 1; j <= n; j++)
        for (int i = 0; i < n; i++) {
            double d = fabs(sim[j][i] - sim[0][i]);
            if (d > dx || j + i == 1)
                dx = d;
        }
    for (int j = 1; j <= n; j++) {
        double d = fabs(fsim[0] - fsim[j]);
        if (d > df || j == 1)
            df = d;
    }
    return dx <= XATOL && df <= FATOL;
}

/* One step after the reflection failed to improve on the second worst: contract or shrink. */
static void contract(double sim[][3], double *fsim, int n, const double *xbar, double fxr, const Obj *o)
{
    double xc[3], fxc;
    int shrink;
    const double *w = sim[n];
    if (fxr < fsim[n]) { /* outside contraction */
        for (int i = 0; i < n; i++)
            xc[i] = 1.5 * xbar[i] - 0.5 * w[i];
        fxc = objective(xc, o);
        shrink = !(fxc <= fxr);
    } else { /* inside contraction */
        for (int i = 0; i < n; i++)
            xc[i] = 0.5 * xbar[i] + 0.5 * w[i];
        fxc = objective(xc, o);
        shrink = !(fxc < fsim[n]);
    }
    if (!shrink) {
        memcpy(sim[n], xc, sizeof(double) * n), fsim[n] = fxc;
        return;
    }
    for (int j = 1; j <= n; j++) {
        for (int i = 0; i < n; i++)
            sim[j][i] = sim[0][i] + 0.5 * (sim[j][i] - sim[0][i]);
        fsim[j] = objective(sim[j], o);
    }
}

/* engine.neldermead.nelder_mead(objective, x0) with its default tolerances, in place on x. */
static void nelder_mead(double *x, int n, const Obj *o)
{
    double sim[4][3] = {{0.0}}, fsim[4];
    for (int j = 0; j <= n; j++) {
        memcpy(sim[j], x, sizeof(double) * n);
        if (j > 0)
            sim[j][j - 1] = sim[j][j - 1] != 0 ? (1 + 0.05) * sim[j][j - 1] : 0.00025;
    }
    for (int j = 0; j <= n; j++)
        fsim[j] = objective(sim[j], o);
    order(sim, fsim, n);
    order(sim, fsim, n);
    for (int it = 1; it < MAXITER; it++) {
        if (converged(sim, fsim, n))
            break;
        double xbar[3], xr[3], fxr;
        memcpy(xbar, sim[0], sizeof xbar);
        for (int j = 1; j < n; j++)
            for (int i = 0; i < n; i++)
                xbar[i] = xbar[i] + sim[j][i];
        for (int i = 0; i < n; i++)
            xbar[i] = xbar[i] / n;
        for (int i = 0; i < n; i++)
            xr[i] = 2 * xbar[i] - sim[n][i];
        fxr = objective(xr, o);
        if (fxr < fsim[0]) {
            double xe[3];
            for (int i = 0; i < n; i++)
                xe[i] = 3 * xbar[i] - 2 * sim[n][i];
            double fxe = objective(xe, o);
            if (fxe < fxr)
                memcpy(sim[n], xe, sizeof(double) * n), fsim[n] = fxe;
            else
                memcpy(sim[n], xr, sizeof(double) * n), fsim[n] = fxr;
        } else if (fxr < fsim[n - 1]) {
            memcpy(sim[n], xr, sizeof(double) * n), fsim[n] = fxr;
        } else {
            contract(sim, fsim, n, xbar, fxr, o);
        }
        order(sim, fsim, n);
    }
    memcpy(x, sim[0], sizeof(double) * n);
}

/* Fill the first `n` floats of seq into out; -1 with an exception on a wrong length or type. */
static int floats(PyObject *seq, double *out, Py_ssize_t n, const char *what)
{
    PyObject *fast = PySequence_Fast(seq, what);
    if (!fast)
        return -1;
    if (PySequence_Fast_GET_SIZE(fast) != n) {
        Py_DECREF(fast);
        PyErr_Format(PyExc_ValueError, "%s: expected %zd floats", what, n);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        out[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(fast, i));
        if (out[i] == -1.0 && PyErr_Occurred()) {
            Py_DECREF(fast);
            return -1;
        }
    }
    Py_DECREF(fast);
    return 0;
}

static PyObject *polish(PyObject *args, int centric)
{
    PyObject *xo, *uo, *oo = NULL;
    Obj o = {.centric = centric};
    int n = centric ? 3 : 2;
    double x[3];
    if (centric ? !PyArg_ParseTuple(args, "OiOiO:centric", &xo, &o.side, &uo, &o.m, &oo)
                : !PyArg_ParseTuple(args, "OiOi:free", &xo, &o.side, &uo, &o.m))
        return NULL;
    if (o.m < 1 || o.m > MAXM)
        return PyErr_Format(PyExc_ValueError, "m must be 1 to %d parts", MAXM);
    if (floats(xo, x, n, "x0") < 0 || floats(uo, o.u, 9 * o.m, "u") < 0 || (oo && floats(oo, o.off, 3, "offsets") < 0))
        return NULL;
    Py_BEGIN_ALLOW_THREADS
    nelder_mead(x, n, &o);
    Py_END_ALLOW_THREADS
    return centric ? Py_BuildValue("(ddd)", x[0], x[1], x[2]) : Py_BuildValue("(dd)", x[0], x[1]);
}

static PyObject *py_free(PyObject *self, PyObject *args)
{
    return polish(args, 0);
}

static PyObject *py_centric(PyObject *self, PyObject *args)
{
    return polish(args, 1);
}

static PyMethodDef methods[] = {
    {"free", py_free, METH_VARARGS, "free(x0, side, u, m) -> (tilt, azimuth): the polish of free directions."},
    {"centric", py_centric, METH_VARARGS,
     "centric(x0, side, u, m, offsets) -> (tilt, azimuth, spin): the polish of 120-deg jaws."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_polish",
                                    "The pose search's Nelder-Mead polish, compiled (engine/pose.py).", -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__polish(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m && PyModule_AddIntConstant(m, "MAXM", MAXM) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
