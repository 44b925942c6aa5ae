"""Helpers shared by the kernel's tests: candidates evaluated one at a time, failure messages."""
from __future__ import annotations

import numpy as np

from gripdesign.engine import _qkernel as K
from gripdesign.engine import quality


def candidate_values(cd, tris: np.ndarray) -> np.ndarray:
    """v of every polygon + edge + vertex, then edge + edge + edge candidate of each triplet,
    evaluated one at a time (the remembered candidates' path): (m, 6 s^2 + s^3), inf = no facet."""
    ru, fv, ft, ck, cos_a, _ = quality.pack(cd)
    s = fv.shape[2]
    s3, ss, tri = quality._block_scratch(s)
    out = np.full((len(tris), 6 * s * s + s ** 3), np.inf)
    for r, t in enumerate(tris):
        tri[:3] = t
        K._geometry(tri, ru, s3)
        for h in range(out.shape[1]):
            x = h - 6 * s * s
            out[r, h] = (K._pev_one(tri, ru, fv, ft, ck, cos_a, s3, h // (s * s), (h // s) % s, h % s) if x < 0
                         else K._e3_one(tri, ru, fv, ft, ck, s3, ss, x // (s * s), (x // s) % s, x % s))
    return out


def first_bad(title: str, triplets: np.ndarray, bad: np.ndarray, fast: np.ndarray, ref: np.ndarray) -> str:
    """A failure message naming the first differing triplets (fast value, twin value)."""
    lines = [f"{title}: {int(bad.sum())} of {len(bad)} triplets differ"]
    for r in np.flatnonzero(bad)[:5]:
        lines.append(f"  row {r} triplet {triplets[r].tolist()}: fast {fast[r]!r} twin {ref[r]!r}")
    return "\n".join(lines)
