"""The node's ROS-free logic with rosbags messages: sync, TF, outputs, never dying."""

from __future__ import annotations

import numpy as np
import pytest
from ros_helpers import INTR, OPTICAL

from palletpose import PalletDetector
from palletpose.io import depth_from_units
from palletpose.ros.convert import (
    depth_to_image,
    header,
    intrinsics_to_camera_info,
    points_to_pointcloud2,
    stamp_to_ns,
)
from palletpose.ros.node_logic import DetectorNode
from palletpose.ros.sync import ApproximateSync

T1 = 1_000_000_000


class SpyDetector(PalletDetector):
    def __init__(self) -> None:
        super().__init__()
        self.frames: list = []

    def detect(self, frame):
        self.frames.append(frame)
        return super().detect(frame)


@pytest.fixture(scope="module")
def detector() -> SpyDetector:
    return SpyDetector()


def msgs(factory, mm: np.ndarray, t: int, info_intr=INTR, encoding: str = "16UC1"):
    h = header(factory, t, OPTICAL)
    return depth_to_image(factory, mm, h, encoding), intrinsics_to_camera_info(
        factory, info_intr, h
    )


def channels(pubs) -> list[str]:
    return [p.channel for p in pubs]


def test_depth_with_camera_info_in_either_order_and_tf(factory, scene_mm, detector) -> None:
    from palletpose.sim.scene import camera_pose

    logs: list[tuple[str, str]] = []
    calls: list[tuple[str, str, int]] = []

    def lookup(target: str, source: str, stamp: int) -> np.ndarray:
        calls.append((target, source, stamp))
        return camera_pose(0, 0, 0.5, 0, 0.1)

    node = DetectorNode(
        {}, factory, tf_lookup=lookup, log=lambda lv, m: logs.append((lv, m)), detector=detector
    )
    img, info = msgs(factory, scene_mm, T1)
    assert node.on_depth(img) == []  # waits for its camera_info
    pubs = node.on_camera_info(info)
    assert channels(pubs) == ["detections", "pose", "markers", "tf", "diagnostics"]
    assert calls == [("base_link", OPTICAL, T1)]
    frame = detector.frames[-1]
    np.testing.assert_array_equal(frame.depth, depth_from_units(scene_mm, 0.001))
    np.testing.assert_allclose(frame.T_base_camera, camera_pose(0, 0, 0.5, 0, 0.1))
    det_arr = pubs[0].msg
    assert stamp_to_ns(det_arr.header.stamp) == T1 and det_arr.header.frame_id == OPTICAL
    assert [d.results[0].hypothesis.class_id for d in det_arr.detections] == ["epal"]
    assert pubs[3].msg.child_frame_id == "pallet_0"
    assert pubs[4].msg.status[0].level == 0
    # camera_info first, then the image.
    img2, info2 = msgs(factory, scene_mm, T1 + 10**8)
    assert node.on_camera_info(info2) == []
    assert channels(node.on_depth(img2))[:2] == ["detections", "pose"]
    assert node.stats.frames == 2 and node.stats.errors == 0 and logs == []


def test_bad_messages_are_logged_and_the_node_goes_on(factory, scene_mm, detector) -> None:
    logs: list[tuple[str, str]] = []
    node = DetectorNode(
        {"use_tf": False}, factory, log=lambda lv, m: logs.append((lv, m)), detector=detector
    )
    img, info = msgs(factory, scene_mm, T1)
    img.encoding = "rgb8"
    pubs = node.on_depth(img) + node.on_camera_info(info)
    assert channels(pubs) == ["diagnostics"]
    status = pubs[0].msg.status[0]
    assert status.level == 2
    assert status.message == (
        "depth/image_rect_raw: message at 1000000000: unsupported image encoding 'rgb8' "
        "(expected 16UC1, mono16 or 32FC1)"
    )
    assert logs == [("error", status.message)]
    # A mismatched camera_info.
    img, info = msgs(factory, scene_mm, T1 + 1, info_intr=INTR.scaled(0.5))
    pubs = node.on_camera_info(info) + node.on_depth(img)
    assert channels(pubs) == ["diagnostics"]
    assert "image is 848x480 but camera_info says 424x240" in pubs[0].msg.status[0].message
    # Not even a message.
    pubs = node.on_depth(None)
    assert channels(pubs) == ["diagnostics"]
    assert "AttributeError" in pubs[0].msg.status[0].message
    # And a good frame still works afterwards.
    img, info = msgs(factory, scene_mm, T1 + 2)
    assert channels(node.on_camera_info(info) + node.on_depth(img))[0] == "detections"
    assert node.stats.errors == 3 and node.stats.frames == 1


