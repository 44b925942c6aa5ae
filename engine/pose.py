"""Gripper pose relative to a design's contact triangle, and the jaw-to-contact assignment.

A design gives, for each of its m parts, three verified fingertip points and
their outward unit normals in the part's own frame (finger k takes contact k,
docs/internals.md "DesignRecord"). This module places every part in one
gripper frame (docs/design.md §1, "Units and frames": origin at the mounting face
centre, +z from the gripper toward the part) so that

1. the m contact triangles coincide as well as rigid motions allow
   (generalised Procrustes: each part is moved by the least-squares rigid fit
   of its triangle onto the mean triangle; Kabsch, "A solution for the best
   rotation to relate two sets of vectors", Acta Cryst. A32, 1976);
2. each finger's closing direction d_k (a unit vector normal to the gripper
   axis) lies as deep as possible inside contact k's friction cone on every
   part: with u_Pk = -n_Pk the inward normal and alpha = atan(mu) the cone's
   half-angle, the pose maximises the worst margin
   ``min_P,k  alpha - angle(d_k, u_Pk)`` (docs/design.md §8, "The gripper model").

For a centric gripper the three closing directions are the jaws' radial
directions, 120 deg apart, so the unknowns are the gripper axis (2 DOF), its
spin about the axis (1 DOF) and which jaw takes which contact (6
permutations). For a palm with free directions each finger's direction is
chosen on its own in the plane normal to the axis (each finger has its own
slide), and the axis passes through the centroid of the mean fingertip
triangle. The search is a deterministic grid followed by a Nelder-Mead polish
of the best seeds (for free directions over the axis alone, each finger's
azimuth being exact for each axis: the maximum of a lower envelope of
sinusoids, _envelope_max). ``grasp_candidates`` lists, besides that optimum, the other
grid axes that keep every direction inside its cone, so that the exporter can
pick the approach direction where the open fingers clear every part.

``seat_parts`` then closes the fingers onto each part: one common jaw travel per
part for a centric gripper, one stroke per finger and part for independent
fingers (the stroke takes up the normal gap between the parts' contacts).

Arrays are float64, mm and rad. "triangle frame": the common frame of the
aligned triangles (mean triangle centroid at the origin, its plane normal +z,
its first edge along +x).
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from gripdesign.engine import _polish
from gripdesign.engine.neldermead import nelder_mead

PERMUTATIONS = np.array(list(itertools.permutations(range(3))), dtype=np.int64)  # (6,3)
_TILTS = np.radians(np.arange(0.0, 45.1, 5.0))  # axis tilt from the triangle normal, rad
_AZIMUTHS = np.radians(np.arange(0.0, 360.0, 15.0))
_SPINS = np.radians(np.arange(0.0, 360.0, 1.0))
_COS, _SIN = np.cos(_SPINS), np.sin(_SPINS)
TILT_COST = 0.1  # rad of closing margin a candidate axis gives up per rad of tilt (candidate ranking)
COMPILED_POLISH = True  # the polish in C (engine/_polish.c) for up to _polish.MAXM parts; False: nelder_mead here


@dataclass(frozen=True)
class GripperPose:
    """Where the gripper holds every part of a design.

    transforms: (m,4,4) part frame mm -> gripper frame mm (column vectors, row-major).
    points, normals: (m,3,3) contact k of part P in the gripper frame (mm; outward unit).
    nominal, nominal_normals: (3,3) the fingertips: mean posed contact per finger and the
        unit mean outward normal (gripper frame).
    directions: (3,3) unit closing direction of finger k (gripper frame, z = 0).
    jaw_of_finger: (3,) i8 the jaw (0..2, counter-clockwise from the template's phase)
        that carries finger k; for free directions finger k is "jaw" k.
    angles: (m,3) rad, angle between d_k and part P's inward normal at contact k.
    alpha: atan(mu), rad. margin: alpha - angles.max(), rad (> 0: inside every cone).
    fit_rms: (m,) mm, rms distance of part P's posed contacts to the nominal fingertips.
    side: +1 or -1, the side of the mean triangle the gripper approaches from.
    tilt, azimuth: rad, the gripper axis' tilt from side * (the mean triangle's normal)
        and its azimuth in the triangle frame.
    """

    transforms: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    nominal: np.ndarray
    nominal_normals: np.ndarray
    directions: np.ndarray
    jaw_of_finger: np.ndarray
    angles: np.ndarray
    alpha: float
    margin: float
    fit_rms: np.ndarray
    side: int
    tilt: float = 0.0
    azimuth: float = 0.0


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Proper rigid (R (3,3), t (3,)) minimising sum |R src_i + t - dst_i|^2 (Kabsch 1976).

    src, dst: (n,3) corresponding points, n >= 3.
    """
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    sign = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rot = vt.T @ np.diag([1.0, 1.0, sign]) @ u.T
    return rot, cd - rot @ cs


