"""Stage 1: depth to points, ray tables, distortion and input validation."""

from __future__ import annotations

import numpy as np
import pytest

from palletpose import CameraIntrinsics, DepthFrame, PalletDetector, PointCloudFrame
from palletpose.config import PointsConfig
from palletpose.core.points import prepare_frame, ray_slopes, ray_table, undistort_normalized

INTR = CameraIntrinsics(64, 48, 50.0, 52.0, 31.5, 23.5)


def test_ray_table_is_the_pinhole_inverse():
    rays = ray_table(INTR)
    v, u = 10, 40
    assert rays[v, u, 0] == pytest.approx((u - 31.5) / 50.0)
    assert rays[v, u, 1] == pytest.approx((v - 23.5) / 52.0)


@pytest.mark.parametrize("distortion", [(0.0,) * 5, (0.12, -0.05, 0.001, -0.002, 0.01)])
def test_ray_slopes_hold_the_table_values(distortion):
    # Undistorted, one row of x slopes and one column of y slopes hold every pixel's value
    # (bit for bit: the compiled passes read them instead of the table); distorted, the
    # slopes vary along both axes and are kept whole.
    from dataclasses import replace

    intr = replace(INTR, distortion=distortion)
    table = ray_table(intr)
    rx, ry = ray_slopes(intr)
    assert rx.dtype == ry.dtype == np.float32
    if intr.is_distorted:
        assert rx.shape == ry.shape == (48, 64)
    else:
        assert rx.shape == (1, 64) and ry.shape == (48, 1)
    assert np.array_equal(np.broadcast_to(rx, (48, 64)), table[..., 0])
    assert np.array_equal(np.broadcast_to(ry, (48, 64)), table[..., 1])
    assert ray_slopes(intr)[0] is rx  # cached per intrinsics


def test_undistortion_inverts_plumb_bob():
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.6, 0.6, 500)
    y = rng.uniform(-0.4, 0.4, 500)
    k1, k2, p1, p2, k3 = -0.12, 0.03, 0.001, -0.0007, 0.002
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    xu, yu = undistort_normalized(xd, yd, (k1, k2, p1, p2, k3))
    assert np.max(np.abs(xu - x)) < 1e-7 and np.max(np.abs(yu - y)) < 1e-7


@pytest.mark.parametrize("numba", [True, False])
def test_invalid_pixels_carry_no_measurement(numba, monkeypatch):
    from palletpose.core import _kernels as K

    if numba and not K.HAVE_NUMBA:
        pytest.skip("numba is not installed (extra 'fast')")
    monkeypatch.setattr(K, "HAVE_NUMBA", numba)
    d = np.full((48, 64), 2.0, dtype=np.float32)
    d[0, 0], d[0, 1], d[0, 2], d[0, 3] = np.nan, np.inf, -1.0, 0.0
    prep = prepare_frame(DepthFrame(d, INTR), PointsConfig())
    assert prep.valid_count == 48 * 64 - 4
    assert prep.has_valid(3) and prep.has_valid(48 * 64 - 4) and not prep.has_valid(48 * 64 - 3)
    if numba:  # read as given: the compiled passes take these as no measurement
        assert prep.depth is d
    else:  # a sanitized copy
        assert np.all(prep.depth[0, :4] == 0) and np.isnan(d[0, 0])


@pytest.mark.parametrize(
    ("depth", "message"),
    [
        (np.ones((48, 64, 3), np.float32), "depth: expected a 2-D"),
        (np.ones((48, 64), np.uint16), "depth: expected float metres"),
        (np.ones((40, 64), np.float32), "does not match the intrinsics"),
        (np.full((48, 64), 2000.0, np.float32), "looks like millimetres"),
    ],
)
def test_bad_depth_names_the_argument(depth, message):
    with pytest.raises(ValueError, match=message):
        PalletDetector().detect(DepthFrame(depth, INTR))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fx": 0.0}, "fx must be a positive"),
        ({"fy": float("nan")}, "fy must be a positive"),
        ({"width": 0}, "width and height must be positive"),
        ({"cx": 1e6}, "cx=.* lies far outside"),
        ({"distortion": (0.1, 0.2, 0.3)}, "distortion must have 4, 5 or 8"),
    ],
)
def test_bad_intrinsics_name_the_field(kwargs, message):
    base = dict(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
    base.update(kwargs)
    with pytest.raises(ValueError, match=message):
        CameraIntrinsics(**base)


def test_empty_and_all_invalid_frames_give_no_detections():
    det = PalletDetector()
    for d in (np.zeros((48, 64), np.float32), np.full((48, 64), np.nan, np.float32)):
        res = det.detect(DepthFrame(d, INTR))
        assert res.detections == [] and "no valid depth" in res.warnings[0]
    res = det.detect(PointCloudFrame(np.empty((0, 3))))
    assert res.detections == []


def test_bad_clouds_name_the_argument():
    det = PalletDetector()
    with pytest.raises(ValueError, match=r"points: expected shape \(N, 3\)"):
        det.detect(PointCloudFrame(np.zeros((10, 2))))
    with pytest.raises(ValueError, match="frame: expected 'optical' or 'z_up'"):
        det.detect(PointCloudFrame(np.ones((10, 3)), frame="enu"))
    with pytest.raises(ValueError, match="looks like millimetres"):
        det.detect(PointCloudFrame(np.full((10, 3), 3000.0)))
    with pytest.raises(ValueError, match="T_base_cloud: expected a 4x4"):
        det.detect(PointCloudFrame(np.ones((10, 3)), T_base_cloud=np.eye(3)))
    with pytest.raises(ValueError, match="frame: expected DepthFrame or PointCloudFrame"):
        det.detect(np.zeros((48, 64)))  # type: ignore[arg-type]


def test_millimetres_are_told_on_a_full_size_frame():
    # A VGA frame is probed on every 14th row: millimetres (with holes and invalid rows) are
    # reported with the probe's median, and metres with the same holes pass.
    intr = CameraIntrinsics(width=640, height=480, fx=380.0, fy=380.0, cx=319.5, cy=239.5)
    rng = np.random.default_rng(5)
    mm = rng.uniform(800.0, 3000.0, (480, 640)).astype(np.float32)
    mm[rng.random(mm.shape) < 0.3] = 0.0
    mm[::28] = np.nan  # half of the probed rows have no return at all
    with pytest.raises(ValueError, match=r"depth: median \d+\.\d looks like millimetres"):
        PalletDetector().detect(DepthFrame(mm, intr))
    res = PalletDetector().detect(DepthFrame(mm * np.float32(0.001), intr))
    assert not any("millimetres" in w for w in res.warnings)
