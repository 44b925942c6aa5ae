"""Small vector helpers for the hot loops of the gripper checks (pure numpy).

``cross`` is np.cross for 3-vectors without its axis handling: the same products and
differences in the same order (a1 b2 - a2 b1, a2 b0 - a0 b2, a0 b1 - a1 b0), so the result is
bit-identical, at about a third of np.cross's cost on the small arrays the checks pass it
(tests/test_vectors.py compares the two on random and broadcast shapes).
"""
from __future__ import annotations

import numpy as np


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3) float64 a x b, broadcast like np.cross over the leading axes (any frame, any unit)."""
    a, b = np.asarray(a), np.asarray(b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def disc_frame(normal: np.ndarray) -> np.ndarray:
    """Rotation (3,3) whose third column is the unit normal (3,): e1 = helper x normal
    normalised (helper the z axis, or x where the normal is within acos(0.9) of z), e2 =
    normal x e1. The frame of every pad and probe disc (engine.fingers.pad_disc: its
    polygon's vertex i at angle 2 pi i / segments from e1 toward e2)."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = cross(helper, normal)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, cross(normal, e1), normal], axis=1)