def triangle_frame(points: np.ndarray) -> np.ndarray:
    """Triangle (3,3) re-expressed in its own frame: centroid 0, p1->p2 along +x, normal +z."""
    c = points.mean(axis=0)
    x = points[1] - points[0]
    x = x / np.linalg.norm(x)
    z = np.cross(points[1] - points[0], points[2] - points[0])
    z = z / np.linalg.norm(z)
    frame = np.stack([x, np.cross(z, x), z])
    return (points - c) @ frame.T


def align_triangles(points: np.ndarray, iterations: int = 50) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Generalised Procrustes alignment of m triangles (Gower 1975).

    points: (m,3,3) contacts per part, part frames, mm. Returns (rot (m,3,3), trans (m,3),
    mean (3,3)): rot[P] @ p + trans[P] maps part P's frame to the triangle frame, and
    mean is the mean aligned triangle (its own triangle frame).
    """
    ref = triangle_frame(points[0])
    for _ in range(iterations):
        fits = [kabsch(p, ref) for p in points]
        aligned = np.stack([p @ r.T + t for p, (r, t) in zip(points, fits)])
        new = triangle_frame(aligned.mean(axis=0))
        done = np.abs(new - ref).max() < 1e-12
        ref = new
        if done:
            break
    fits = [kabsch(p, ref) for p in points]
    return np.stack([r for r, _ in fits]), np.stack([t for _, t in fits]), ref


def _axis_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal (a, b) normal to the unit axes (n,3), a from the projected +x (axes
    within 60 deg of +-z, so +x is never parallel)."""
    x = np.array([1.0, 0.0, 0.0])
    a = x - (axis @ x)[:, None] * axis
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    return a, np.cross(axis, a)


def _axes(side: int, tilt: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """Unit gripper axes (n,3) in the triangle frame: tilt rad from side * z, azimuth rad."""
    return np.stack([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth),
                     side * np.cos(tilt)], axis=-1)


def _components(inward: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ua, ub), each (E,m,3): the inward normals (m,3,3) projected on the plane normal to
    each axis (E,3), as components along that axis' _axis_basis (a, b). A closing direction
    of azimuth theta in that plane, d = cos(theta) a + sin(theta) b, makes the angle
    arccos(ua cos(theta) + ub sin(theta)) with the normal."""
    a, b = _axis_basis(axes)
    return np.einsum("pkc,ec->epk", inward, a), np.einsum("pkc,ec->epk", inward, b)


def _min_over_parts(ua: np.ndarray, ub: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(E,3,J,S): min over parts of cos(angle) between contact k's inward normal and the
    closing direction of azimuth spin_s + offsets_j (ua, ub (E,m,3); offsets (J,) rad)."""
    co, so = np.cos(offsets), np.sin(offsets)
    out = None
    for p in range(ua.shape[1]):  # one part at a time: memory (E,3,J,S), not (E,m,3,J,S)
        x, y = ua[:, p, :, None], ub[:, p, :, None]
        # cos(s + o) and sin(s + o) expanded: (x co + y so) cos s + (y co - x so) sin s
        c = (x * co + y * so)[..., None] * _COS + (y * co - x * so)[..., None] * _SIN
        out = c if out is None else np.minimum(out, c)
    return out


def _grid_centric(ua, ub, phase):
    """Best (worst angle (E,), spin index (E,), permutation index (E,)) per axis on the grid.

    ua, ub: (E,m,3) (_components). Jaw j closes along azimuth spin + phase + 2 pi j/3 + pi;
    contact k rides on jaw perm[k]. The worst angle of a spin is the arccos of the least
    cosine over parts and contacts (arccos is decreasing, so the best spin has the largest)."""
    cos = _min_over_parts(ua, ub, phase + 2.0 * np.pi * np.arange(3) / 3.0 + np.pi)  # (E,3k,3j,S)
    rows = np.arange(ua.shape[0])
    best = np.full(ua.shape[0], np.inf)
    best_spin = np.zeros(ua.shape[0], dtype=np.int64)
    best_perm = np.zeros(ua.shape[0], dtype=np.int64)
    for i, perm in enumerate(PERMUTATIONS):
        least = np.minimum(np.minimum(cos[:, 0, perm[0]], cos[:, 1, perm[1]]), cos[:, 2, perm[2]])  # (E,S)
        spin = np.argmax(least, axis=1)
        value = np.arccos(np.clip(least[rows, spin], -1.0, 1.0))
        better = value < best - 1e-12
        best = np.where(better, value, best)
        best_spin = np.where(better, spin, best_spin)
        best_perm = np.where(better, i, best_perm)
    return best, best_spin, best_perm


