"""Verification of a design on a part: rigid fit, surface projection, exact Q.

docs/design.md §7, "Verification": the design's contact
triangle (from its configuration's gamma1, gamma2, d) is placed on the part's
matched contacts by a least-squares rigid fit (Kabsch 1976, "A solution for the
best rotation to relate two sets of vectors"), each fingertip point is projected
to the closest point of the part's surface, and the Ferrari–Canny Q is
recomputed there with the real surface normals and the tangent rule.

Frames: design triangles live in a local frame (p1 at the origin, p2 on +x,
p3 in the xy half-plane y > 0); fitted points are in the part's frame (mm).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripdesign.engine.contacts import closest_surface
from gripdesign.engine.scales import scaled_quality


def design_triangle(features: np.ndarray) -> np.ndarray:
    """Fingertip triangles ``(m, 3, 3)`` mm in the local frame from ``features (m, 9)``.

    p1 = 0, p2 = (d, 0, 0), p3 = |p1p3| (cos gamma1, sin gamma1, 0) with
    |p1p3| = d sin(gamma2) / sin(gamma1 + gamma2) (law of sines).
    """
    f = np.asarray(features, dtype=np.float64)
    g1, g2, d = f[:, 0], f[:, 1], f[:, 2]
    l13 = d * np.sin(g2) / np.sin(g1 + g2)
    tri = np.zeros((len(f), 3, 3))
    tri[:, 1, 0] = d
    tri[:, 2, 0] = l13 * np.cos(g1)
    tri[:, 2, 1] = l13 * np.sin(g1)
    return tri


def rigid_fit(src: np.ndarray, dst: np.ndarray):
    """Least-squares rotation + translation taking ``src`` onto ``dst`` (both ``(m, k, 3)``).

    Kabsch with the reflection fix (det R = +1). Returns ``R (m, 3, 3)``,
    ``t (m, 3)`` with ``dst ~ src @ R^T + t``, and the RMS residual ``(m,)`` (mm).
    """
    cs, cd = src.mean(axis=1, keepdims=True), dst.mean(axis=1, keepdims=True)
    h = np.einsum("mki,mkj->mij", src - cs, dst - cd)
    u, _, vt = np.linalg.svd(h)
    sign = np.sign(np.linalg.det(np.einsum("mij,mjk->mik", u, vt)))
    sign = np.where(sign == 0.0, 1.0, sign)
    fix = np.tile(np.eye(3), (len(src), 1, 1))
    fix[:, 2, 2] = sign
    rot = np.einsum("mji,mjk,mlk->mil", vt, fix, u)  # R = V diag(1,1,s) U^T
    t = cd[:, 0] - np.einsum("mij,mj->mi", rot, cs[:, 0])
    moved = np.einsum("mij,mkj->mki", rot, src) + t[:, None, :]
    rms = np.sqrt(np.mean(np.sum((moved - dst) ** 2, axis=2), axis=1))
    return rot, t, rms


def place_fingertips(features: np.ndarray, contact_points: np.ndarray):
    """Design fingertips fitted onto matched contacts.

    ``features (m, 9)``; ``contact_points (m, 3, 3)`` mm, part frame, the matched
    labeling's contacts in finger order. Returns fingertip points ``(m, 3, 3)``
    (part frame, mm, not yet on the surface) and the fit's RMS ``(m,)`` mm.
    """
    tri = design_triangle(features)
    rot, t, rms = rigid_fit(tri, np.asarray(contact_points, dtype=np.float64))
    return np.einsum("mij,mkj->mki", rot, tri) + t[:, None, :], rms


@dataclass(frozen=True)
class Verification:
    """Verified grasps, ``m`` of them: points / normals / tangents ``(m, 3, 3)``
    (part frame; outward unit normals; t1 by the tangent rule), ``face_ids (m, 3)``,
    ``q (m,)`` recomputed Ferrari–Canny Q (0 when not force closure), ``rms (m,)`` mm."""

    points: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    face_ids: np.ndarray
    q: np.ndarray
    rms: np.ndarray


def verify(mesh, features: np.ndarray, contact_points: np.ndarray, mu: float, s: int) -> Verification:
    """Place, project and re-rate ``m`` designs on one part.

    ``mesh`` a :class:`gripdesign.engine.mesh.PartMesh` (``com``, ``rho`` and ``torque_scale``
    fix the wrenches, engine.scales); ``features (m, 9)``; ``contact_points (m, 3, 3)`` mm, the matched
    contacts in finger order; ``mu`` friction coefficient, ``s`` pyramid sides.
    """
    m = len(features)
    if m == 0:
        e3 = np.zeros((0, 3, 3))
        return Verification(e3, e3, e3, np.zeros((0, 3), np.int64), np.zeros(0), np.zeros(0))
    tips, rms = place_fingertips(features, contact_points)
    c = closest_surface(mesh, tips.reshape(-1, 3))
    pts, nrm, tan = (np.asarray(a, dtype=np.float64).reshape(m, 3, 3) for a in (c.points, c.normals, c.tangents))
    q = scaled_quality(pts, nrm, tan, mesh.com, mesh.rho, mu, s, mesh.torque_scale)
    return Verification(pts, nrm, tan, np.asarray(c.face_ids).reshape(m, 3), np.asarray(q, dtype=np.float64), rms)
