"""Exact Ferrari-Canny quality of 3-contact frictional grasps.

The grasp's 3s wrenches w_ik (engine.wrenches) span a convex hull in R^6; the grasp is in
force closure iff the origin lies strictly inside it, and Q is the distance from the origin to
the nearest facet hyperplane (Ferrari & Canny, "Planning optimal grasps", ICRA 1992, the L1 /
sum-of-forces metric); Q = 0 when not force closure; FC iff Q > 1e-9 (docs/design.md §5).

This module enumerates every triplet of a part and decides "Q > q_keep" exactly with the C
kernel (engine._qkernel): structured facet candidates, the facet test, necessary conditions for
force closure, pruning by the bound and remembered candidates. The rules and the proof that each
shortcut is exact are in docs/kernel.md; ``grasp_quality`` is the plain entry for given grasps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gripdesign.engine.executors import ThreadExecutor
from gripdesign.engine._qkernel import FC_EPS, HINTS, SCRATCH_INTS, _NHINT, _decide_block, _decide_many, _kept_many
from gripdesign.engine.cones import contact_frames, pyramid, pyramid_angles

__all__ = ["FC_EPS", "ContactData", "Enumeration", "block_size", "contact_data", "decide_range",
           "enumerate_blocks", "enumerate_fcgs", "grasp_quality", "kept_decisions", "triplet_blocks",
           "triplet_decisions", "triplet_quality"]
BLOCKS_AHEAD_PER_WORKER = 16  # blocks in flight per worker while the kept rows are written
_CHUNK = 1 << 20  # kept triplets per output buffer (16 MB); a block resumes in a new one when full


@dataclass(frozen=True)
class ContactData:
    """Per-contact arrays the kernel reads, all float64, rows = contacts.

    r: (n,3) (p - c) / rho, dimensionless; u, t1, t2: (n,3) inward axis and
    tangents; tips: (n,s,3) pyramid edges f_ik; eq, ee: (n,s,3) particular
    solution q = (f_k + f_k+1)/(1 + f_k.f_k+1) and direction e = f_k x f_k+1 of
    edge k; w1, w2: (n,s,3) orthonormal complement of tip k; qf, ef, ff, w1f,
    w2f: (n,s,s) tables X[e] . f_k of those vectors against every tip.
    """

    r: np.ndarray
    u: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    tips: np.ndarray
    eq: np.ndarray
    ee: np.ndarray
    w1: np.ndarray
    w2: np.ndarray
    qf: np.ndarray
    ef: np.ndarray
    ff: np.ndarray
    w1f: np.ndarray
    w2f: np.ndarray
    cos_a: float
    sin_a: float


def contact_data(points, normals, tangents, com, rho, mu, s) -> ContactData:
    """Precompute the kernel's per-contact arrays (see ContactData) from part-frame mm inputs."""
    points = np.asarray(points, dtype=np.float64)
    u, t1, t2 = contact_frames(normals, tangents)
    tips = pyramid(normals, tangents, mu, s)
    nxt = np.roll(tips, -1, axis=1)
    dot = np.einsum("nkj,nkj->nk", tips, nxt)[..., None]
    alpha = math.atan(mu)
    ang = pyramid_angles(s)
    c, sn = np.cos(ang)[None, :, None], np.sin(ang)[None, :, None]
    radial = c * t1[:, None, :] + sn * t2[:, None, :]
    w1 = -sn * t1[:, None, :] + c * t2[:, None, :]
    w2 = -math.sin(alpha) * u[:, None, :] + math.cos(alpha) * radial
    eq = (tips + nxt) / (1.0 + dot)
    ee = np.cross(tips, nxt)

    def table(x):
        return np.ascontiguousarray(np.einsum("nex,nkx->nek", x, tips))

    return ContactData(
        r=(points - np.asarray(com, dtype=np.float64)) / float(rho), u=u, t1=t1, t2=t2, tips=tips,
        eq=eq, ee=ee, w1=np.ascontiguousarray(w1), w2=np.ascontiguousarray(w2),
        qf=table(eq), ef=table(ee), ff=table(tips), w1f=table(w1), w2f=table(w2),
        cos_a=math.cos(alpha), sin_a=math.sin(alpha),
    )