def _grid_free(ua, ub):
    """Best (worst angle (E,), closing azimuth index (E,3)) per axis, each finger on its own:
    the spin grid's argmax of the least cosine (_min_over_parts), each (axis, finger) first
    on a window of WINDOW spins about the exact envelope maximum (_grid_window), on the whole
    grid where the window cannot vouch for it."""
    best, idx = _grid_window(ua, ub)
    rows = np.flatnonzero(np.isnan(best).any(axis=1))
    if rows.size:
        cos = _min_over_parts(ua[rows], ub[rows], np.zeros(1))[:, :, 0, :]  # (r,3,S)
        idx[rows] = np.argmax(cos, axis=2)
        best[rows] = np.take_along_axis(cos, idx[rows][..., None], axis=2)[..., 0]
    return np.arccos(np.clip(best.min(axis=1), -1.0, 1.0)), idx


WINDOW = 3  # spins each side of the envelope maximum that _grid_window evaluates


def _grid_window(ua, ub) -> tuple:
    """(least cosine (E,3), spin index (E,3) i8) of the spin grid's argmax for each axis and
    finger, from the spins within WINDOW of the exact envelope maximum t* (_envelope_max);
    NaN where that window cannot vouch for the whole grid.

    Exact: where the lower envelope f(t) = min_P (ua_P cos t + ub_P sin t) is positive every
    sinusoid is, and there each is concave, so f is concave on the arc where it is positive:
    it rises up to t* and falls after it, and is <= 0 off that arc. When the window's best
    value is positive and above both its end values by more than the rounding of a cosine
    (1e-12), every spin outside the window is below it, so the grid's first argmax lies in the
    window; the values there are computed as _min_over_parts computes them (the same
    operations, so the same bits), and ties go to the lowest spin index as np.argmax does."""
    x, y = np.moveaxis(ua, 1, -1), np.moveaxis(ub, 1, -1)  # (E,3,m)
    _, t_star = _envelope_max(x, y)
    step = float(_SPINS[1] - _SPINS[0])
    win = (np.rint(t_star / step).astype(np.int64)[..., None] + np.arange(-WINDOW, WINDOW + 1)) % _SPINS.size
    co, so = np.cos(np.zeros(1)), np.sin(np.zeros(1))  # as _min_over_parts' offsets of 0
    cos = None
    for p in range(ua.shape[1]):
        u, v = ua[:, p, :, None], ub[:, p, :, None]
        c = (u * co + v * so) * _COS[win] + (v * co - u * so) * _SIN[win]  # (E,3,W)
        cos = c if cos is None else np.minimum(cos, c)
    top = cos.max(axis=2)
    idx = np.where(cos == top[..., None], win, _SPINS.size).min(axis=2)
    sure = (top > 1e-12) & (top - np.maximum(cos[..., 0], cos[..., -1]) > 1e-12)
    return np.where(sure, top, np.nan), idx


