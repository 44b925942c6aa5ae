"""Linearised Coulomb friction cones (friction pyramids).

docs/design.md §3, "Friction pyramid": with alpha = atan(mu), contact i's k-th edge is
``f_ik = cos(alpha) u_i + sin(alpha) (cos(2 pi k / s) t1_i + sin(2 pi k / s) t2_i)``,
k = 0..s-1, where u_i = -n_i is the inward axis and t2_i = u_i x t1_i. These
are unit vectors on the Coulomb cone (the pyramid is inscribed in the cone).
"""
from __future__ import annotations

import numpy as np


def pyramid_angles(s: int) -> np.ndarray:
    """Edge angles 2 pi k / s, k = 0..s-1: shape (s,), float64, radians."""
    return 2.0 * np.pi * np.arange(s, dtype=np.float64) / s


def contact_frames(normals: np.ndarray, tangents: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inward axis u = -n, t1 and t2 = u x t1 per contact.

    normals: (n, 3) float64 outward unit normals; tangents: (n, 3) unit t1 (part frame).
    Returns u, t1, t2, each (n, 3) float64.
    """
    u = -np.asarray(normals, dtype=np.float64)
    t1 = np.asarray(tangents, dtype=np.float64)
    return u, t1, np.cross(u, t1)


def pyramid(normals: np.ndarray, tangents: np.ndarray, mu: float, s: int) -> np.ndarray:
    """Unit pyramid edges f_ik of every contact: shape (n, s, 3), float64, part frame.

    normals: (n, 3) outward unit normals n_i; tangents: (n, 3) unit t1_i (the tangent rule, docs/design.md §2).
    """
    u, t1, t2 = contact_frames(normals, tangents)
    alpha = np.arctan(mu)
    ang = pyramid_angles(s)
    ca, sa = np.cos(alpha), np.sin(alpha)
    radial = np.cos(ang)[None, :, None] * t1[:, None, :] + np.sin(ang)[None, :, None] * t2[:, None, :]
    return ca * u[:, None, :] + sa * radial
