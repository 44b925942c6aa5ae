"""Slow, obviously-right twins of the fast paths (DESIGN.md definitions, literally).

Q: scipy's Qhull hull of the 3s wrenches per triplet; FC: a linear program.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError

from gripdesign.engine.wrenches import contact_wrenches

FC_EPS = 1e-9


def qhull_quality(w: np.ndarray) -> float:
    """Ferrari-Canny Q of one grasp's wrenches w (3s, 6): min facet offset, 0 unless FC."""
    try:
        hull = ConvexHull(w)
    except QhullError:
        return 0.0  # flat hull: the origin cannot be strictly inside
    offsets = -hull.equations[:, -1] / np.linalg.norm(hull.equations[:, :-1], axis=1)
    q = float(offsets.min())
    return q if q > FC_EPS else 0.0


def lp_force_closure(w: np.ndarray, margin: float = 1e-7) -> bool:
    """Origin strictly inside conv(w): max t s.t. sum l_j w_j = 0, sum l = 1, l_j >= t."""
    m = w.shape[0]
    c = np.zeros(m + 1)
    c[-1] = -1.0
    a_eq = np.zeros((7, m + 1))
    a_eq[:6, :m] = w.T
    a_eq[6, :m] = 1.0
    b_eq = np.zeros(7)
    b_eq[6] = 1.0
    a_ub = np.hstack([-np.eye(m), np.ones((m, 1))])
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(m), A_eq=a_eq, b_eq=b_eq,
                  bounds=[(0, None)] * m + [(None, None)], method="highs")
    return bool(res.status == 0 and -res.fun > margin)


def reference_quality(points, normals, tangents, com, rho, mu, s, triplets) -> np.ndarray:
    """Per-triplet Qhull Q for triplets (m, 3) of contact ids: (m,) float64."""
    w = contact_wrenches(points, normals, tangents, com, rho, mu, s)
    return np.array([qhull_quality(w[t].reshape(-1, 6)) for t in np.asarray(triplets)])