def _envelope_max(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Maximum over t of the lower envelope min_i (a_i cos t + b_i sin t) of n sinusoids,
    for each of the leading rows: a, b (..., n); returns (max (...,), argmax t (...,) rad).

    Exact: the envelope's maximum lies at a sinusoid's peak (atan2(b_i, a_i)) or where two
    of them cross ((a_i - a_j) cos t + (b_i - b_j) sin t = 0: two roots half a turn apart);
    every such t is evaluated and the first best wins."""
    i, j = np.triu_indices(a.shape[-1], 1)
    roots = np.arctan2(-(a[..., i] - a[..., j]), b[..., i] - b[..., j])
    cand = np.concatenate([np.arctan2(b, a), roots, roots + np.pi], axis=-1)  # (..., C)
    value = (a[..., None, :] * np.cos(cand)[..., None] + b[..., None, :] * np.sin(cand)[..., None]).min(axis=-1)
    best = np.argmax(value, axis=-1)
    return np.take_along_axis(value, best[..., None], -1)[..., 0], np.take_along_axis(cand, best[..., None], -1)[..., 0]


def _axis_frame(y, side: int) -> tuple[tuple, tuple]:
    """(a, b) of _axis_basis for the axis y = (tilt, azimuth) on one side, as float triples:
    with e = (sin t cos az, sin t sin az, side cos t), a = unit(x - e_x e) (its norm is
    sqrt(1 - e_x^2)) and b = e x a."""
    st, ct = math.sin(y[0]), math.cos(y[0])
    ex, ey, ez = st * math.cos(y[1]), st * math.sin(y[1]), side * ct
    norm = math.sqrt(max(1.0 - ex * ex, 1e-300))
    ax, ay, az = (1.0 - ex * ex) / norm, -ex * ey / norm, -ex * ez / norm
    return (ax, ay, az), (ey * az - ez * ay, ez * ax - ex * az, ex * ay - ey * ax)


def _free_worst(y, side: int, inward: np.ndarray, per_finger, value_only: bool = False) -> tuple[float, np.ndarray]:
    """(worst angle rad, th (3,)) for free closing directions about the axis y = (tilt,
    azimuth): each finger's azimuth th_k maximises the least cosine ua cos t + ub sin t to its
    contacts' inward normals (_components), exactly (_envelope_max; in plain floats for a few
    parts, where Nelder-Mead's thousands of calls are dominated by numpy's overhead).
    per_finger: [[(ux, uy, uz) per part] per finger] of inward (m,3,3). value_only (the
    polish, which reads the angle alone): a finger stops as soon as its best reaches the least
    cosine of the fingers before it (it cannot lower it), so th is then not every finger's
    best, and the angle is the same."""
    (ax, ay, az), (bx, by, bz) = _axis_frame(y, side)
    if inward.shape[0] > 4:
        a, b = np.array([ax, ay, az]), np.array([bx, by, bz])
        value, theta = _envelope_max((inward @ a).T, (inward @ b).T)
        return math.acos(max(-1.0, min(1.0, float(value.min())))), theta
    least, thetas = 1.0, []
    for us in per_finger:
        comps = [(ux * ax + uy * ay + uz * az, ux * bx + uy * by + uz * bz) for ux, uy, uz in us]
        best_v, best_t = _finger_best(comps, least if value_only else math.inf)
        thetas.append(best_t)
        least = min(least, best_v)
    return math.acos(max(-1.0, min(1.0, least))), np.array(thetas)


def _finger_best(comps: list, stop: float) -> tuple[float, float]:
    """(max over t of min_i (p_i cos t + q_i sin t), the first t reaching it) for comps [(p_i,
    q_i)], from the candidates of _envelope_max in its order; it returns as soon as the best
    reaches `stop` (math.inf: never)."""
    cands = [math.atan2(q, p) for p, q in comps]
    for i in range(len(comps)):
        for j in range(i + 1, len(comps)):
            r = math.atan2(-(comps[i][0] - comps[j][0]), comps[i][1] - comps[j][1])
            cands += [r, r + math.pi]
    best_v, best_t = -2.0, 0.0
    for t in cands:
        c, s = math.cos(t), math.sin(t)
        v = 2.0
        for p, q in comps:
            w = p * c + q * s
            if w < v:
                v = w
                if v <= best_v:  # this candidate cannot win
                    break
        if v > best_v:
            best_v, best_t = v, t
            if best_v >= stop:
                break
    return best_v, best_t


def _objective(x, side: int, inward, offsets) -> float:
    """Worst angle rad of 120-deg jaws for x = (tilt, azimuth, spin); inward: per finger k the
    inward normals of its contacts, [[(ux, uy, uz) per part] per finger]; offsets: (3,) the
    jaws' azimuth offsets from the spin (phase + 2 pi perm_k / 3 + pi). The quantities of
    _components for one axis in plain floats (Nelder-Mead calls it thousands of times on a
    few vectors); finger k closes along d_k = cos(spin + offsets_k) a + sin(...) b."""
    (ax, ay, az), (bx, by, bz) = _axis_frame(x, side)
    least = 1.0
    for k in range(3):
        theta = x[2] + offsets[k]
        c, s = math.cos(theta), math.sin(theta)
        dx, dy, dz = c * ax + s * bx, c * ay + s * by, c * az + s * bz
        for ux, uy, uz in inward[k]:
            least = min(least, ux * dx + uy * dy + uz * dz)
    return math.acos(max(-1.0, min(1.0, least)))


def _grid_axes(side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tilt (E,), azimuth (E,), axes (E,3)) of the search grid on one side."""
    tilt = np.concatenate([[0.0], np.repeat(_TILTS[1:], _AZIMUTHS.size)])
    azim = np.concatenate([[0.0], np.tile(_AZIMUTHS, _TILTS.size - 1)])
    return tilt, azim, _axes(side, tilt, azim)


def _free_side_grid(side: int, inward: np.ndarray) -> tuple:
    """(tilt, azimuth, ua, ub, worst angle, azimuth index) of the free-direction grid on one
    side (_grid_axes, _components, _grid_free), shared by _solve_side and _free_grid."""
    tilt, azim, axes = _grid_axes(side)
    ua, ub = _components(inward, axes)
    return (tilt, azim, ua, ub, *_grid_free(ua, ub))