def pack(cd: ContactData) -> tuple:
    """The kernel's arguments (ru, fv, ft, ck, cos_a, sin_a), engine._qkernel's data layout.

    ru (n,2,3) = (r, u); fv (n,5,s,3) = (tips, eq, ee, w1, w2); ft (n,5,s,s) = (qf, ef, ff,
    w1f, w2f); ck (n,s,8): edge e's (qf - 1, ef) at tip e+2 and vertex k's (ff - 1, w1f, w2f)
    at tips k-1, then k+1 (the facet test). All float64, C-contiguous.
    """
    s = cd.tips.shape[1]
    k = np.arange(s)
    e2, prev, nxt = (k + 2) % s, (k - 1) % s, (k + 1) % s
    ck = np.stack([cd.qf[:, k, e2] - 1.0, cd.ef[:, k, e2],
                   cd.ff[:, k, prev] - 1.0, cd.w1f[:, k, prev], cd.w2f[:, k, prev],
                   cd.ff[:, k, nxt] - 1.0, cd.w1f[:, k, nxt], cd.w2f[:, k, nxt]], axis=-1)
    ru = np.stack([cd.r, cd.u], axis=1)
    fv = np.stack([cd.tips, cd.eq, cd.ee, cd.w1, cd.w2], axis=1)
    ft = np.stack([cd.qf, cd.ef, cd.ff, cd.w1f, cd.w2f], axis=1)
    return (np.ascontiguousarray(ru), np.ascontiguousarray(fv), np.ascontiguousarray(ft),
            np.ascontiguousarray(ck), float(cd.cos_a), float(cd.sin_a))


def _block_scratch(s: int) -> tuple:
    """Scratch for the compiled loops (engine/_qlayout.h): s3 (16,3), ss (20,s) float64, tri
    (SCRATCH_INTS,) int64 (the triplet, then the remembered candidates: none yet)."""
    tri = np.zeros(SCRATCH_INTS, dtype=np.int64)
    tri[HINTS:HINTS + _NHINT] = -1
    return np.zeros((16, 3)), np.zeros((20, s)), tri


def _triplets(triplets) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(triplets).reshape(-1, 3), dtype=np.int64)


def triplet_quality(cd: "ContactData", triplets: np.ndarray) -> np.ndarray:
    """Exact Q (0 when not FC) of triplets (m, 3) of contact ids into ContactData cd: (m,) float64."""
    q, fc = triplet_decisions(cd, triplets, FC_EPS)  # q_keep = 1e-9: the full loop
    return np.where(fc, q, 0.0)


def triplet_decisions(cd: "ContactData", triplets: np.ndarray, q_keep: float) -> tuple[np.ndarray, np.ndarray]:
    """The enumeration's per-triplet decisions (value, is_fc) for triplets (m, 3), as with
    count_fc (every triplet decided): for tests and benchmarks."""
    tris = _triplets(triplets)
    vals, fcs = np.zeros(len(tris)), np.zeros(len(tris), dtype=np.bool_)
    _decide_many(tris, float(q_keep), *pack(cd), *_block_scratch(cd.tips.shape[1]), vals, fcs)
    return vals, fcs


def kept_decisions(cd: "ContactData", triplets: np.ndarray, q_keep: float) -> np.ndarray:
    """The default enumeration's per-triplet values (pruned scan, then the kept-only decision) for
    sorted triplets (m, 3) (i < j < k): (m,) float64, > max(q_keep, 1e-9) exactly for the kept
    grasps, and then the exact Q. For tests and benchmarks."""
    tris = _triplets(triplets)
    vals = np.zeros(len(tris))
    _kept_many(tris, float(q_keep), *pack(cd), *_block_scratch(cd.tips.shape[1]), vals)  # ValueError unless sorted
    return vals


