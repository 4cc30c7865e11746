"""Small geometry helpers against numpy and known angles (seeded)."""

from __future__ import annotations

import numpy as np
import pytest

from palletpose.geometry import cross3, signed_angle_about


def test_cross3_is_numpys_cross_bit_for_bit():
    rng = np.random.default_rng(12)
    for _ in range(500):
        a = rng.normal(size=3) * 10.0 ** rng.uniform(-4, 3)
        b = rng.normal(size=3) * 10.0 ** rng.uniform(-4, 3)
        assert np.array_equal(cross3(a, b), np.cross(a, b))
    assert np.array_equal(cross3([1, 0, 0], [0, 1, 0]), [0.0, 0.0, 1.0])


def test_cross3_rejects_other_shapes():
    with pytest.raises(ValueError):
        cross3([1.0, 0.0], [0.0, 1.0, 0.0])


@pytest.mark.parametrize("deg", [-170.0, -45.0, 0.0, 30.0, 120.0])
def test_signed_angle_about_a_known_turn(deg):
    t = np.radians(deg)
    a = np.array([1.0, 0.0, 0.3])  # off the plane: projected first
    b = np.array([np.cos(t), np.sin(t), -2.0])
    assert np.isclose(np.degrees(signed_angle_about(a, b, [0, 0, 1])), deg, atol=1e-9)