def _solve_side(side: int, inward: np.ndarray, phase: float, free: bool, seeds: int = 3, grid: tuple | None = None):
    """Maximise the worst margin on one side: returns (worst angle, x, perm). grid: the
    side's _free_side_grid (free directions; computed when None)."""
    if free:
        tilt, azim, ua, ub, value, idx = grid if grid is not None else _free_side_grid(side, inward)
        starts = [(np.r_[tilt[e], azim[e], _SPINS[idx[e]]], None) for e in np.argsort(value, kind="stable")[:seeds]]
    else:
        tilt, azim, axes = _grid_axes(side)
        value, spin, perm = _grid_centric(*_components(inward, axes), phase)
        starts = [(np.r_[tilt[e], azim[e], _SPINS[spin[e]]], PERMUTATIONS[perm[e]])
                  for e in np.argsort(value, kind="stable")[:seeds]]
    best = None
    per_finger = [[tuple(map(float, u)) for u in inward[:, k]] for k in range(3)]
    for x0, p in starts:
        if free:  # the axis alone: the fingers' azimuths are exact for each axis
            res = _polish_of(x0[:2], side, per_finger, None)
            if res is None:
                res = nelder_mead(lambda y: _free_worst(y, side, inward, per_finger, True)[0], x0[:2])
            (f0, in0), (f, inner) = _free_worst(x0[:2], side, inward, per_finger), \
                _free_worst(res, side, inward, per_finger)
            x, f = (np.r_[res, inner], f) if f <= f0 else (np.r_[x0[:2], in0], f0)
        else:
            offsets = [phase + 2.0 * math.pi * int(j) / 3.0 + math.pi for j in p]
            res = _polish_of(x0, side, per_finger, offsets)
            if res is None:
                res = nelder_mead(lambda y: _objective(y, side, per_finger, offsets), x0)
            f0, f = _objective(x0, side, per_finger, offsets), _objective(res, side, per_finger, offsets)
            x, f = (res, f) if f <= f0 else (x0, f0)
        if best is None or f < best[0] - 1e-12:
            best = (f, x, p)
    return best


def _polish_of(x0: np.ndarray, side: int, per_finger: list, offsets: list | None):
    """The compiled polish's minimiser (engine/_polish.c: nelder_mead on _free_worst's value
    only, or on _objective with the jaw offsets, the same bits), or None where the Python one
    runs (more than _polish.MAXM parts, or COMPILED_POLISH off)."""
    m = len(per_finger[0])
    if not COMPILED_POLISH or m > _polish.MAXM:
        return None
    flat = [c for us in per_finger for u in us for c in u]
    x = _polish.free(x0, side, flat, m) if offsets is None else _polish.centric(x0, side, flat, m, offsets)
    return np.array(x)


def _rotation(side: int, x: np.ndarray, free: bool) -> np.ndarray:
    """Rotation (3,3) triangle frame -> gripper frame: rows are the gripper x, y, z axes.

    The gripper x axis is the spin x[2] from _axis_basis' a (centric); spin 0 for free."""
    axis = _axes(side, np.array([x[0]]), np.array([x[1]]))
    a, b = _axis_basis(axis)
    spin = 0.0 if free else x[2]
    g1 = np.cos(spin) * a[0] + np.sin(spin) * b[0]
    return np.stack([g1, np.cross(axis[0], g1), axis[0]])


def _depth(side_axis: np.ndarray, aligned_pts: np.ndarray, aligned_verts: list) -> float:
    """How far (mm) the parts reach from their contacts toward the gripper along the axis."""
    return max(float((p @ side_axis).mean() - (v @ side_axis).min()) for p, v in zip(aligned_pts, aligned_verts))


def _centre(points: np.ndarray, azimuths: np.ndarray) -> np.ndarray:
    """In-plane gripper axis position (2,) minimising the fingertips' tangential offsets
    from their jaws' radial lines: least squares of (q_k - c) . t_k = 0, t_k = (-sin, cos)."""
    t = np.stack([-np.sin(azimuths), np.cos(azimuths)], axis=1)
    rhs = np.einsum("kc,kc->k", points[:, :2], t)
    return np.linalg.lstsq(t, rhs, rcond=None)[0]


def _prepare(points: np.ndarray, normals: np.ndarray, vertices: list[np.ndarray]):
    """Procrustes-aligned (rot, trans, triangle-frame points, inward normals, vertices)."""
    rot, trans, _ = align_triangles(points)
    tri_pts = np.einsum("pij,pkj->pki", rot, points) + trans[:, None, :]
    inward = -np.einsum("pij,pkj->pki", rot, normals)
    tri_verts = [v @ r.T + t for v, r, t in zip(vertices, rot, trans)]
    return rot, trans, tri_pts, inward, tri_verts


