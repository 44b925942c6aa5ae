/* gripdesign.engine._boxq.complete: the exhaustive search's depth-first walk over four parts or more,
   compiled. Included once, at the end of engine/_boxq.c (it uses that file's fits, relation, find_one
   and pair_one); engine/probe.py's ``complete`` calls it and docs/search.md ("Exhaustive") states it.

   For each hull (a pivot labeling's point, lo = hi) and the other parts' trees in the search's order,
   it finds one labeling of every part such that the hull grown by all of them fits (a solution
   through the pivot labeling), or proves that none exists:

   - one part left: its fitting row of highest stored Q (find, mode 1);
   - two parts left: pair (the later part of the two in the search's order as A);
   - more: the part with the fewest fitting rows in the hull's box (listed exactly, each listing
     capped at the fewest found so far; ties: the earlier part) is the branch; its rows are tried
     in descending stored Q (ties: the lower row); each grown hull must still have a fitting row in
     every other part left (forward checking, find mode 0), and the walk goes on from each one that
     does, in that order, until a solution is found.

   Every decision is hull_add's exact test (fits); pruning is the trees' (MARGIN). The walk is
   complete: a grown hull is dropped only when some part has no fitting row in it, so every solution
   through the pivot labeling would be reached. Per hull the answer depends on nothing but the hull
   and the trees, so batches split over threads give the same rows. */

typedef struct {
    double q;
    int64_t row;
} Cand;

/* One level of the walk: the branch part's fitting rows (cand), a scratch listing (tmp) and the
   parts left after the branch (todo, in order). */
typedef struct {
    Cand *cand, *tmp;
    Py_ssize_t cap_cand, cap_tmp;
    int *todo;
} Level;

typedef struct {
    const Tree *trees;
    Py_ssize_t k;
    const Tol *t;
    const double *eps; /* (9,) engine.match.eps_vector */
    Memo *memo;        /* per tree, for pair */
    int64_t query;     /* pair's memo stamp: one per pair call */
    int64_t *stack;    /* find_one's */
    Pair *pstack;      /* pair_one's */
    Level *lev;        /* per depth */
    int64_t *out;      /* (k,) the rows found, by tree */
    Py_ssize_t most;   /* the longest branch listing */
    int oom;
} Walk;

/* The box (centre c, half-widths w, scaled space) of the hull lo, hi: engine.probe.box_of. */
static void box_c(const Walk *W, const double *lo, const double *hi, double *c, double *w)
{
    const double *eps = W->eps, *per = W->trees[0].period;
    for (int k = 0; k < 5; k++) {
        int d = LIN[k];
        c[d] = (lo[d] + hi[d]) / (2.0 * eps[d]);
        w[d] = 2.0 - (hi[d] - lo[d]) / eps[d] / 2.0;
    }
    double ll = log(lo[DD]), lh = log(hi[DD]);
    c[DD] = (ll + lh) / (2.0 * eps[DD]);
    w[DD] = 2.0 - (lh - ll) / eps[DD] / 2.0;
    for (int k = 0; k < 3; k++) {
        int d = THETA[k];
        double arc = wrap(hi[d] - lo[d], W->t->two_pi), p = per[d];
        double v = fmod((lo[d] + arc / 2.0 + W->t->two_pi / 2.0) / eps[d], p); /* pi as Python's */
        c[d] = v < 0.0 ? v + p : v >= p ? 0.0 : v;
        w[d] = 2.0 - arc / eps[d] / 2.0;
    }
}

static int by_q(const void *a, const void *b)
{
    const Cand *x = a, *y = b;
    if (x->q != y->q)
        return x->q > y->q ? -1 : 1;
    return x->row < y->row ? -1 : x->row > y->row;
}

static int grow(Cand **buf, Py_ssize_t *cap, Py_ssize_t need)
{
    if (need <= *cap)
        return 0;
    Py_ssize_t n = *cap ? *cap : 256;
    while (n < need)
        n *= 2;
    Cand *p = realloc(*buf, sizeof(Cand) * n);
    if (!p)
        return -1;
    *buf = p;
    *cap = n;
    return 0;
}

/* The rows of T fitting the hull (in the box c +- w) into *buf, at most limit of them: the count, or
   limit + 1 when there are more (the listing then stops); -1 when out of memory. */