def test_missing_tf_falls_back_to_the_fitted_floor(factory, scene_mm, detector) -> None:
    logs: list[tuple[str, str]] = []

    def lookup(target: str, source: str, stamp: int) -> np.ndarray:
        raise LookupError("frame does not exist")

    node = DetectorNode(
        {}, factory, tf_lookup=lookup, log=lambda lv, m: logs.append((lv, m)), detector=detector
    )
    img, info = msgs(factory, scene_mm, T1)
    pubs = node.on_depth(img) + node.on_camera_info(info)
    assert detector.frames[-1].T_base_camera is None
    assert channels(pubs)[0] == "detections" and len(pubs[0].msg.detections) == 1
    diag = pubs[-1].msg.status[0]
    assert diag.level == 1
    assert diag.message == (
        f"no transform base_link <- {OPTICAL}: frame does not exist; fitting the floor"
    )
    assert logs == [("warn", diag.message)]


def test_cloud_input(factory, scene_mm, detector) -> None:
    from io_like import depth_to_cloud

    node = DetectorNode({"input": "cloud", "publish_tf": False}, factory, detector=detector)
    pts = depth_to_cloud(depth_from_units(scene_mm, 0.001))
    msg = points_to_pointcloud2(factory, pts, header(factory, T1, OPTICAL))
    pubs = node.on_cloud(msg)
    assert channels(pubs) == ["detections", "pose", "markers", "diagnostics"]
    assert [d.results[0].hypothesis.class_id for d in pubs[0].msg.detections] == ["epal"]
    msg.width = 0
    assert channels(node.on_cloud(msg)) == ["diagnostics"]


def test_approximate_sync() -> None:
    s = ApproximateSync(slop_ns=10, queue_size=2)
    assert s.add_depth(100, "d100") == []
    assert s.add_info(105, "i105") == [("d100", "i105")]
    assert s.add_depth(108, "d108") == [("d108", "i105")]  # a camera_info may serve twice
    assert s.add_depth(300, "d300") == []
    assert s.add_info(400, "i400") == []  # too late for d300: dropped
    assert s.take_dropped() == [(300, "no camera_info within the sync window")]
    for t in (500, 510, 520):
        s.add_depth(t, t)
    assert s.take_dropped() == [(500, "queue full while waiting for camera_info")]


def test_a_node_warms_up_its_own_detector_unless_told_not_to(factory, monkeypatch) -> None:
    import palletpose.warmup as W

    runs: list[object] = []
    real = W.warm_up

    def spy(config=None):
        runs.append(config)
        return real(config)

    monkeypatch.setattr(W, "warm_up", spy)
    logs: list[tuple[str, str]] = []
    node = DetectorNode({}, factory, log=lambda lv, m: logs.append((lv, m)))
    assert runs == [node.config]  # with the node's own config (floor.track on)
    assert node.config.floor.track
    from palletpose.core import _kernels as K

    if K.HAVE_NUMBA:
        assert any(lv == "info" and m.startswith("warmed up: ") for lv, m in logs), logs
    DetectorNode({"warmup": False}, factory)
    DetectorNode({}, factory, detector=PalletDetector())  # a detector given: the caller's
    assert len(runs) == 1
