"""Contact wrenches of the friction-pyramid edges.

docs/design.md §4, "Wrenches and the torque scale": ``w_ik = (f_ik, (p_i - c) x f_ik / rho)`` with c the
part's centre of mass (uniform solid) and rho the largest distance from c to a
vertex of the part's mesh (the torque scale of Ferrari & Canny 1992 made
dimensionless, as in Miller & Allen's GraspIt!, but with unit edges).
"""
from __future__ import annotations

import numpy as np

from gripdesign.engine.cones import pyramid


def contact_wrenches(points: np.ndarray, normals: np.ndarray, tangents: np.ndarray,
                     com: np.ndarray, rho: float, mu: float, s: int) -> np.ndarray:
    """Wrenches of every pyramid edge: shape (n, s, 6) float64, (force, torque / rho).

    points: (n, 3) contact points, mm, part frame; normals: (n, 3) outward unit;
    tangents: (n, 3) unit t1; com: (3,) mm; rho: mm (> 0).
    """
    f = pyramid(normals, tangents, mu, s)
    r = (np.asarray(points, dtype=np.float64) - np.asarray(com, dtype=np.float64))[:, None, :]
    tau = np.cross(np.broadcast_to(r, f.shape), f) / float(rho)
    return np.concatenate([f, tau], axis=-1)


def grasp_wrenches(contact_w: np.ndarray, triplets: np.ndarray) -> np.ndarray:
    """Stack the wrenches of each triplet's contacts: (m, 3 s, 6) from (n, s, 6) and (m, 3) ids."""
    w = contact_w[np.asarray(triplets)]  # (m, 3, s, 6)
    return w.reshape(w.shape[0], -1, 6)
