"""Compile (or load) the detector's compiled code ahead of time, for every path a stream takes.

numba compiles each kernel the first time it runs and caches it on disk. After an install or
an upgrade that first run takes about a minute in all (the first frame ~40 s on a 2-core VM),
and a rare path (a tracked floor lost, a frame with almost nothing in the height band, a
point cloud) compiles when a frame first takes it, mid-stream. :func:`warm_up` runs the
detector once over simulated frames that take those paths, so that a deployment can pay for
it when it is provisioned (``palletpose warmup``) and not on the first pallet. Later runs load
the code from the cache in a fraction of a second.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from palletpose.config import DetectorConfig
from palletpose.types import DepthFrame, PointCloudFrame

__all__ = ["WarmupReport", "warm_up"]


@dataclass(frozen=True)
class WarmupReport:
    """What :func:`warm_up` ran: frames, seconds, and compiled signatures before and after
    (None without numba)."""

    frames: int
    seconds: float
    signatures_before: int | None
    signatures_after: int | None
    compiled: bool  # False: numba is not installed, there was nothing to compile


def _paths(
    config: DetectorConfig,
) -> list[tuple[DetectorConfig, list[DepthFrame | PointCloudFrame]]]:
    """(config, frames) pairs whose frames take the detector's paths: a fitted and a known
    floor, a distorted camera, a tracked floor (fitted, tracked, held out of view), a camera
    cloud, and frames with a nearly empty height band or no valid depth."""
    from palletpose.core.points import prepare_frame
    from palletpose.sim import demo_frame

    sim = demo_frame(seed=0)
    fitted = sim.to_depth_frame(mount=False)
    mounted = sim.to_depth_frame(mount=True)
    depth = fitted.depth
    h = depth.shape[0]
    no_floor = depth.copy()
    no_floor[h // 2 :] = 0.0  # the lower rows hold the floor: out of view
    sparse = np.zeros_like(depth)
    sparse[h // 2, ::97] = depth[h // 2, ::97]  # a handful of pixels: a band of one or none
    intr = fitted.intrinsics
    # the frame as a camera cloud: every other valid pixel, back-projected as the detector does
    prep = prepare_frame(fitted, config.points)
    rr, cc = np.nonzero(depth[::2, ::2] > 0)
    pts = prep.points_at(2 * rr, 2 * cc).astype(np.float32)
    # plumb_bob distortion: per-pixel ray tables and the projected evidence regions
    distorted = replace(fitted, intrinsics=replace(intr, distortion=(0.02, -0.01, 0.0, 0.0, 0.0)))
    tracked = config.model_copy(update={"floor": config.floor.model_copy(update={"track": True})})
    return [
        (
            config,
            [
                fitted,
                mounted,
                distorted,
                replace(fitted, depth=sparse),
                replace(fitted, depth=np.zeros_like(depth)),
                PointCloudFrame(pts),
                PointCloudFrame(pts[:1]),
            ],
        ),
        (
            tracked,
            [fitted, fitted, replace(fitted, depth=no_floor), replace(fitted, depth=sparse)],
        ),
    ]


def warm_up(config: DetectorConfig | None = None) -> WarmupReport:
    """Run the detector with ``config`` (the defaults if None) over frames that take every
    compiled path once; see the module's docstring. Safe to call any time: it only costs
    time (seconds once the code is cached)."""
    from palletpose.bench import jit_signatures
    from palletpose.core import _kernels
    from palletpose.core.detector import PalletDetector

    cfg = config or DetectorConfig()
    t0 = time.perf_counter()
    before = jit_signatures()
    n = 0
    for c, frames in _paths(cfg):
        detector = PalletDetector(c)
        for frame in frames:
            detector.detect(frame)
            n += 1
    return WarmupReport(
        frames=n,
        seconds=time.perf_counter() - t0,
        signatures_before=before,
        signatures_after=jit_signatures(),
        compiled=_kernels.HAVE_NUMBA,
    )
