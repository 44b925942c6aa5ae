"""The gripper-axis search of engine.pose: a grid of axes and spins, the exact per-finger
envelope, and the Nelder-Mead polish.

For the m parts' inward contact normals u_Pk in the triangle frame (engine.pose._prepare),
an axis e (tilt from the triangle normal, azimuth, on one approach side) and its in-plane
basis (a, b) (axis_basis), a closing direction d = cos t a + sin t b makes with u_Pk the
angle acos(ua_Pk cos t + ub_Pk sin t), ua = u . a, ub = u . b (_components). The pose search
maximises the worst margin min_P,k alpha - angle(d_k, u_Pk) (engine.pose's docstring):

- 120-deg jaws: d_k at the spin plus the jaw's offset (120 deg apart, one of the six jaw
  permutations); the grid over axes (_grid_axes) and 360 spins (_grid_centric) seeds a
  Nelder-Mead polish over (tilt, azimuth, spin) (_objective).
- Free directions (a palm: one slide per finger): each finger's best azimuth for an axis is
  the maximum of the lower envelope of m sinusoids, found exactly (_envelope_max,
  _finger_best); the grid (_grid_free, windowed by _grid_window) seeds a polish over the
  axis alone (_free_worst), and free_grid lists every grid axis whose directions fit
  inside every cone, each finger's direction refined exactly (_best_directions).

The polish runs in C (engine/_polish.c) for up to POLISH_MAXM parts, bit for bit
engine.neldermead.nelder_mead on the same objectives, else in Python (COMPILED_POLISH off:
the tests' twin). Arrays float64, rad.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from gripdesign.engine._polish import MAXM as POLISH_MAXM, centric as polish_centric, free as polish_free
from gripdesign.engine.neldermead import nelder_mead
from gripdesign.engine.vectors import cross

PERMUTATIONS = np.array(list(itertools.permutations(range(3))), dtype=np.int64)  # (6,3)
_TILTS = np.radians(np.arange(0.0, 45.1, 5.0))  # axis tilt from the triangle normal, rad
_AZIMUTHS = np.radians(np.arange(0.0, 360.0, 15.0))
_SPINS = np.radians(np.arange(0.0, 360.0, 1.0))
_COS, _SIN = np.cos(_SPINS), np.sin(_SPINS)
COMPILED_POLISH = True  # the polish in C (engine/_polish.c) for up to POLISH_MAXM parts; False: nelder_mead here


def axis_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal (a, b) normal to the unit axes (n,3), a from the projected +x (axes
    within 60 deg of +-z, so +x is never parallel)."""
    x = np.array([1.0, 0.0, 0.0])
    a = x - (axis @ x)[:, None] * axis
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    return a, cross(axis, a)


def axis_vectors(side: int, tilt: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """Unit gripper axes (n,3) in the triangle frame: tilt rad from side * z, azimuth rad."""
    return np.stack([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth),
                     side * np.cos(tilt)], axis=-1)


def _components(inward: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ua, ub), each (E,m,3): the inward normals (m,3,3) projected on the plane normal to
    each axis (E,3), as components along that axis' axis_basis (a, b). A closing direction
    of azimuth theta in that plane, d = cos(theta) a + sin(theta) b, makes the angle
    arccos(ua cos(theta) + ub sin(theta)) with the normal."""
    a, b = axis_basis(axes)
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
    """(a, b) of axis_basis for the axis y = (tilt, azimuth) on one side, as float triples:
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
    return tilt, azim, axis_vectors(side, tilt, azim)


def free_side_grid(side: int, inward: np.ndarray) -> tuple:
    """(tilt, azimuth, ua, ub, worst angle, azimuth index) of the free-direction grid on one
    side (_grid_axes, _components, _grid_free), shared by solve_side and free_grid."""
    tilt, azim, axes = _grid_axes(side)
    ua, ub = _components(inward, axes)
    return (tilt, azim, ua, ub, *_grid_free(ua, ub))


def solve_side(side: int, inward: np.ndarray, phase: float, free: bool, seeds: int = 3, grid: tuple | None = None):
    """Maximise the worst margin on one side: returns (worst angle, x, perm). grid: the
    side's free_side_grid (free directions; computed when None)."""
    if free:
        tilt, azim, ua, ub, value, idx = grid if grid is not None else free_side_grid(side, inward)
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
    runs (more than POLISH_MAXM parts, or COMPILED_POLISH off)."""
    m = len(per_finger[0])
    if not COMPILED_POLISH or m > POLISH_MAXM:
        return None
    flat = [c for us in per_finger for u in us for c in u]
    x = polish_free(x0, side, flat, m) if offsets is None else polish_centric(x0, side, flat, m, offsets)
    return np.array(x)


def free_grid(inward: np.ndarray, alpha: float, grids: dict) -> list[tuple]:
    """[(side, x = (tilt, azimuth, th1, th2, th3), None, margin)] of the grid axes whose best
    per-finger directions keep every closing direction inside its friction cone, in
    descending margin (ties: smaller tilt, then grid order), each finger's direction
    polished for its axis (_best_directions); grids: {side: free_side_grid}."""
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