static Py_ssize_t list_rows(Walk *W, const Tree *T, const double *lo, const double *hi, const double *c,
                            const double *w, Py_ssize_t limit, Cand **buf, Py_ssize_t *cap)
{
    Py_ssize_t n = 0, top = 0;
    if (T->n == 0)
        return 0;
    W->stack[top++] = T->off[T->levels] - 1;
    while (top) {
        int64_t g = W->stack[--top];
        int inside;
        if (!relation(T->period, T->nlo + g * DIM, T->nhi + g * DIM, c, w, &inside))
            continue;
        Py_ssize_t j = level_of(T, g);
        if (j == 0) {
            int64_t leaf = g - T->off[0];
            for (int p = 0; p < LEAF; p++) {
                int64_t row = T->leaf_rows[leaf * LEAF + p];
                if (row >= T->n || !point_maybe(T->period, T->leaf_u + (leaf * LEAF + p) * DIM, c, w)
                    || !fits(W->t, lo, hi, T->feats + row * DIM, NULL, NULL))
                    continue;
                if (n == limit)
                    return limit + 1;
                if (grow(buf, cap, n + 1) < 0)
                    return -1;
                (*buf)[n++] = (Cand){T->q[row], row};
            }
            continue;
        }
        int64_t kid[2];
        int nk = children(T, j, g, kid);
        for (int i = nk - 1; i >= 0; i--)
            W->stack[top++] = kid[i];
    }
    return n;
}

/* Whether the hull lo, hi (its box c, w) extends to a solution with a row of each of the n parts
   todo[0..n-1]; the rows go to W->out. depth: this level's index in W->lev. */
static int walk(Walk *W, int depth, const int *todo, int n, const double *lo, const double *hi)
{
    double c[DIM], w[DIM];
    box_c(W, lo, hi, c, w);
    if (n == 1) {
        int64_t r = find_one(&W->trees[todo[0]], W->t, lo, hi, c, w, 1, W->stack);
        W->out[todo[0]] = r;
        return r >= 0;
    }
    if (n == 2) {
        int a = todo[1], b = todo[0];
        int64_t ra, rb;
        pair_one(&W->trees[a], &W->trees[b], &W->memo[a], &W->memo[b], W->query++, W->t, lo, hi, c, w, W->pstack,
                 &ra, &rb);
        W->out[a] = ra, W->out[b] = rb;
        return ra >= 0;
    }
    Level *L = &W->lev[depth];
    Py_ssize_t best = -1;
    int pick = -1;
    for (int i = 0; i < n; i++) { /* the part with the fewest fitting rows branches */
        const Tree *T = &W->trees[todo[i]];
        Py_ssize_t got = list_rows(W, T, lo, hi, c, w, best < 0 ? PY_SSIZE_T_MAX - 1 : best - 1, &L->tmp, &L->cap_tmp);
        if (got < 0)
            return W->oom = 1, 0;
        if (best >= 0 && got >= best)
            continue;
        Cand *s = L->cand;
        Py_ssize_t sc = L->cap_cand;
        L->cand = L->tmp, L->cap_cand = L->cap_tmp, L->tmp = s, L->cap_tmp = sc;
        best = got, pick = i;
        if (got == 0)
            return 0;
    }
    const Tree *B = &W->trees[todo[pick]];
    W->most = best > W->most ? best : W->most;
    int *rest = L->todo, nr = 0;
    for (int i = 0; i < n; i++)
        if (i != pick)
            rest[nr++] = todo[i];
    qsort(L->cand, (size_t)best, sizeof(Cand), by_q);
    for (Py_ssize_t i = 0; i < best; i++) {
        double lo2[DIM], hi2[DIM], c2[DIM], w2[DIM];
        int64_t row = L->cand[i].row;
        fits(W->t, lo, hi, B->feats + row * DIM, lo2, hi2);
        box_c(W, lo2, hi2, c2, w2);
        int live = 1;
        for (int p = 0; p < nr && live; p++) /* forward checking */
            live = find_one(&W->trees[rest[p]], W->t, lo2, hi2, c2, w2, 0, W->stack) >= 0;
        if (live && walk(W, depth + 1, rest, nr, lo2, hi2)) {
            W->out[todo[pick]] = row;
            return 1;
        }
        if (W->oom)
            return 0;
    }
    return 0;
}

static const char complete_doc[] = "complete(trees, tol, eps, lo, hi, out) -> the longest branch listing: per "
                                   "hull i one row of each tree completing a solution (out[i, j] the row of tree "
                                   "j), or -1 throughout (engine/_boxdfs.h).";

static void free_walk(Walk *W)
{
    if (W->memo)
        for (Py_ssize_t j = 0; j < W->k; j++)
            free_memo(&W->memo[j]);
    if (W->lev)
        for (Py_ssize_t d = 0; d < W->k; d++)
            free(W->lev[d].cand), free(W->lev[d].tmp), free(W->lev[d].todo);
    free(W->memo), free(W->lev), free(W->stack), free(W->pstack), free(W->out);
}

