"""Triangles clipped by half-spaces: how far a part's surface reaches inside a convex region.

The riser of a finger must clear every posed part inside its corridor, the slab
|y - tau| <= h, z <= z_top of the finger frame (engine.fingers). The largest x a closed
part reaches in that slab is reached on the part's surface: were the highest point of
part ∩ slab inside the part, the slab, which is unbounded in +x, would carry it further
in +x inside the part. So it is the largest x over the part's triangles clipped to the
slab, each clipped triangle a convex polygon whose largest x is at one of its vertices.
How deep a part reaches into the pad-thickness probe (a prism along a pad's normal) is the
same with the height along the normal for x, once the part is known to stay below the
probe's far end (halfspace_reach, probe_depth).

The clipping is Sutherland and Hodgman's (Comm. ACM 17(1), 1974), one half-space at a
time, on all triangles at once: polygons as (T, K, 3) float64 vertex arrays in cyclic
order with (T,) vertex counts. A vertex on the boundary counts as inside; an edge from
inside to outside is cut at t = f(a) / (f(a) - f(b)), f the signed excess over the bound,
so t lies in [0, 1] and no division by zero occurs; the cut point's own coordinate is set
to the bound exactly (rounding would leave it an ulp to either side, and a slab of zero
width would then lose it). Lengths mm.
"""
from __future__ import annotations

import math

import numpy as np

from gripdesign.engine._clip import halfspace_reach as _halfspace_reach, slab_reach as _slab_reach
from gripdesign.engine.vectors import disc_frame


def clip(poly: np.ndarray, count: np.ndarray, axis: int, sign: float, bound: float) -> tuple:
    """The polygons (T,K,3) with counts (T,) clipped to sign * p[axis] <= bound (sign +-1).
    Returns (polygons (T,K2,3), counts (T,)), cyclic order kept; a count of 0: empty."""
    t_n, k_n = poly.shape[:2]
    if t_n == 0 or k_n == 0:
        return poly, count
    idx = np.arange(k_n)[None, :]
    valid = idx < count[:, None]
    nxt = np.where(idx + 1 < count[:, None], idx + 1, 0)
    f = sign * poly[..., axis] - bound  # (T,K) > 0: outside
    rows = np.arange(t_n)[:, None]
    fb, b = f[rows, nxt], poly[rows, nxt]
    inside = f <= 0.0
    cut = valid & (inside != (fb <= 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(cut, f / np.where(cut, f - fb, 1.0), 0.0)
    inter = poly + t[..., None] * (b - poly)
    inter[..., axis] = np.where(cut, sign * bound, inter[..., axis])  # on the bound exactly, not an ulp off it
    slots = np.stack([poly, inter], axis=2).reshape(t_n, 2 * k_n, 3)  # v0, cut0, v1, cut1, ...
    keep = np.stack([inside & valid, cut], axis=2).reshape(t_n, 2 * k_n)
    order = np.argsort(~keep, axis=1, kind="stable")  # kept slots first, in cyclic order
    count = keep.sum(axis=1)
    width = int(count.max(initial=0))
    return slots[rows, order[:, :width]], count


def slab_reach(tris: np.ndarray, y_lo: float, y_hi: float, z_hi: float) -> float:
    """The largest x (mm) of the triangles (T,3,3) inside the slab y_lo <= y <= y_hi,
    z <= z_hi (boundary included), -inf when none meets it: for a closed mesh, the largest
    x the solid reaches in the slab (module docstring). Compiled (engine/_clip.c: the same
    IEEE operations triangle by triangle, bit for bit slab_reach_numpy)."""
    return _slab_reach(np.ascontiguousarray(tris, dtype=np.float64), float(y_lo), float(y_hi), float(z_hi))


def slab_reach_numpy(tris: np.ndarray, y_lo: float, y_hi: float, z_hi: float) -> float:
    """slab_reach in numpy, all triangles at once (the compiled one's twin, tests/test_clipping.py):
    a triangle with every vertex in the slab is its own clipped polygon; only those that
    cross a bound are clipped."""
    ys, zs = tris[..., 1], tris[..., 2]
    above, below, low = ys >= y_lo, ys <= y_hi, zs <= z_hi  # (T,3) per vertex
    inside = above & below & low
    whole = inside[:, 0] & inside[:, 1] & inside[:, 2]
    reach = float(tris[whole][..., 0].max(initial=-math.inf))
    near = ~whole & _any3(above) & _any3(below) & _any3(low)  # the others miss the slab
    poly = np.ascontiguousarray(tris[near])
    count = np.full(len(poly), 3, dtype=np.int64)
    for axis, sign, bound in ((1, 1.0, y_hi), (1, -1.0, -y_lo), (2, 1.0, z_hi)):
        poly, count = clip(poly, count, axis, sign, bound)
    if len(poly) and count.any():
        valid = np.arange(poly.shape[1])[None, :] < count[:, None]
        reach = max(reach, float(np.where(valid, poly[..., 0], -np.inf).max()))
    return reach


def _any3(mask: np.ndarray) -> np.ndarray:
    """(T,) mask.any(axis=1) of a (T,3) bool array (three columns: cheaper elementwise)."""
    return mask[:, 0] | mask[:, 1] | mask[:, 2]


def halfspace_reach(tris: np.ndarray, planes: np.ndarray, u: np.ndarray) -> float:
    """The largest u . x (mm) over the triangles (T,3,3) inside every half-space n . x <= d of
    planes (P,4) rows (n, d), P <= 64; -inf when none meets them all (engine/_clip.c: the
    same clipping, any plane)."""
    return _halfspace_reach(np.ascontiguousarray(tris, dtype=np.float64), np.ascontiguousarray(planes, dtype=np.float64),
                            tuple(map(float, u)))


def probe_depth(tris: np.ndarray, centre: np.ndarray, normal: np.ndarray, radius: float, length: float,
                segments: int) -> float:
    """mm: how far a closed part (its triangles (T,3,3)) reaches into the probe disc
    engine.fingers.pad_disc(centre, normal, radius, length) with `segments` chords: the
    largest height along the unit normal (3,) over the part inside that prism (its side
    faces between the polygon's vertices at angles 2 pi i / segments in
    engine.vectors.disc_frame(normal)), 0 when it does not reach in; what
    engine.collide.depth_into measures with a boolean. Valid when the part stays below
    `length`: the part's highest point in the probe is then on its surface (the module
    docstring's argument, with the height for x)."""
    centre, normal = np.asarray(centre, dtype=np.float64), np.asarray(normal, dtype=np.float64)
    frame = disc_frame(normal)
    step = 2.0 * np.pi / segments
    ang = np.arange(segments) * step + step / 2  # each side face's outward normal, between two vertices
    side = np.cos(ang)[:, None] * frame[:, 0] + np.sin(ang)[:, None] * frame[:, 1]  # (segments,3) unit
    normals = np.vstack([side, normal, -normal])
    offsets = normals @ centre + np.concatenate([np.full(segments, float(radius) * math.cos(step / 2)),
                                                 [float(length), 0.0]])
    top = halfspace_reach(tris, np.column_stack([normals, offsets]), normal)
    return max(0.0, top - float(centre @ normal))
