"""Exact Ferrari-Canny quality of 3-contact frictional grasps.

Definitions (DESIGN.md, normative): the grasp's 3s wrenches w_ik (engine.wrenches)
span a convex hull in R^6; the grasp is in force closure iff the origin lies
strictly inside it, and Q is the distance from the origin to the nearest facet
hyperplane (Ferrari & Canny, "Planning optimal grasps", ICRA 1992, the L1 /
sum-of-forces metric); Q = 0 when not force closure; FC iff Q > 1e-9.

Exact structured evaluation (DESIGN.md, "Facts worth knowing"). Write a facet
hyperplane as a . w = b with a = (a_f, a_t) in R^6. On contact i it reads
g_i . f = b with g_i = a_f + a_t x r_i, r_i = (p_i - c) / rho (a rigid-body
velocity field, so (g_i - g_j) . (r_i - r_j) = 0 for every pair). The s tips of
contact i lie on one polygon, so a facet meets contact i in nothing, a vertex,
an edge of consecutive tips or the whole polygon, and needs 6 affinely
independent points: polygon + edge + vertex, edge + edge + edge, or polygon +
polygon (through the origin). Parametrising each g_i by its face
(polygon: g = lambda u, b = lambda cos(alpha); edge: g = b q + mu e; vertex:
g = b f + nu1 w1 + nu2 w2) leaves 4 unknowns and the 3 compatibility equations:
the candidate normal is the null vector of a 3x4 matrix (its signed 3x3 minors),
which also covers hyperplanes through the origin without any division.
For any direction a, v(a) = min(h(a), h(-a)) / |a| with h the support function
of the wrenches bounds Q from above when the grasp is in force closure, and the
minimum over all candidates is exactly Q (it is <= 0 when the origin is not
strictly inside): 3 polygon + polygon, 6 s^2 polygon + edge + vertex (6 role
assignments), s^3 edge + edge + edge, 278 for s = 5. The running minimum stops as
soon as it reaches the bound being decided (q_keep, or 1e-9).

Facet test (a skip, never a change of the minimum). A hyperplane through edge
(k, k+1) of a strictly convex polygon leaves all its other tips on the side of tip
k+2; a line through vertex k supports the polygon iff both neighbours k-1, k+1 lie
on one side (then all tips do). A candidate whose three test values (relative to
its offset b) are strictly on both sides (beyond a relative 1e-10) is no facet and
its v >= Q, so skipping it never changes the minimum, and the true nearest facet
(every point within rounding of one side) is never skipped. When the three values
are strictly on one side, so is every tip off the hyperplane: h(a) = b (or
h(-a) = -b) and v = +-b / |a|, the reference's own facet offset; otherwise all 3s
values are evaluated.

Force closure. Necessary conditions (DESIGN.md): the contacts are not collinear,
each u_i lies within alpha = atan(mu) of the contact plane (normal n_f), each
pyramid strictly straddles it; with planar force closure of the in-plane sections
of the pyramids they decide FC. A failed straddle means Q <= 0: the rotation about
the line through the two other contacts has g_c = lambda_c n_f (lambda affine on
the plane, zero on that line), so a . w = lambda_i f_ik . n_f on contact i and 0
elsewhere, and min(h(a), h(-a)) <= 0. The pyramid is inscribed in the cone, so
straddling implies |u_i . n_f| < sin(alpha) (for |u . n_f| = sin(beta) > sin(alpha)
every edge has f . n_f of one sign, magnitude >= sin(beta - alpha)). Per triplet:
a vectorised scan over k for each pair (i, j) (u . (d x e) = e . (u x d) with
d = r_j - r_i, e = r_k - r_i; a looser copy of the prefilter, so it drops only
triplets the prefilter drops), the prefilter, then the planar test when the margins
exceed 1e-7 (robustly not FC: done, no candidate loop), then the candidate loop
down to q_keep; FC of the not-kept is the planar test's when robust, else the
loop's down to 1e-9.

Pruning by the bound (the default enumeration; count_fc=False). Only "Q > q" is decided,
never force closure, so a triplet may be dropped as soon as an upper bound on Q is <= q.
Rule 1 (edge rotation): take the twist about the line through two contacts a, b, i.e. the
direction A = (-(e x r_a), e) with e = unit(r_b - r_a). Its velocity field v(r) = e x (r - r_a)
vanishes at a and b, so A . w = 0 on their 2s wrenches, and on contact c it is
A . w_ck = f_ck . v(r_c) = h_c (n . f_ck), h_c = the distance of r_c from the line (the
triangle's altitude at c) and n = +-n_f. Hence min(h(A), h(-A)) = h_c min(max_k n . f_ck,
max_k -n . f_ck) and Q <= h_c sigma_c / |A|, |A| = sqrt(1 + |e x r_a|^2) >= 1.
Rule 2 (cone slack): the tips lie on the Coulomb cone of half-angle alpha about u_c; if u_c
is at angle beta = asin|u_c . n_f| from the plane, the cone's largest values of n . f and
-n . f are sin(alpha + beta) and sin(alpha - beta), so sigma_c <= sin(alpha - beta) (<= 0 when
beta >= alpha: not FC, DESIGN.md's necessary condition). So Q > q needs, for every contact c,
h_c sin(alpha - beta_c) > q, i.e. with N = (r_j - r_i) x (r_k - r_i), |N| = h_c |e_c| (e_c the
edge opposite c): sin(alpha) |N x u_c| - cos(alpha) |N . u_c| > q |e_c|. pair_scan_q tests it
for each pair (i, j) on all k at once (vectorised), looser by a relative 1e-9 in q and
1e-13 |d| |e| absolute, far above the rounding of these well-conditioned terms, so it never
drops a triplet with Q > q (tests compare with the exhaustive path and with Qhull). With
q = 0 it is exactly the "normal within alpha of the plane" condition. It halves (box-like) to
quarters (bottle-like) the triplets that reach the candidate loop. Rule 1 with the exact
pyramid and the exact |A| is the loop's first three candidates (polygon + polygon), so
the loop itself starts with the sharpest form of this bound. Kept-only triplets skip the
planar force-closure test: the loop stopping at q decides "Q > q" alone (a grasp not in
force closure has a candidate with v <= 0). Gripper limits (max_span_mm, min_spacing_mm)
drop triplets whose edges fall outside them, as before.
With count_fc the enumeration decides force closure of every triplet too (the parts table's
n_fc) by the exhaustive path below; the kept set is the same either way.

Remembered candidates (the default enumeration: triplet_q with hinted). A rejected triplet's
loop stops at its first candidate with v <= q, and the next triplets in block order (same pair
(i, j); contacts on the same faces share tangent frames) are often rejected by the same candidate
index (role, edge ke, vertex kv, or edges e0 e1 e2): on the box-like benchmark part 45 % of the
loop entries by the one that rejected the previous triplet, 91 % by one of the last 8. So each
block keeps the last _NHINT (16) rejecting candidates, most recently useful first, and after the
polygon + polygon candidates evaluates them alone, before the loop. Rule: v(a) >= Q for every
direction a when the grasp is in force closure (else Q = 0), so a remembered candidate with
v < stop (1 - 1e-12) proves Q <= stop: not kept. It is one of the loop's own candidates computed
with the loop's arithmetic operation for operation (the same bits; tests/test_pruning.py), so the
loop rejects that triplet too: if it has not stopped before, it reaches the candidate with
best > stop, and _lower keeps min(best, v) up to its squared comparison (a few ulps, far inside
the 1e-12). Otherwise the loop
runs exactly as without them (same order, same minimum: the kept Q is bit-identical) and the
candidate where it stops is remembered. A position of the list is tried only while at least 1 in
8 of its tries hit (and on every 64th call), so parts whose candidates seldom repeat pay
little (single-thread kernel time against none: box- and bottle-like at 2,000 contacts 0.63x and
0.69x, sphere-like at 1,000 1.05x). Where a rejected triplet is rejected never changes the kept
set or Q, and the list lives in each block's scratch.

Cost and layout (engine._qkernel: C99, engine/_qkernel.c and its headers, compiled by
`pip install .`). The data travels in four C-contiguous float64 arrays (pack) read through the
buffer protocol; every loop runs with the GIL released, so ThreadExecutor's threads use all
cores. The kernel is compiled twice from the same source, for the target's baseline and for AVX2
(chosen at import when the CPU has it; the AVX2 copy vectorises the pair scans 4 doubles wide);
contraction into fused multiply-adds is off, so both compute exactly the formulas as written and
give the same bits (tests/test_quality_kernel.py). Kept triplets need the whole loop: sphere-like
parts (~13 % kept at q = 0.1) stay the slow case.
"""
from __future__ import annotations

