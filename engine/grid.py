"""Integer grid-bucket keys of feature vectors: the stored k_* columns (docs/design.md §9).

A grid of cells is an index only (docs/design.md §7): users' own DuckDB queries can join on
the keys and then filter all nine dimensions exactly; solve's search indexes the features
itself (docs/search.md, "Why the matching is not a SQL join"). Cell
widths derive from the tolerances (cell = 4 eps, docs/design.md §9):
gamma and phi cells of width 4 eps, d cells of width 4 ln(1 + eps_d) in
ln d, theta cells that tile the circle evenly: N = floor(2 pi / (4 eps_theta))
cells of width 2 pi / N, index floor((theta + pi) / width) mod N.
"""
from __future__ import annotations

import math

import numpy as np

CELL_FACTOR = 4.0
# dimension kinds in FEATURE_NAMES order
KINDS = ("gamma", "gamma", "d", "phi", "phi", "phi", "theta", "theta", "theta")


def cell_widths(tol, factor: float = CELL_FACTOR) -> tuple[np.ndarray, np.ndarray]:
    """Cell width per dimension (9,) (rad, or ln-units for d) and cell count (9,) (0 = unbounded).

    tol: an object with eps_d (relative), eps_gamma, eps_phi, eps_theta (rad).
    """
    widths, counts = [], []
    for kind in KINDS:
        if kind == "theta":
            n = max(1, int(math.floor(2.0 * math.pi / (factor * tol.eps_theta))))
            widths.append(2.0 * math.pi / n)
            counts.append(n)
        elif kind == "d":
            widths.append(factor * math.log1p(tol.eps_d))
            counts.append(0)
        else:
            widths.append(factor * (tol.eps_gamma if kind == "gamma" else tol.eps_phi))
            counts.append(0)
    return np.array(widths), np.array(counts, dtype=np.int64)


def cell_indices(features: np.ndarray, tol, factor: float = CELL_FACTOR) -> np.ndarray:
    """Grid cell index per dimension: features (n, 9) -> (n, 9) int32.

    d is gridded in ln(d / 1 mm); theta is wrapped so that cells tile the circle.
    """
    widths, counts = cell_widths(tol, factor)
    x = np.array(features, dtype=np.float64, copy=True)
    x[:, 2] = np.log(x[:, 2])
    theta = counts > 0
    x[:, theta] = x[:, theta] + np.pi
    idx = np.floor(x / widths).astype(np.int64)
    idx[:, theta] = np.mod(idx[:, theta], counts[theta])
    return idx.astype(np.int32)
