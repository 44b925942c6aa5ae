"""The slow twin of engine/convex.py's plane cuts: every body of every candidate plane measured.

``full_concavity`` measures every surface sample (each edge midpoint once per face that has it)
against every hull facet (engine.convex.deepest without a cap: no early stop; tests/test_convex.py
checks it against one matrix of all samples and the per-point loop); ``exhaustive_cut_pieces`` runs
the cut loop with it, measuring every body of every candidate plane (no branch and bound). The
fast path must give the same pieces (tests/test_convex.py, tests/test_simulate.py).
"""
from __future__ import annotations

import heapq

import numpy as np

from gripdesign.engine import convex
from gripdesign.engine.fingers import to_manifold


def full_concavity(v: np.ndarray, f: np.ndarray) -> tuple[float, np.ndarray]:
    """(depth mm, the first deepest sample) of every sample below every hull facet."""
    tri = v[f]
    pts = np.vstack([v, tri.mean(axis=1), 0.5 * (tri + np.roll(tri, -1, axis=1)).reshape(-1, 3)])
    depth, i = convex.deepest(pts, convex.hull_equations(v))
    return max(0.0, depth), pts[i]


def matrix_concavity(v: np.ndarray, f: np.ndarray) -> tuple[float, np.ndarray]:
    """full_concavity as one matrix product of all samples and facets (the first version's measure,
    for the benchmark: the same depths to rounding)."""
    eq = convex.hull_equations(v)
    tri = v[f]
    pts = np.vstack([v, tri.mean(axis=1), 0.5 * (tri + np.roll(tri, -1, axis=1)).reshape(-1, 3)])
    depth = -(pts @ eq[:, :3].T + eq[:, 3]).max(axis=1)
    i = int(np.argmax(depth))
    return max(0.0, float(depth[i])), pts[i]


def _split(solid, v: np.ndarray, deep: np.ndarray, measure):
    best = None
    for n, off in convex._planes(v, deep):
        a, b = solid.split_by_plane([float(x) for x in n], off)
        if a.is_empty() or b.is_empty() or min(a.volume(), b.volume()) < convex.MIN_PIECE_MM3:
            continue
        bodies = []
        for s in convex._bodies(a) + convex._bodies(b):
            sv, sf = convex._arrays(s)
            bodies.append((s, *measure(sv, sf), sv))
        cost = max(x[1] for x in bodies)
        if best is None or cost < best[0] - 1e-12:
            best = (cost, bodies)
    return None if best is None else best[1]


def exhaustive_cut_pieces(v: np.ndarray, f: np.ndarray, tol: float, max_pieces: int,
                          measure=full_concavity) -> convex.Pieces:
    """engine.convex.cut_pieces, the slow way (module docstring), with a concavity `measure`."""
    heap, done, order = [], [], 0
    for solid in convex._bodies(to_manifold(v, f)):
        sv, sf = convex._arrays(solid)
        depth, deep = measure(sv, sf)
        heap.append((-depth, order, solid, deep, sv))
        order += 1
    heapq.heapify(heap)
    while heap:
        neg, _, piece, deep, pv = heapq.heappop(heap)
        if -neg <= tol or len(done) + len(heap) + 1 >= max_pieces:
            done.append((-neg, pv))
            continue
        halves = _split(piece, pv, deep, measure)
        if halves is None:
            done.append((-neg, pv))
            continue
        for s, d, p, hv in halves:
            heapq.heappush(heap, (-d, order, s, p, hv))
            order += 1
    return convex._pieces([x for _, x in done], max(d for d, _ in done), "cuts" if len(done) > 1 else "hull", True)


def same_pieces(a: convex.Pieces, b: convex.Pieces) -> bool:
    """The same hulls, bit for bit, in the same order, and the same concavity."""
    return (len(a.hulls) == len(b.hulls) and all(np.array_equal(x, y) for x, y in zip(a.hulls, b.hulls))
            and a.concavity == b.concavity)