import math
import os
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from gripdesign.engine._qkernel import FC_EPS, HINTS, SCRATCH_INTS, _NHINT, _decide_block, _decide_many, _kept_many
from gripdesign.engine.cones import contact_frames, pyramid, pyramid_angles

__all__ = ["FC_EPS", "ContactData", "Enumeration", "ThreadExecutor", "block_size", "contact_data", "decide_range",
           "enumerate_blocks", "enumerate_fcgs", "grasp_quality", "kept_decisions", "triplet_blocks",
           "triplet_decisions", "triplet_quality"]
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
    DESIGN.md. Returns (m,) float64: Q, or 0 where the grasp is not in force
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


class ThreadExecutor:
    """The default, embedded executor: ``workers`` threads in this process (the kernel releases the GIL).

    The executor protocol enumerate_blocks needs: run(fn, shared, items, window) yields
    fn(shared, item) for each item, in item order, with at most ``window`` items in flight.
    """

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1

    def run(self, fn, shared, items, window: int):
        items = list(items)
        with ThreadPoolExecutor(max_workers=self.workers) as pool:
            pending = deque(pool.submit(fn, shared, it) for it in items[:window])
            for k in range(len(items)):
                got = pending.popleft().result()
                if k + window < len(items):
                    pending.append(pool.submit(fn, shared, items[k + window]))
                yield got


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
    window = 16 * max(1, int(getattr(executor, "workers", 1) or 1))  # blocks ahead while rows are written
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
