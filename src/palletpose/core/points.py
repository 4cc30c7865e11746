"""Stage 1: depth images and clouds to points, with input validation.

A depth frame stays organized: points are ``ray * z`` with per-pixel ray slopes
``(x/z, y/z)`` that are computed once per set of intrinsics (undistorted when plumb_bob
coefficients are given), so later stages back-project only the pixels they need.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from palletpose.config import PointsConfig
from palletpose.core import _kernels as _k
from palletpose.geometry import as_points, check_transform
from palletpose.types import CameraIntrinsics, DepthFrame, PointCloudFrame

__all__ = [
    "PreparedFrame",
    "prepare_frame",
    "ray_slopes",
    "ray_table",
    "undistort_normalized",
]

F32 = NDArray[np.float32]


@dataclass
class PreparedFrame:
    """A frame in the detector's working form.

    Organized frames keep ``depth`` (H×W float32) and ``rays`` (H×W×2 slopes); unorganized
    ones keep ``points`` (N×3 float32, finite). A depth value is a measurement where it lies in
    (0, inf): without numba invalid pixels (NaN, inf, <= 0) are set to 0 in a copy; with it the
    input is kept as it is (no copy: a pass over the image costs as much as the copy) and every
    compiled pass takes a value outside (0, inf) as no measurement itself. ``up_prior`` and
    ``forward`` are the likely gravity-up and viewing directions in the input frame.
    """

    organized: bool
    depth: F32 | None
    rays: F32 | None
    points: F32 | None
    viewpoint: NDArray[np.float64]
    up_prior: NDArray[np.float64]
    forward: NDArray[np.float64]
    T_base_input: NDArray[np.float64] | None
    intrinsics: CameraIntrinsics | None
    counted_valid: int | None  # None: not counted yet (see ``valid_count``)

    @property
    def valid_count(self) -> int:
        """Valid pixels (points); counted on first use where the preparation did not."""
        if self.counted_valid is None:
            assert self.depth is not None
            self.counted_valid = int(_k.count_valid(self.depth, self.depth.size))
        return self.counted_valid

    def has_valid(self, n: int) -> bool:
        """Whether at least ``n`` pixels (points) are valid; an image is scanned only until
        it has them (its first rows, mostly)."""
        if self.counted_valid is not None:
            return self.counted_valid >= n
        assert self.depth is not None
        return int(_k.count_valid(self.depth, n)) >= n

    def points_at(self, rows: NDArray[np.intp], cols: NDArray[np.intp]) -> F32:
        """Back-project organized pixels (rows, cols) to N×3 points."""
        assert self.depth is not None and self.rays is not None
        z = self.depth[rows, cols]
        r = self.rays[rows, cols]
        return np.stack([r[:, 0] * z, r[:, 1] * z, z], axis=1)

    def slopes(self) -> tuple[F32, F32]:
        """The rays' x and y slopes as the compiled passes index them, ``rx[r or 0, c]`` and
        ``ry[r, c or 0]``: see :func:`ray_slopes` (cached per intrinsics for their own
        table; split once per frame for rays of other origin)."""
        return self._slopes

    @cached_property
    def _slopes(self) -> tuple[F32, F32]:
        assert self.rays is not None
        if self.intrinsics is not None and self.rays is ray_table(self.intrinsics):
            return ray_slopes(self.intrinsics)
        return _split_slopes(self.rays)


def undistort_normalized(
    xd: NDArray[np.float64], yd: NDArray[np.float64], dist: tuple[float, ...], iterations: int = 20
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Invert plumb_bob (k1, k2, p1, p2, k3[, k4, k5, k6]) on normalized coordinates."""
    k1, k2, p1, p2, k3 = (list(dist) + [0.0] * 5)[:5]
    k4, k5, k6 = (list(dist[5:8]) + [0.0] * 3)[:3] if len(dist) > 5 else (0.0, 0.0, 0.0)
    x, y = xd.copy(), yd.copy()
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = (1 + ((k3 * r2 + k2) * r2 + k1) * r2) / (1 + ((k6 * r2 + k5) * r2 + k4) * r2)
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x = (xd - dx) / radial
        y = (yd - dy) / radial
    return x, y


