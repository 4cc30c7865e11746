"""Small geometry helpers against numpy and known angles (seeded)."""

from __future__ import annotations

import numpy as np
import pytest

from palletpose.geometry import check_transform, cross3, signed_angle_about, stable_argsort


def test_cross3_is_numpys_cross_bit_for_bit():
    rng = np.random.default_rng(12)
    for _ in range(500):
        a = rng.normal(size=3) * 10.0 ** rng.uniform(-4, 3)
        b = rng.normal(size=3) * 10.0 ** rng.uniform(-4, 3)
        assert np.array_equal(cross3(a, b), np.cross(a, b))
    assert np.array_equal(cross3([1, 0, 0], [0, 1, 0]), [0.0, 0.0, 1.0])
    rows_a = rng.normal(size=(64, 3)) * 10.0 ** rng.uniform(-4, 3, (64, 1))
    rows_b = rng.normal(size=(64, 3))
    assert np.array_equal(cross3(rows_a, rows_b), np.cross(rows_a, rows_b))


def test_cross3_rejects_other_shapes():
    with pytest.raises(ValueError, match="cross3: expected two 3-vectors"):
        cross3([1.0, 0.0], [0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="cross3: expected two 3-vectors"):
        cross3(np.zeros((4, 3)), np.zeros((5, 3)))


@pytest.mark.parametrize("deg", [-170.0, -45.0, 0.0, 30.0, 120.0])
def test_signed_angle_about_a_known_turn(deg):
    t = np.radians(deg)
    a = np.array([1.0, 0.0, 0.3])  # off the plane: projected first
    b = np.array([np.cos(t), np.sin(t), -2.0])
    assert np.isclose(np.degrees(signed_angle_about(a, b, [0, 0, 1])), deg, atol=1e-9)


def test_stable_argsort_is_numpys_stable_order():
    rng = np.random.default_rng(13)
    for trial in range(600):
        n = int(rng.integers(0, 500))
        x = rng.normal(size=n)
        if trial % 3 == 0:
            x = np.round(x, 1)  # many ties
        if trial % 5 == 0 and n:
            x[rng.random(n) < 0.2] = np.nan  # NaNs sort last, in index order
        if trial % 7 == 0:
            x = rng.integers(0, 5, n)
        if trial % 11 == 0:
            x = x.astype(np.float32)
        assert np.array_equal(stable_argsort(x), np.argsort(x, kind="stable")), trial


def test_stable_argsort_rejects_other_shapes():
    with pytest.raises(ValueError, match="x: expected a 1-D array"):
        stable_argsort(np.zeros((2, 2)))


def test_check_transform_accepts_what_allclose_accepts():
    """The written-out tolerance tests decide as np.allclose would, near their bounds too."""
    rng = np.random.default_rng(14)
    for trial in range(400):
        T = np.eye(4)
        a = rng.uniform(-np.pi, np.pi)
        T[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
        T[:3, 3] = rng.normal(size=3)
        scale = 10.0 ** rng.uniform(-7, -3)
        T[3] += rng.normal(size=4) * scale * (trial % 2)
        T[:3, :3] += rng.normal(size=(3, 3)) * scale * (trial % 3 == 0)
        R = T[:3, :3]
        want = (
            np.allclose(T[3], (0, 0, 0, 1), atol=1e-6)
            and np.allclose(R.T @ R, np.eye(3), atol=1e-4)
            and np.linalg.det(R) >= 0
        )
        try:
            check_transform(T, "T_base_camera")
            got = True
        except ValueError as e:
            assert str(e).startswith("T_base_camera: ")
            got = False
        assert got == want, trial


def test_floor_pitch_and_roll_are_the_signed_angles():
    # The floor's pitch and roll, written out for the camera axes, are signed_angle_about's
    # values bit for bit (signs of zero included), for level, pitched and rolled floors.
    from palletpose.core.floor import _describe

    rng = np.random.default_rng(16)
    minus_y = np.array([0.0, -1.0, 0.0])
    for trial in range(3000):
        n = rng.normal(0, 0.3, 3) + minus_y * rng.uniform(0.5, 2)
        if trial % 5 == 0:
            n[2] = 0.0
        if trial % 7 == 0:
            n[0] = 0.0
        fl = _describe(n, 1.0, "fitted", 0, 0.0)
        u = n / np.linalg.norm(n)
        pitch = np.degrees(signed_angle_about(minus_y, u, np.array([1.0, 0, 0])))
        roll = np.degrees(signed_angle_about(minus_y, u, np.array([0, 0, 1.0])))
        for got, want in ((fl.pitch_deg, pitch), (fl.roll_deg, roll)):
            assert got == want and np.copysign(1, got) == np.copysign(1, want), (trial, n)
