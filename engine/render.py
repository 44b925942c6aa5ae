"""A small software rasteriser for headless pictures: flat-shaded, z-buffered triangles.

Orthographic camera looking at the scene from azimuth -55 deg, elevation 22 deg
(gripper frame), a head light plus ambient term, back faces culled (closed,
outward-wound meshes). Pure numpy; the result is an (H, W, 3) uint8 array
(pixel rows top to bottom). Scanline spans per triangle row keep the work
proportional to the covered area.
"""
from __future__ import annotations

import math

import numpy as np

IMAGE_SIZE = (800, 600)  # width, height in pixels


def _camera(azimuth: float = -55.0, elevation: float = 22.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orthographic camera axes (right, up, toward viewer), unit (3,) each, gripper frame."""
    a, e = math.radians(azimuth), math.radians(elevation)
    toward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    right = np.cross(np.array([0.0, 0.0, 1.0]), toward)
    right /= np.linalg.norm(right)
    return right, np.cross(toward, right), toward


def render(meshes: list[tuple[np.ndarray, np.ndarray, tuple]], size=IMAGE_SIZE) -> np.ndarray:
    """Flat-shaded, z-buffered orthographic picture (H, W, 3) uint8 of closed meshes
    [(vertices (nv,3) mm, faces (nf,3) outward, rgb)]; back faces are culled."""
    width, height = size
    right, up, toward = _camera()
    tris, shade, colour = [], [], []
    for v, f, rgb in meshes:
        t = np.asarray(v, dtype=np.float64)[np.asarray(f)]
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        front = n @ toward > 1e-9
        light = np.clip(n[front] @ (toward + 0.6 * up) / np.linalg.norm(toward + 0.6 * up), 0.0, 1.0)
        tris.append(t[front])
        shade.append(0.35 + 0.65 * light)
        colour.append(np.tile(np.asarray(rgb, dtype=np.float64), (int(front.sum()), 1)))
    t, s, c = np.concatenate(tris), np.concatenate(shade), np.concatenate(colour)
    xy = np.stack([t @ right, t @ up], axis=-1)
    depth = -(t @ toward)  # smaller is nearer
    lo, hi = xy.reshape(-1, 2).min(axis=0), xy.reshape(-1, 2).max(axis=0)
    scale = 0.9 * min(width / max(hi[0] - lo[0], 1e-9), height / max(hi[1] - lo[1], 1e-9))
    px = (xy - (lo + hi) / 2) * scale + np.array([width / 2, height / 2])
    px[..., 1] = height - px[..., 1]
    image = np.full((height * width, 3), 255.0)
    zbuf = np.full(height * width, np.inf)
    _raster(px, depth, s[:, None] * c, width, height, image, zbuf)
    return image.reshape(height, width, 3).round().clip(0, 255).astype(np.uint8)


def _raster(px, depth, rgb, width, height, image, zbuf, budget: int = 2_000_000) -> None:
    """Fill triangles px (n,3,2) pixel coords with colours rgb (n,3) into image/zbuf (in place).

    Scanline spans: each triangle row's pixel-centre span comes from its edge crossings,
    so the work is the covered area, not the bounding boxes."""
    y0 = np.clip(np.ceil(px[..., 1].min(axis=1) - 0.5), 0, height).astype(np.int64)
    y1 = np.clip(np.floor(px[..., 1].max(axis=1) - 0.5), -1, height - 1).astype(np.int64)
    rows = np.maximum(y1 - y0 + 1, 0)
    total = np.cumsum(rows * np.maximum(np.ceil(np.ptp(px[..., 0], axis=1)), 1).astype(np.int64))
    start = 0
    while start < len(px):
        done = total[start - 1] if start else 0
        stop = min(max(start + 1, int(np.searchsorted(total, done + budget, side="right"))), len(px))
        _raster_chunk(px, depth, rgb, np.arange(start, stop), y0, rows, width, image, zbuf)
        start = stop


def _raster_chunk(px, depth, rgb, sel, y0, rows, width, image, zbuf) -> None:
    """Rasterise triangles sel (see _raster)."""
    tri = np.repeat(sel, rows[sel])
    if tri.size == 0:
        return
    yc = (y0[tri] + np.arange(tri.size) - np.repeat(np.cumsum(rows[sel]) - rows[sel], rows[sel])) + 0.5
    xl, xr = np.full(tri.size, np.inf), np.full(tri.size, -np.inf)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        a, b = px[tri, i], px[tri, j]
        crosses = ((a[:, 1] - yc) * (b[:, 1] - yc) <= 0) & (a[:, 1] != b[:, 1])
        x = a[:, 0] + (yc - a[:, 1]) * (b[:, 0] - a[:, 0]) / np.where(crosses, b[:, 1] - a[:, 1], 1.0)
        xl, xr = np.where(crosses, np.minimum(xl, x), xl), np.where(crosses, np.maximum(xr, x), xr)
    ok = np.isfinite(xl)
    xs = np.clip(np.ceil(xl[ok] - 0.5), 0, width).astype(np.int64)
    xe = np.clip(np.floor(xr[ok] - 0.5), -1, width - 1).astype(np.int64)
    n = np.maximum(xe - xs + 1, 0)
    tri, yc = np.repeat(tri[ok], n), np.repeat(yc[ok], n)
    gx = np.repeat(xs, n) + np.arange(tri.size) - np.repeat(np.cumsum(n) - n, n) + 0.5
    a, b, c = px[tri, 0], px[tri, 1], px[tri, 2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    area = np.where(area == 0, np.inf, area)
    l0 = ((b[:, 0] - gx) * (c[:, 1] - yc) - (b[:, 1] - yc) * (c[:, 0] - gx)) / area
    l1 = ((c[:, 0] - gx) * (a[:, 1] - yc) - (c[:, 1] - yc) * (a[:, 0] - gx)) / area
    z = l0 * depth[tri, 0] + l1 * depth[tri, 1] + (1.0 - l0 - l1) * depth[tri, 2]
    lin = yc.astype(np.int64) * width + gx.astype(np.int64)
    order = np.lexsort((z, lin))
    lin, z, tri = lin[order], z[order], tri[order]
    first = np.r_[True, lin[1:] != lin[:-1]]
    lin, z, tri = lin[first], z[first], tri[first]
    nearer = z < zbuf[lin]
    zbuf[lin[nearer]] = z[nearer]
    image[lin[nearer]] = rgb[tri[nearer]]