@lru_cache(maxsize=8)
def ray_table(intrinsics: CameraIntrinsics) -> F32:
    """H×W×2 ray slopes (x/z, y/z) of every pixel centre; cached per intrinsics."""
    u = np.arange(intrinsics.width, dtype=np.float64)
    v = np.arange(intrinsics.height, dtype=np.float64)
    xd = (u[None, :] - intrinsics.cx) / intrinsics.fx
    yd = (v[:, None] - intrinsics.cy) / intrinsics.fy
    xd, yd = np.broadcast_arrays(xd, yd)
    if intrinsics.is_distorted:
        x, y = undistort_normalized(
            xd.astype(np.float64), yd.astype(np.float64), intrinsics.distortion
        )
    else:
        x, y = xd, yd
    table = np.stack([x, y], axis=-1).astype(np.float32)
    table.setflags(write=False)
    return table


@lru_cache(maxsize=8)
def ray_slopes(intrinsics: CameraIntrinsics) -> tuple[F32, F32]:
    """:func:`ray_table`'s x and y slopes as (rx, ry); cached per intrinsics. Without
    distortion a pixel's x slope depends on its column only and its y slope on its row
    only: rx is then 1×W and ry H×1 (the same float32 values), and a pass over the image
    reads a row of slopes instead of the 8-byte-a-pixel table (7.4 MB at 1280×720, most of
    a pass's memory traffic besides the depth). With distortion both are H×W."""
    table = ray_table(intrinsics)
    if intrinsics.is_distorted:
        return _split_slopes(table)
    rx = np.ascontiguousarray(table[:1, :, 0])
    ry = np.ascontiguousarray(table[:, :1, 1])
    rx.setflags(write=False)
    ry.setflags(write=False)
    return rx, ry


def _split_slopes(table: F32) -> tuple[F32, F32]:
    return np.ascontiguousarray(table[..., 0]), np.ascontiguousarray(table[..., 1])


@lru_cache(maxsize=8)
def ray_row_bounds(intrinsics: CameraIntrinsics) -> NDArray[np.float64]:
    """H×4: the least and greatest x and y slope of each row of :func:`ray_table` (its
    float32 values); cached per intrinsics. Bounds a row's reach (the band's row skip)."""
    x, y = ray_table(intrinsics).astype(np.float64).transpose(2, 0, 1)
    b = np.stack([x.min(axis=1), x.max(axis=1), y.min(axis=1), y.max(axis=1)], axis=1)
    b.setflags(write=False)
    return b


