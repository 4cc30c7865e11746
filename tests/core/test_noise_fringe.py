"""The depth-noise fringe of a wall: weaker parallel planes of scattered voxels are not faces."""

from __future__ import annotations

import numpy as np
import pytest

from palletpose import PalletDetector
from palletpose.core.detector import _noise_fringe
from palletpose.core.face_plane import FacePlane
from palletpose.sim import (
    PlacedPallet,
    Scene,
    camera_pose,
    get_sensor,
    make_frame,
    noise_from_name,
    props,
)

FRINGE = "plane is the depth-noise fringe of a stronger parallel plane"


def _plane(angle_deg: float, offset: float) -> FacePlane:
    # Level frame: the sensor at the origin looking along +a; the normal points back at it.
    t = np.radians(angle_deg)
    return FacePlane(np.array([-np.cos(t), np.sin(t)]), offset, np.arange(0), 0.0)


def _voxels(a: float, b: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    h = rng.uniform(0.02, 0.18, len(b))
    return np.column_stack([np.full(len(b), a), b, h]).astype(np.float32)


def test_fringe_is_a_sparse_spread_plane_beside_a_rejected_one():
    rng = np.random.default_rng(3)
    wall = _plane(0.0, 3.0)  # a = 3 m
    fringe = _plane(0.0, 2.93)  # 7 cm in front of it
    spread = _voxels(2.93, rng.uniform(-3.0, 3.0, 40), rng)  # 40 voxels along 6 m
    share = _noise_fringe(fringe, spread, [wall], 1.25)
    assert share is not None and share < 0.5
    # A face: the same count within a face's width, or a dense row of faces, is examined.
    compact = _voxels(2.93, rng.uniform(-0.4, 0.4, 40), rng)
    assert _noise_fringe(fringe, compact, [wall], 1.25) is None
    row = _voxels(2.93, rng.uniform(-3.0, 3.0, 400), rng)
    assert _noise_fringe(fringe, row, [wall], 1.25) is None
    # Not beside a rejected plane: tilted by 10 deg, 30 cm away, or no plane rejected before.
    assert _noise_fringe(_plane(10.0, 2.93), spread, [wall], 1.25) is None
    far = _voxels(2.7, rng.uniform(-3.0, 3.0, 40), rng)
    assert _noise_fringe(_plane(0.0, 2.7), far, [wall], 1.25) is None
    assert _noise_fringe(fringe, spread, [], 1.25) is None


@pytest.mark.parametrize(("wall_x", "pallet_x", "seed"), [(3.2, 1.6, 0), (3.0, 2.82, 1)])
def test_pallet_before_a_noisy_wall_is_found_and_the_fringe_dropped(wall_x, pallet_x, seed):
    # A D435 at 0.5 m sees a 6 m wall; its noise leaves fringe planes in front and behind.
    # The pallet, far from it or 20 cm in front of it, is still found where it is.
    sensor = get_sensor("d435")
    pallet = PlacedPallet.facing("epal", "short", pallet_x, 0.1, 0.0)
    wall = props.wall((wall_x + 0.1, -3.0), (wall_x + 0.1, 3.0), height=2.0)
    T = camera_pose(0.0, 0.0, 0.5, 0.0, np.radians(5.0))
    sim = make_frame(
        Scene(pallets=[pallet], boxes=[wall]),
        T,
        sensor,
        noise_from_name("default", sensor),
        np.random.default_rng(seed),
    )
    res = PalletDetector().detect(sim.to_depth_frame(mount=False))
    assert len(res.detections) == 1
    err = np.linalg.norm(res.detections[0].face_center - np.asarray(sim.gt[0]["face_center"]))
    assert err < 0.01
    fringes = [j for j in res.rejected if j.reason.startswith(FRINGE)]
    assert fringes and all(j.stage == "face_ransac" and j.value < j.threshold for j in fringes)


def test_fringe_bounds_a_face_wide_window_share_and_a_tilt():
    # 70 of 100 voxels within a face's width, the rest spread over metres: a fringe within
    # 4 deg of the rejected wall (under 75 % in any face-wide window, under 0.8 a column);
    # tilted 5 deg, or with 80 % in one window (as a face's plane holds 96 % or more), not.
    rng = np.random.default_rng(5)
    wall = _plane(0.0, 3.0)
    b = np.concatenate(
        [rng.uniform(-0.5, 0.5, 70), rng.uniform(-3.0, -1.5, 15), rng.uniform(1.5, 3.0, 15)]
    )
    spread = _voxels(2.95, b, rng)
    share = _noise_fringe(_plane(3.5, 2.95), spread, [wall], 1.25)
    assert share is not None and 0.6 < share < 0.75
    assert _noise_fringe(_plane(5.0, 2.95), spread, [wall], 1.25) is None
    b80 = np.concatenate([rng.uniform(-0.5, 0.5, 80), rng.uniform(1.5, 3.0, 20)])
    assert _noise_fringe(_plane(3.5, 2.95), _voxels(2.95, b80, rng), [wall], 1.25) is None