def grasp_pose(points: np.ndarray, normals: np.ndarray, vertices: list[np.ndarray], mu: float,
               jaw_phase: float, free_directions: bool, min_part_z: float, min_contact_z: float) -> GripperPose:
    """The gripper pose and jaw assignment for one design (module docstring).

    points, normals: (m,3,3) per part the fingertip contacts and outward unit normals, part
    frames (mm). vertices: m arrays (nv,3) of each part's mesh vertices, part frame (mm).
    mu: friction coefficient; jaw_phase: azimuth rad of jaw 0's opening direction from the
    gripper +x; free_directions: each finger's direction chosen on its own (palm).
    min_part_z, min_contact_z: lowest gripper-frame z (mm) any part vertex / contact may take.
    Side: both approach sides are solved; the one where the parts reach less toward the
    gripper wins unless its margin is poorer than min(best margin, alpha/4).
    """
    return grasp_candidates(points, normals, vertices, mu, jaw_phase, free_directions, min_part_z,
                            min_contact_z, grid=False)[0]


def grasp_candidates(points: np.ndarray, normals: np.ndarray, vertices: list[np.ndarray], mu: float,
                     jaw_phase: float, free_directions: bool, min_part_z: float, min_contact_z: float,
                     grid: bool = True) -> list[GripperPose]:
    """Candidate gripper poses for one design (arguments as grasp_pose), best first:
    ``pose_search(...).poses(min_part_z, min_contact_z)``."""
    search = pose_search(points, normals, vertices, mu, jaw_phase, free_directions, grid=grid)
    return search.poses(min_part_z, min_contact_z)


@dataclass(frozen=True)
class PoseSearch:
    """The part of a design's pose search that no template size changes (pose_search).

    rot, trans: (m,3,3), (m,3) each part frame -> the triangle frame; normals: (m,3,3) the
    outward normals, part frames; tri_pts: (m,3,3) the aligned contacts; tri_verts: the
    aligned mesh vertices; rows: ((side, x, perm, margin rad), ...) the candidates, best
    first (x as _objective's, perm the jaw permutation or None for free directions).
    """

    rot: np.ndarray
    trans: np.ndarray
    normals: np.ndarray
    tri_pts: np.ndarray
    tri_verts: list
    alpha: float
    phase: float
    free: bool
    rows: tuple

    @property
    def best_margin(self) -> float:
        """rad: the largest closing margin of any candidate (< 0: no pose closes in every cone)."""
        return max(r[3] for r in self.rows)

    def poses(self, min_part_z: float, min_contact_z: float, limit: int | None = None) -> list[GripperPose]:
        """The candidate GripperPoses (at most limit), placed so that no part vertex lies below
        min_part_z and no contact below min_contact_z (gripper frame, mm)."""
        return [self.pose(i, min_part_z, min_contact_z) for i in range(len(self.rows[:limit]))]

    def pose(self, i: int, min_part_z: float, min_contact_z: float) -> GripperPose:
        """The i-th candidate of poses(...) alone (a caller that stops at the first pose that
        passes assembles no other)."""
        side, x, perm, _ = self.rows[i]
        return _assemble(side, x, perm, self.rot, self.trans, self.normals, self.tri_pts, self.tri_verts, self.alpha,
                         self.phase, self.free, min_part_z, min_contact_z)


def pose_search(points: np.ndarray, normals: np.ndarray, vertices: list[np.ndarray], mu: float,
                jaw_phase: float, free_directions: bool, grid: bool = True) -> PoseSearch:
    """The candidate poses of one design (arguments as grasp_pose), best first.

    Without grid (and always for 120-deg jaws): the polished optimum of each approach side,
    the one grasp_pose picks first. With grid and free directions: those two and every
    axis of the search grid whose closing directions fit inside every friction cone (each
    finger's direction polished for that axis), ranked by margin - TILT_COST * tilt (a
    designer takes an axis near the contact triangle's normal, giving shorter, simpler
    fingers, unless tilting buys real margin); ties keep the order above. The exporter
    tries them in turn until the finger checks pass (the approach direction is where the
    open fingers clear every part). Margins are computed in the triangle frame (angles are
    rotation invariant), so only the poses tried are ever assembled.
    """
    alpha = math.atan(mu)
    rot, trans, tri_pts, inward, tri_verts = _prepare(points, normals, vertices)
    sols = {}
    grids = {side: _free_side_grid(side, inward) for side in (1, -1)} if free_directions else {}
    for side in (1, -1):
        f, x, perm = _solve_side(side, inward, jaw_phase, free_directions, grid=grids.get(side))
        axis = _axes(side, np.array([x[0]]), np.array([x[1]]))[0]
        sols[side] = (alpha - f, _depth(axis, tri_pts, tri_verts), x, perm)
    best_margin = max(s[0] for s in sols.values())
    good = [s for s in (1, -1) if sols[s][0] >= min(best_margin, alpha / 4.0) - 1e-12]
    first = min(good, key=lambda s: (sols[s][1], -sols[s][0]))
    rows = [(s, sols[s][2], sols[s][3], sols[s][0]) for s in (first, -first)]
    if grid and free_directions:
        rows += _free_grid(inward, alpha, grids)
        rows = _rank(rows)
    return PoseSearch(rot=rot, trans=trans, normals=normals, tri_pts=tri_pts, tri_verts=tri_verts, alpha=alpha,
                      phase=jaw_phase, free=free_directions, rows=tuple(rows))


