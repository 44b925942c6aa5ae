"""engine.vectors.cross against np.cross, bit for bit (its slow, obviously-right twin)."""
from __future__ import annotations

import numpy as np
import pytest

from gripdesign.engine.vectors import cross


@pytest.mark.parametrize("shapes", [((3,), (3,)), ((7, 3), (7, 3)), ((3,), (9, 3)), ((4, 1, 3), (4, 6, 3)),
                                    ((200, 3), (3,))])
def test_cross_is_np_cross_bit_for_bit(shapes):
    rng = np.random.default_rng(17)
    for _ in range(300):
        scale = 10.0 ** rng.uniform(-8, 8, size=2)
        a, b = rng.normal(size=shapes[0]) * scale[0], rng.normal(size=shapes[1]) * scale[1]
        assert np.array_equal(cross(a, b), np.cross(a, b))


def test_cross_of_special_values_matches():
    a = np.array([[0.0, -0.0, 1.0], [np.inf, 1.0, 0.0], [1e308, 1e308, -1e308], [np.nan, 0.0, 0.0]])
    b = np.array([[1.0, 0.0, 0.0], [1.0, np.inf, 2.0], [1e308, -1e308, 1e308], [1.0, 2.0, 3.0]])
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(cross(a, b), np.cross(a, b))