def _check_depth(
    depth: Any, intrinsics: CameraIntrinsics, config: PointsConfig
) -> tuple[F32, int | None]:
    if not isinstance(intrinsics, CameraIntrinsics):
        raise ValueError(f"intrinsics: expected CameraIntrinsics, got {type(intrinsics).__name__}")
    arr = np.asarray(depth)
    if arr.ndim != 2:
        raise ValueError(f"depth: expected a 2-D (H, W) image, got shape {arr.shape}")
    if arr.dtype.kind not in "f":
        raise ValueError(
            f"depth: expected float metres, got dtype {arr.dtype}; convert integer millimetres "
            "with depth * 0.001 (or use palletpose.io to read 16-bit PNGs)"
        )
    if arr.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(
            f"depth: shape {arr.shape} does not match the intrinsics "
            f"({intrinsics.height}, {intrinsics.width})"
        )
    d = arr.astype(np.float32, copy=False)
    finite_pos = None if _k.HAVE_NUMBA else np.isfinite(d) & (d > 0)
    # A sparse lattice is enough to tell millimetres from metres: every 7th column of every
    # 14th row (7th on small images); each row read costs all its cache lines, whatever the
    # column step.
    row_step = 14 if d.shape[0] >= 112 else 7
    if _k.HAVE_NUMBA:
        # Counting tells whether the median is over the guard; it is selected only to be
        # reported, or when the two middle values straddle the guard.
        rows = d[:: row_step // 7]
        above = _k.lattice_above(rows, 7, float(config.mm_guard_m))
        med = float(_k.lattice_median(rows, 7)) if above != 0 else float("nan")
    else:
        sub = d[::row_step, ::7]
        sub = sub[np.isfinite(sub) & (sub > 0)]
        med = float(np.median(sub)) if len(sub) else float("nan")
    if med > config.mm_guard_m:
        raise ValueError(
            f"depth: median {med:.1f} looks like millimetres, but depth must be in metres "
            "(multiply by 0.001)"
        )
    if _k.HAVE_NUMBA:
        # Kept as it is: the compiled passes read invalid pixels (NaN, inf, <= 0) as no
        # measurement, and the valid ones are counted only when asked for.
        return np.ascontiguousarray(d), None
    # Invalid pixels (NaN, inf, <= 0) become 0 = no measurement.
    assert finite_pos is not None
    return np.where(finite_pos, d, np.float32(0.0)).astype(np.float32, copy=False), int(
        np.count_nonzero(finite_pos)
    )


def prepare_frame(frame: DepthFrame | PointCloudFrame, config: PointsConfig) -> PreparedFrame:
    """Validate a frame and bring it to the working form; raise ``ValueError`` naming the field."""
    if isinstance(frame, DepthFrame):
        depth, n_valid = _check_depth(frame.depth, frame.intrinsics, config)
        T = (
            None
            if frame.T_base_camera is None
            else check_transform(frame.T_base_camera, "T_base_camera")
        )
        return PreparedFrame(
            organized=True,
            depth=depth,
            rays=ray_table(frame.intrinsics),
            points=None,
            viewpoint=np.zeros(3),
            up_prior=np.array([0.0, -1.0, 0.0]),
            forward=np.array([0.0, 0.0, 1.0]),
            T_base_input=T,
            intrinsics=frame.intrinsics,
            counted_valid=n_valid,
        )
    if isinstance(frame, PointCloudFrame):
        pts = as_points(frame.points, "points").astype(np.float32, copy=False)
        keep = np.all(np.isfinite(pts), axis=1)
        pts = pts[keep] if not keep.all() else pts
        if len(pts):
            med = float(np.median(np.linalg.norm(pts, axis=1)))
            if med > config.mm_guard_m:
                raise ValueError(
                    f"points: median range {med:.1f} looks like millimetres, but points must be "
                    "in metres"
                )
        if frame.frame not in ("optical", "z_up"):
            raise ValueError(f"frame: expected 'optical' or 'z_up', got {frame.frame!r}")
        vp = np.asarray(frame.viewpoint, dtype=np.float64)
        if vp.shape != (3,) or not np.all(np.isfinite(vp)):
            raise ValueError(f"viewpoint: expected 3 finite numbers, got {frame.viewpoint!r}")
        T = (
            None
            if frame.T_base_cloud is None
            else check_transform(frame.T_base_cloud, "T_base_cloud")
        )
        optical = frame.frame == "optical"
        return PreparedFrame(
            organized=False,
            depth=None,
            rays=None,
            points=np.ascontiguousarray(pts),
            viewpoint=vp,
            up_prior=np.array([0.0, -1.0, 0.0]) if optical else np.array([0.0, 0.0, 1.0]),
            forward=np.array([0.0, 0.0, 1.0]) if optical else np.array([1.0, 0.0, 0.0]),
            T_base_input=T,
            intrinsics=None,
            counted_valid=len(pts),
        )
    raise ValueError(f"frame: expected DepthFrame or PointCloudFrame, got {type(frame).__name__}")
