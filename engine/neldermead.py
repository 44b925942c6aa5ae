"""Nelder-Mead on plain floats: the pose search's polish (engine/pose.py), step for step as scipy's
(engine/_polish.c is the same in C, used for up to four parts).

The pose search minimises over 2 or 3 variables, where scipy.optimize.minimize's per-step array
overhead costs more than the objective; this is the same method with the same arithmetic in the
same order (tests/test_check_twins.py compares the two bit for bit).
"""
from __future__ import annotations

import numpy as np


def nelder_mead(func, x0: np.ndarray, xatol: float = 1e-9, fatol: float = 1e-12, maxiter: int = 4000) -> np.ndarray:
    """The minimiser (n,) of scipy.optimize.minimize(func, x0, method="Nelder-Mead",
    options={"xatol", "fatol", "maxiter"}) (scipy >= 1.x, adaptive=False, no bounds), step for
    step: the same initial simplex, the same reflection, expansion, contraction and shrink
    arithmetic in the same order and the same stopping rule, but on plain floats: the pose
    search calls it on 2 or 3 variables, where scipy's per-step array overhead costs more than
    the objective (Nelder and Mead, Comput. J. 7, 1965). The simplex is ordered by a stable
    sort (equal values keep their order, NaN last): scipy orders it with np.argsort, whose
    order of equal values depends on the CPU (numpy's AVX-512 and AVX2 sorts are not
    stable), so the polish would otherwise differ between machines on ties.
    tests/test_check_twins.py compares it bit for bit with scipy's method given a stable
    argsort, and engine/_polish.c (the compiled polish) with it."""
    n = len(x0)
    sim = [[float(v) for v in x0]]
    for k in range(n):
        y = list(sim[0])
        y[k] = (1 + 0.05) * y[k] if y[k] != 0 else 0.00025
        sim.append(y)
    fsim = [func(v) for v in sim]
    for _ in range(2):  # scipy sorts twice before its first step
        order = np.argsort(np.array(fsim), kind="stable").tolist()
        sim, fsim = [sim[i] for i in order], [fsim[i] for i in order]
    iterations = 1
    while iterations < maxiter:
        best, worst = sim[0], sim[-1]
        if (max(abs(a - b) for v in sim[1:] for a, b in zip(v, best)) <= xatol
                and max(abs(fsim[0] - f) for f in fsim[1:]) <= fatol):
            break
        xbar = list(sim[0])
        for v in sim[1:-1]:
            xbar = [a + b for a, b in zip(xbar, v)]
        xbar = [a / n for a in xbar]
        xr = [2 * a - b for a, b in zip(xbar, worst)]
        fxr = func(xr)
        if fxr < fsim[0]:
            xe = [3 * a - 2 * b for a, b in zip(xbar, worst)]
            fxe = func(xe)
            sim[-1], fsim[-1] = (xe, fxe) if fxe < fxr else (xr, fxr)
        elif fxr < fsim[-2]:
            sim[-1], fsim[-1] = xr, fxr
        else:
            if fxr < fsim[-1]:  # outside contraction
                xc = [1.5 * a - 0.5 * b for a, b in zip(xbar, worst)]
                fxc = func(xc)
                shrink = not fxc <= fxr
            else:  # inside contraction
                xc = [0.5 * a + 0.5 * b for a, b in zip(xbar, worst)]
                fxc = func(xc)
                shrink = not fxc < fsim[-1]
            if not shrink:
                sim[-1], fsim[-1] = xc, fxc
            else:
                for j in range(1, n + 1):
                    sim[j] = [a + 0.5 * (b - a) for a, b in zip(sim[0], sim[j])]
                    fsim[j] = func(sim[j])
        iterations += 1
        order = np.argsort(np.array(fsim), kind="stable").tolist()
        sim, fsim = [sim[i] for i in order], [fsim[i] for i in order]
    return np.array(sim[0])