static int alloc_walk(Walk *W)
{
    Py_ssize_t k = W->k, levels = 0;
    W->memo = calloc(k, sizeof(Memo));
    W->lev = calloc(k, sizeof(Level));
    W->out = malloc(sizeof(int64_t) * k);
    if (!W->memo || !W->lev || !W->out)
        return -1;
    for (Py_ssize_t j = 0; j < k; j++) {
        const Tree *T = &W->trees[j];
        int64_t nl = T->off[1], nn = T->off[T->levels];
        Memo *M = &W->memo[j];
        *M = (Memo){malloc(sizeof(uint32_t) * nl), malloc(sizeof(int64_t) * nl), malloc(sizeof(int64_t) * nn),
                    malloc(nn)};
        W->lev[j].todo = malloc(sizeof(int) * k);
        if (!M->mask || !M->stamp || !M->nstamp || !M->nmeets || !W->lev[j].todo)
            return -1;
        for (int64_t i = 0; i < nl; i++)
            M->stamp[i] = -1;
        for (int64_t i = 0; i < nn; i++)
            M->nstamp[i] = -1;
        levels = T->levels > levels ? T->levels : levels;
    }
    W->stack = malloc(sizeof(int64_t) * (2 * levels + 4));
    W->pstack = malloc(sizeof(Pair) * (4 * levels + 6));
    return W->stack && W->pstack ? 0 : -1;
}

static PyObject *release_trees(Held *held, Py_ssize_t k, Tree *trees, Held *h)
{
    for (Py_ssize_t j = 0; j < k; j++)
        release(&held[j]);
    free(held), free(trees);
    release(h);
    return NULL;
}

static PyObject *py_complete(PyObject *self, PyObject *args)
{
    PyObject *tso, *tolo, *epso, *loo, *hio, *outo;
    Held h = {.n = 0};
    Tol t;
    Py_ssize_t m, m2, ne, mo;
    if (!PyArg_ParseTuple(args, "O!OOOOO:complete", &PyTuple_Type, &tso, &tolo, &epso, &loo, &hio, &outo))
        return NULL;
    Py_ssize_t k = PyTuple_GET_SIZE(tso);
    if (k < 3)
        return PyErr_Format(PyExc_ValueError, "complete takes 3 trees or more");
    Held *held = calloc(k, sizeof(Held)); /* one per tree: its 10 arrays */
    Tree *trees = malloc(sizeof(Tree) * k);
    if (!held || !trees) {
        free(held), free(trees);
        return PyErr_NoMemory();
    }
    const double *lo, *hi, *eps;
    int64_t *out;
    for (Py_ssize_t j = 0; j < k; j++)
        if (hold_tree(&held[j], PyTuple_GET_ITEM(tso, j), &trees[j]) < 0)
            return release_trees(held, k, trees, &h);
    if (parse_tol(tolo, &t) == 0 || !(eps = hold(&h, epso, "eps", 'd', 0, 1, -1, &ne))
        || !(lo = hold(&h, loo, "lo", 'd', 0, 2, DIM, &m)) || !(hi = hold(&h, hio, "hi", 'd', 0, 2, DIM, &m2))
        || !(out = hold(&h, outo, "out", 'q', 1, 2, k, &mo)))
        return release_trees(held, k, trees, &h);
    if (m2 != m || mo != m || ne != DIM) {
        PyErr_SetString(PyExc_ValueError, "lo, hi and out must have the same rows, eps 9 values");
        return release_trees(held, k, trees, &h);
    }
    for (Py_ssize_t j = 1; j < k; j++)
        for (int d = 0; d < DIM; d++)
            if (trees[j].period[d] != trees[0].period[d]) {
                PyErr_SetString(PyExc_ValueError, "the trees must have the same periods");
                return release_trees(held, k, trees, &h);
            }
    Walk W = {.trees = trees, .k = k, .t = &t, .eps = eps};
    int ok = alloc_walk(&W) == 0;
    if (ok) {
        Py_BEGIN_ALLOW_THREADS
        int *all = malloc(sizeof(int) * k);
        W.oom = !all;
        for (Py_ssize_t i = 0; i < m && !W.oom; i++) {
            for (Py_ssize_t j = 0; j < k; j++)
                all[j] = (int)j, W.out[j] = -1;
            int found = walk(&W, 0, all, (int)k, lo + i * DIM, hi + i * DIM);
            for (Py_ssize_t j = 0; j < k; j++)
                out[i * k + j] = found ? W.out[j] : -1;
        }
        free(all);
        Py_END_ALLOW_THREADS
        ok = !W.oom;
    }
    free_walk(&W);
    release_trees(held, k, trees, &h);
    if (!ok)
        return PyErr_NoMemory();
    return PyLong_FromSsize_t(W.most);
}