def grasp_quality(points, normals, tangents, com, rho, mu, s) -> np.ndarray:
    """Exact Ferrari-Canny Q of grasps given by their three contacts.

    points, normals, tangents: (m, 3, 3) float64, part frame (mm; outward unit
    normals; unit t1 per the tangent rule); com: (3,) mm; rho: mm; mu, s as in
    docs/design.md §3. Returns (m,) float64: Q, or 0 where the grasp is not in force
    closure (Q <= 1e-9).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cd = contact_data(points, np.asarray(normals, dtype=np.float64).reshape(-1, 3),
                      np.asarray(tangents, dtype=np.float64).reshape(-1, 3), com, rho, mu, s)
    return triplet_quality(cd, np.arange(points.shape[0]).reshape(-1, 3))


@dataclass(frozen=True)
class Enumeration:
    """Result of deciding every triplet of a part's contacts.

    triplets: (k, 3) int32 contact ids i < j < k in lexicographic order;
    quality: (k,) float64 exact Q (> q_keep); n_triplets: C(n, 3); n_fc: number
    with Q > 1e-9 (among those inside the gripper limits), None when not counted.
    """

    triplets: np.ndarray
    quality: np.ndarray
    n_triplets: int
    n_fc: int | None


def triplet_blocks(n: int, target: int = 200_000) -> list[tuple[int, int]]:
    """Split first indices 0..n-1 into ranges of about ``target`` triplets each.

    Depends on n alone, so results never depend on the number of workers.
    """
    blocks, start, acc = [], 0, 0
    for i in range(n):
        acc += (n - i - 1) * (n - i - 2) // 2
        if acc >= target or i == n - 1:
            blocks.append((start, i + 1))
            start, acc = i + 1, 0
    return blocks


def block_size(n: int, block: tuple[int, int]) -> int:
    """Number of triplets i < j < k of range(n) whose first index i lies in block = [i0, i1)."""
    return sum((n - i - 1) * (n - i - 2) // 2 for i in range(block[0], block[1]))


def decide_range(shared: tuple, block: tuple[int, int]) -> Enumeration:
    """Decide every triplet whose first contact lies in block = [i0, i1) (lexicographic order).

    shared = (packed, span, q_keep, count_fc): pack(cd), (rho mm, max_span_mm, min_spacing_mm),
    the bound, and whether to count the force-closure triplets too (slower). A module-level
    function of picklable arguments, so that any executor (threads, processes, Ray tasks) runs
    it; its result depends on its arguments alone.
    Returns an Enumeration of the block (n_triplets = its triplet count).
    """
    packed, span, q_keep, count_fc = shared
    n, s = packed[0].shape[0], packed[1].shape[2]
    i0, i1 = block
    size = block_size(n, block)
    cap = max(n, min(size, _CHUNK))
    tri_parts, q_parts, n_fc, i, j = [], [], 0, i0, i0 + 1
    while i < i1:  # chunks end on pair boundaries: the decisions are the same in any chunking
        out_tri, out_q = np.empty((cap, 3), dtype=np.int32), np.empty(cap)
        kept, f, i, j = _decide_block(i, i1, j, *packed, span, float(q_keep), bool(count_fc), out_tri, out_q,
                                     *_block_scratch(s))
        tri_parts.append(out_tri[:kept].copy())
        q_parts.append(out_q[:kept].copy())
        n_fc += f
    tris = np.concatenate(tri_parts) if tri_parts else np.empty((0, 3), dtype=np.int32)
    qs = np.concatenate(q_parts) if q_parts else np.empty(0)
    return Enumeration(triplets=tris, quality=qs, n_triplets=size, n_fc=int(n_fc) if count_fc else None)


def enumerate_blocks(cd: "ContactData", q_keep: float, max_span_mm: float = 0.0, min_spacing_mm: float = 0.0,
                     rho: float = 1.0, workers: int | None = None, executor=None, count_fc: bool = False):
    """Decide all C(n,3) triplets block by block: yields one Enumeration per triplet_blocks(n) entry, in order.

    cd: ContactData of the part's n contacts; rho: the torque scale in mm (for the gripper
    limits, in mm; 0 = off); executor: an object with run(fn, shared, items, window) (see
    ThreadExecutor; default ThreadExecutor(workers)); count_fc: also count the triplets in
    force closure (every one decided; slower), else n_fc is None. At most a few blocks per worker are
    held at once, so memory stays bounded whatever the part. The blocks (and so every
    result) depend on n alone, never on the executor or the number of workers.
    """
    n = cd.tips.shape[0]
    shared = (pack(cd), (float(rho), float(max_span_mm), float(min_spacing_mm)), float(q_keep), bool(count_fc))
    executor = executor if executor is not None else ThreadExecutor(workers)
    window = BLOCKS_AHEAD_PER_WORKER * max(1, int(getattr(executor, "workers", 1) or 1))
    yield from executor.run(decide_range, shared, triplet_blocks(n), window)


def enumerate_fcgs(cd: "ContactData", q_keep: float, max_span_mm: float = 0.0, min_spacing_mm: float = 0.0,
                   rho: float = 1.0, workers: int | None = None, progress=None, executor=None,
                   count_fc: bool = False) -> Enumeration:
    """Decide all C(n,3) triplets; keep those with Q > q_keep (exact), all in memory.

    Arguments as enumerate_blocks; progress(done_triplets, total) is called after each
    block, in block order.
    """
    n = cd.tips.shape[0]
    total = n * (n - 1) * (n - 2) // 6
    tris, qs, fc, done = [], [], 0, 0
    for b in enumerate_blocks(cd, q_keep, max_span_mm, min_spacing_mm, rho, workers, executor, count_fc):
        tris.append(b.triplets)
        qs.append(b.quality)
        fc += b.n_fc or 0
        done += b.n_triplets
        if progress is not None:
            progress(done, total)
    triplets = np.concatenate(tris) if tris else np.empty((0, 3), dtype=np.int32)
    quality = np.concatenate(qs) if qs else np.empty(0)
    return Enumeration(triplets=triplets, quality=quality, n_triplets=total, n_fc=int(fc) if count_fc else None)