def _rank(rows: list) -> list:
    """The candidate rows [(side, x, perm, margin rad)] by descending margin - TILT_COST * tilt
    (x[0]), rounded to 1e-9 (numpy's rounding), ties in the given order (a stable sort)."""
    margin = np.array([r[3] for r in rows], dtype=np.float64)
    tilt = np.array([r[1][0] for r in rows], dtype=np.float64)
    order = np.argsort(-np.round(margin - TILT_COST * tilt, 9), kind="stable")
    return [rows[i] for i in order.tolist()]


def _free_grid(inward: np.ndarray, alpha: float, grids: dict) -> list[tuple]:
    """[(side, x = (tilt, azimuth, th1, th2, th3), None, margin)] of the grid axes whose best
    per-finger directions keep every closing direction inside its friction cone, in
    descending margin (ties: smaller tilt, then grid order), each finger's direction
    polished for its axis (_best_directions); grids: {side: _free_side_grid}."""
    rows = []
    for side in (1, -1):
        tilt, azim, ua, ub, value, idx = grids[side]
        keep = np.flatnonzero(value < alpha)
        if keep.size == 0:
            continue
        theta = _best_directions(ua[keep], ub[keep], _SPINS[idx[keep]])  # (n,3)
        cos = ua[keep] * np.cos(theta)[:, None, :] + ub[keep] * np.sin(theta)[:, None, :]
        worst = np.arccos(np.clip(cos.min(axis=(1, 2)), -1.0, 1.0))
        xs = np.column_stack([tilt[keep], azim[keep], theta])  # (n,5) each row one candidate's x
        rows += [(alpha - w, t, side, x) for w, t, x in zip(worst.tolist(), tilt[keep], xs)]
    rows.sort(key=lambda r: (-round(r[0], 9), r[1]))
    return [(side, x, None, margin) for margin, _, side, x in rows]


