"""Slow, obviously-right twins of the fast paths (the definitions of docs/design.md, literally).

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


def paper_wrenches(points, normals, tangents, com, mu, s) -> np.ndarray:
    """The paper's wrenches, literally: edges f = u + mu (cos(2 pi k/s) t1 + sin(2 pi k/s) t2)
    (unit normal component), torque (p - c) x f in N mm, undivided: (n, s, 6)."""
    u = -np.asarray(normals, dtype=np.float64)
    t1 = np.asarray(tangents, dtype=np.float64)
    t2 = np.cross(u, t1)
    ang = 2.0 * np.pi * np.arange(s) / s
    f = u[:, None, :] + mu * (np.cos(ang)[None, :, None] * t1[:, None, :] + np.sin(ang)[None, :, None] * t2[:, None, :])
    r = np.asarray(points, dtype=np.float64) - np.asarray(com, dtype=np.float64)
    tau = np.cross(np.broadcast_to(r[:, None, :], f.shape), f)
    return np.concatenate([f, tau], axis=-1)


def scaled_wrenches(points, normals, tangents, com, rho, mu, s, scale) -> np.ndarray:
    """(n, s, 6) wrenches at a torque scale, each from its definition: "rho" divides torques by rho,
    a length L (mm, a float) by L (unit edges both), "paper" is paper_wrenches."""
    if scale == "paper":
        return paper_wrenches(points, normals, tangents, com, mu, s)
    return contact_wrenches(points, normals, tangents, com, rho if scale == "rho" else float(scale), mu, s)


def signed_offset(w: np.ndarray) -> float:
    """Qhull's min facet offset of conv(w) (negative: the origin outside; 0.0 for a flat hull)."""
    try:
        hull = ConvexHull(w)
    except QhullError:
        return 0.0
    return float((-hull.equations[:, -1] / np.linalg.norm(hull.equations[:, :-1], axis=1)).min())


def scaled_reference(points, normals, tangents, com, rho, mu, s, scale, triplets) -> np.ndarray:
    """Per-triplet Qhull min facet offset (signed; 0 for a flat hull) at a torque scale: (m,)."""
    w = scaled_wrenches(points, normals, tangents, com, rho, mu, s, scale)
    return np.array([signed_offset(w[t].reshape(-1, 6)) for t in np.asarray(triplets)])
