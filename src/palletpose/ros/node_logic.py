"""The ROS 2 node's logic, free of rclpy: messages in, messages to publish out.

The rclpy shell (``ros2/palletpose_ros``) only wires subscriptions, a TF buffer, publishers
and a logger to :class:`DetectorNode`; everything here is tested with rosbags message types.
A bad message never raises: it is logged, counted and reported in the diagnostics, and the
node goes on with the next one.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from palletpose.config import DetectorConfig
from palletpose.core.detector import PalletDetector
from palletpose.io.errors import InputError
from palletpose.ros.convert import (
    camera_info_to_intrinsics,
    image_to_depth,
    pointcloud2_to_points,
    stamp_to_ns,
)
from palletpose.ros.factory import MessageFactory
from palletpose.ros.messages import (
    DIAG_ERROR,
    DIAG_OK,
    DIAG_WARN,
    best_pose_stamped,
    detection3d_array,
    diagnostic_array,
    marker_array,
    pallet_transforms,
)
from palletpose.ros.params import NodeParams, split_params
from palletpose.ros.sync import ApproximateSync
from palletpose.types import DepthFrame, DetectionResult, PointCloudFrame

__all__ = ["DetectorNode", "NodeStats", "Publication", "TfLookup"]

# (target_frame, source_frame, stamp_ns) -> T_target_source, or raise (no transform yet).
TfLookup = Callable[[str, str, int], NDArray[np.float64]]
Logger = Callable[[str, str], None]  # (level, message)


@dataclass(frozen=True)
class Publication:
    """One message to publish: ``channel`` is detections, pose, markers, tf or diagnostics."""

    channel: str
    msg: Any


@dataclass
class NodeStats:
    frames: int = 0
    detections: int = 0
    errors: int = 0
    last_ms: float = 0.0
    last_error: str = ""
    dropped: int = 0
    warnings: list[str] = field(default_factory=list)


def _no_log(level: str, message: str) -> None:
    pass


class DetectorNode:
    """Subscriptions call ``on_depth``, ``on_camera_info`` or ``on_cloud``; each returns the
    publications for that message (possibly none)."""

    def __init__(
        self,
        params: Mapping[str, Any] | None,
        factory: MessageFactory,
        *,
        tf_lookup: TfLookup | None = None,
        log: Logger | None = None,
        detector: PalletDetector | None = None,
    ) -> None:
        self.params, self.config = split_params(params or {})
        self.factory = factory
        self.tf_lookup = tf_lookup
        self.log = log or _no_log
        if detector is None and self.params.warmup:
            from palletpose.warmup import warm_up

            w = warm_up(self.config)
            if w.compiled:
                self.log("info", f"warmed up: {w.frames} frames in {w.seconds:.1f} s")
        self.detector = detector or PalletDetector(self.config)
        self.sync = ApproximateSync(int(self.params.sync_slop_s * 1e9), self.params.sync_queue)
        self.stats = NodeStats()
        self._intr_cache: tuple[Any, Any] | None = None

    @classmethod
    def from_config(
        cls, config: DetectorConfig, node: NodeParams, factory: MessageFactory, **kw: Any
    ) -> DetectorNode:
        from palletpose.ros.params import config_to_params

        return cls({**node.model_dump(), **config_to_params(config)}, factory, **kw)

    # -- callbacks ----------------------------------------------------------------------
    def on_camera_info(self, msg: Any) -> list[Publication]:
        return self._guard("camera_info", msg, self._camera_info)

    def on_depth(self, msg: Any) -> list[Publication]:
        return self._guard(self.params.depth_topic, msg, self._depth)

    def on_cloud(self, msg: Any) -> list[Publication]:
        return self._guard(self.params.cloud_topic, msg, self._cloud)

    # -- internals ----------------------------------------------------------------------
    def _guard(
        self, topic: str, msg: Any, fn: Callable[[Any], list[Publication]]
    ) -> list[Publication]:
        try:
            return fn(msg)
        except Exception as e:  # never die on a message: log it, report it, go on
            first = msg[0] if isinstance(msg, tuple) else msg
            try:
                stamp = stamp_to_ns(first.header.stamp)
            except Exception:
                stamp = 0
            if isinstance(e, InputError):  # these name the topic and message already
                text = str(e)
            else:
                text = f"{topic}: message at {stamp}: {type(e).__name__}: {e}"
            self.stats.errors += 1
            self.stats.last_error = text
            self.log("error", text)
            return [Publication("diagnostics", self._diagnostics(stamp, DIAG_ERROR, text))]

    def _camera_info(self, msg: Any) -> list[Publication]:
        pairs = self.sync.add_info(stamp_to_ns(msg.header.stamp), msg)
        return self._process_pairs(pairs)

    def _depth(self, msg: Any) -> list[Publication]:
        pairs = self.sync.add_depth(stamp_to_ns(msg.header.stamp), msg)
        return self._process_pairs(pairs)

    def _process_pairs(self, pairs: list[tuple[Any, Any]]) -> list[Publication]:
        out: list[Publication] = []
        for t, why in self.sync.take_dropped():
            self.stats.dropped += 1
            self.log("warn", f"{self.params.depth_topic}: dropped image at {t}: {why}")
        for image, info in pairs:
            out.extend(self._guard(self.params.depth_topic, (image, info), self._depth_pair))
        return out

    def _intrinsics(self, info: Any, where: str) -> Any:
        key = (
            int(info.width),
            int(info.height),
            tuple(np.asarray(_k(info)).ravel().tolist()),
            tuple(np.asarray(_d(info)).ravel().tolist()),
        )
        if self._intr_cache is None or self._intr_cache[0] != key:
            self._intr_cache = (key, camera_info_to_intrinsics(info, where=where))
        return self._intr_cache[1]

    def _mount(self, frame_id: str, stamp: int) -> NDArray[np.float64] | None:
        if not self.params.use_tf or self.tf_lookup is None or not frame_id:
            return None
        try:
            return np.asarray(self.tf_lookup(self.params.base_frame, frame_id, stamp))
        except Exception as e:  # no transform (yet): fit the floor instead, and say so
            msg = f"no transform {self.params.base_frame} <- {frame_id}: {e}; fitting the floor"
            if msg not in self.stats.warnings:
                self.stats.warnings.append(msg)
                self.log("warn", msg)
            return None

    def _depth_pair(self, pair: tuple[Any, Any]) -> list[Publication]:
        image, info = pair
        stamp = stamp_to_ns(image.header.stamp)
        where = f"{self.params.depth_topic}: message at {stamp}"
        depth = image_to_depth(image, self.params.depth_scale, where=where)
        intr = self._intrinsics(
            info, f"{self.params.camera_info_topic}: message at {stamp_to_ns(info.header.stamp)}"
        )
        if (intr.height, intr.width) != depth.shape:
            raise InputError(
                f"{where}: image is {depth.shape[1]}x{depth.shape[0]} but camera_info says "
                f"{intr.width}x{intr.height}"
            )
        frame_id = str(image.header.frame_id)
        frame = DepthFrame(
            depth=depth, intrinsics=intr, T_base_camera=self._mount(frame_id, stamp), stamp_ns=stamp
        )
        return self._detect(frame, stamp, frame_id)

    def _cloud(self, msg: Any) -> list[Publication]:
        stamp = stamp_to_ns(msg.header.stamp)
        where = f"{self.params.cloud_topic}: message at {stamp}"
        pts = pointcloud2_to_points(msg, where=where)
        if not np.isfinite(pts.reshape(-1, 3)).all(axis=1).any():
            raise InputError(f"{where}: the cloud holds no finite points")
        frame_id = str(msg.header.frame_id)
        frame = PointCloudFrame(
            points=pts,
            frame=self.params.cloud_up,
            T_base_cloud=self._mount(frame_id, stamp),
            stamp_ns=stamp,
        )
        return self._detect(frame, stamp, frame_id)

    def _detect(
        self, frame: DepthFrame | PointCloudFrame, stamp: int, frame_id: str
    ) -> list[Publication]:
        t0 = time.perf_counter()
        try:
            result = self.detector.detect(frame)
        except ValueError as e:
            raise InputError(f"{frame_id} at {stamp}: {e}") from None
        ms = result.timings_ms.get("total", (time.perf_counter() - t0) * 1e3)
        self.stats.frames += 1
        self.stats.detections += len(result.detections)
        self.stats.last_ms = float(ms)
        return self.publications(result, stamp, frame_id)

    def publications(self, result: DetectionResult, stamp: int, frame_id: str) -> list[Publication]:
        """Everything to publish for one result."""
        f = self.factory
        out = [Publication("detections", detection3d_array(f, result, stamp, frame_id))]
        best = result.best
        if best is not None and best.score >= self.params.pose_min_score:
            pose = best_pose_stamped(f, result, stamp, frame_id)
            if pose is not None:
                out.append(Publication("pose", pose))
        out.append(Publication("markers", marker_array(f, result, stamp, frame_id)))
        if self.params.publish_tf:
            for tf in pallet_transforms(
                f, result, stamp, frame_id, self.params.pallet_frame_prefix
            ):
                out.append(Publication("tf", tf))
        level = DIAG_WARN if self.stats.warnings else DIAG_OK
        message = (
            self.stats.warnings[-1]
            if self.stats.warnings
            else (f"{len(result.detections)} pallets in {self.stats.last_ms:.1f} ms")
        )
        out.append(Publication("diagnostics", self._diagnostics(stamp, level, message)))
        return out

    def _diagnostics(self, stamp: int, level: int, message: str) -> Any:
        s = self.stats
        values = {
            "frames": s.frames,
            "detections": s.detections,
            "errors": s.errors,
            "dropped": s.dropped,
            "last_ms": f"{s.last_ms:.2f}",
            "last_error": s.last_error,
            "input": self.params.input,
        }
        return diagnostic_array(self.factory, stamp, level, message, values)


def _k(info: Any) -> Any:
    return info.k if hasattr(info, "k") else info.K


def _d(info: Any) -> Any:
    return info.d if hasattr(info, "d") else info.D