def _best_directions(ua: np.ndarray, ub: np.ndarray, start: np.ndarray, chunk: int = 1 << 22) -> np.ndarray:
    """(n,3) closing azimuth rad of each finger maximising f(t) = min_P (ua_P cos t + ub_P sin t)
    (the cosine of its worst angle to its contacts' inward normals) over the window of +-2
    grid steps around start (n,3); ua, ub: (n,m,3).

    Exact: f is the lower envelope of m sinusoids, so its maximum on the window lies at a
    sinusoid's peak (atan2(ub_P, ua_P)), where two of them cross ((ua_i - ua_j) cos t +
    (ub_i - ub_j) sin t = 0, two roots half a turn apart) or at an end of the window; every
    such point is evaluated, and start wins ties (then the earliest candidate)."""
    step = float(_SPINS[1] - _SPINS[0])
    x, y = np.moveaxis(ua, 1, -1), np.moveaxis(ub, 1, -1)  # (n,3,m)
    i, j = np.triu_indices(x.shape[-1], 1)
    roots = np.arctan2(-(x[..., i] - x[..., j]), y[..., i] - y[..., j])
    free = np.concatenate([np.arctan2(y, x), roots, roots + np.pi], axis=-1)  # (n,3,C)
    lo = start - 2.0 * step
    wrapped = lo[..., None] + np.mod(free - lo[..., None], 2.0 * np.pi)
    cand = np.concatenate([start[..., None], lo[..., None], (start + 2.0 * step)[..., None], wrapped], axis=-1)
    inside = np.ones(cand.shape, dtype=bool)
    inside[..., 3:] = wrapped <= lo[..., None] + 4.0 * step
    rows = max(1, chunk // max(1, cand.shape[-1] * x.shape[-1] * 3))
    value = np.empty(cand.shape)
    for r in range(0, cand.shape[0], rows):  # bounded memory for many parts
        c, xs, ys = cand[r:r + rows], x[r:r + rows], y[r:r + rows]
        value[r:r + rows] = (xs[..., None, :] * np.cos(c)[..., None] + ys[..., None, :] * np.sin(c)[..., None]).min(-1)
    value = np.where(inside, value, -np.inf)
    best = np.argmax(value, axis=-1)
    return np.take_along_axis(cand, best[..., None], axis=-1)[..., 0]


def _assemble(side, x, perm, rot, trans, normals, tri_pts, tri_verts, alpha, phase, free, min_part_z, min_contact_z):
    """Build the GripperPose for the chosen side and parameters (see pose_search).

    Centric: the gripper axis passes where the jaws' radial lines best meet the fingertips
    (_centre). Free directions (a palm, each finger on its own slide): the axis passes
    through the centroid of the mean fingertip triangle (the fingers' closing lines need
    not meet)."""
    rg = _rotation(side, x, free)
    g_pts = tri_pts @ rg.T
    if free:
        axis = rg[2]
        a, b = _axis_basis(axis[None, :])
        close = np.cos(x[2:5])[:, None] * a + np.sin(x[2:5])[:, None] * b  # triangle frame
        close_g = close @ rg.T
        opening = np.arctan2(-close_g[:, 1], -close_g[:, 0])
        jaws = np.arange(3, dtype=np.int64)
    else:
        jaws = np.asarray(perm, dtype=np.int64)
        opening = phase + 2.0 * np.pi * jaws / 3.0
    directions = -np.stack([np.cos(opening), np.sin(opening), np.zeros(3)], axis=1)
    centre = g_pts.mean(axis=(0, 1))[:2] if free else _centre(g_pts.mean(axis=0), opening)
    min_vz = min(float((v @ rg[2]).min()) for v in tri_verts)
    dz = max(min_part_z - min_vz, min_contact_z - float(g_pts[..., 2].min()))
    shift = np.array([-centre[0], -centre[1], dz])
    m = rot.shape[0]
    transforms = np.tile(np.eye(4), (m, 1, 1))
    transforms[:, :3, :3] = np.einsum("ij,pjk->pik", rg, rot)
    transforms[:, :3, 3] = trans @ rg.T + shift
    points = g_pts + shift
    outward = np.einsum("pij,pkj->pki", transforms[:, :3, :3], normals)
    inward = -outward
    angles = np.arccos(np.clip(np.einsum("pkc,kc->pk", inward, directions), -1.0, 1.0))
    nominal = points.mean(axis=0)
    mean_n = outward.mean(axis=0)
    return GripperPose(
        transforms=transforms, points=points, normals=outward, nominal=nominal,
        nominal_normals=mean_n / np.linalg.norm(mean_n, axis=1, keepdims=True),
        directions=directions, jaw_of_finger=jaws, angles=angles, alpha=alpha,
        margin=float(alpha - angles.max()),
        fit_rms=np.sqrt(((points - nominal) ** 2).sum(axis=2).mean(axis=1)), side=int(side),
        tilt=float(x[0]), azimuth=float(x[1]),
    )


def seat_parts(pose: GripperPose, centres: np.ndarray, normals: np.ndarray,
               synchronized: bool) -> tuple[GripperPose, np.ndarray, np.ndarray]:
    """Close the fingers onto every part: each part's closed pose and each finger's stroke.

    centres, normals: (3,3) nominal pad front-face centres c_k and the outward normals m_k
    they face (gripper frame, mm); d_k = pose.directions[k] the closing directions, r_k =
    -d_k. Part P's contact k sits o_Pk = (p_Pk - c_k) . m_k beyond pad k's face plane.

    Centric gripper (synchronized: one travel delta_P for all jaws): shifting the part by s
    in the gripper's xy plane and closing every jaw by delta along d_k gives
    o + s . m_k + delta (r_k . m_k); the 3x3 system o' = 0 is solved exactly (least squares
    if singular) and every finger's stroke is delta_P.

    Independent fingers (a palm, each finger on its own slide): the part stays where the
    pose put it and finger k closes by s_Pk along d_k until its pad's face plane reaches the
    contact: (p_Pk - c_k - s_Pk d_k) . m_k = 0, s_Pk = o_Pk / (d_k . m_k). The nominal pads
    are then moved to the least-closed part (c_k + min_P s_Pk d_k) so every stroke is >= 0.

    Returns (the pose with shifted transforms/points, strokes (m,3) mm past the nominal pad
    along d_k, the nominal pad centres (3,3)).
    """
    openings = -pose.directions
    offsets = np.einsum("pkc,kc->pk", pose.points - centres[None], normals)
    if not synchronized:
        dm = np.einsum("kc,kc->k", pose.directions, normals)
        strokes = offsets / dm[None, :]
        low = strokes.min(axis=0)
        return pose, strokes - low[None, :], centres + low[:, None] * pose.directions
    a = np.column_stack([normals[:, 0], normals[:, 1], np.einsum("kc,kc->k", openings, normals)])
    sol = np.stack([np.linalg.lstsq(a, -o, rcond=1e-9)[0] for o in offsets])
    shift = np.zeros((sol.shape[0], 3))
    shift[:, :2] = sol[:, :2]
    transforms = pose.transforms.copy()
    transforms[:, :3, 3] += shift
    points = pose.points + shift[:, None, :]
    strokes = np.repeat(sol[:, 2:3], 3, axis=1)
    return dataclasses.replace(pose, transforms=transforms, points=points), strokes, centres.copy()
