"""Samples near a face hypothesis: the image rectangle it projects to, or the cloud points
whose rays cross it."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from palletpose.config import FaceConfig
from palletpose.core import _kernels as _k
from palletpose.core.band import LevelFrame
from palletpose.core.points import PreparedFrame
from palletpose.core.template import Evidence, FaceFrame, ray_crossings

__all__ = ["FAR_M", "FrameCache", "gather_evidence"]

FAR_M = 100.0  # where a pixel without a return is placed along its ray


class FrameCache:
    """Per-frame arrays reused by every candidate (level coordinates of a whole cloud)."""

    def __init__(self, frame: PreparedFrame, lf: LevelFrame) -> None:
        self.frame = frame
        self.lf = lf
        self._cloud_level: NDArray[np.float32] | None = None
        self._cloud_rng: NDArray[np.float32] | None = None

    def cloud(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        if self._cloud_level is None:
            pts = self.frame.points
            assert pts is not None
            self._cloud_level = self.lf.to_level(pts.astype(np.float32))
            self._cloud_rng = np.linalg.norm(pts - self.frame.viewpoint.astype(np.float32), axis=1)
        assert self._cloud_rng is not None
        return self._cloud_level, self._cloud_rng


def _project_roi(
    frame: PreparedFrame, lf: LevelFrame, corners_level: NDArray[np.float64], pad: int
) -> tuple[tuple[int, int, int, int] | None, tuple[NDArray, NDArray] | None]:
    """The image rectangle (r0, r1, c0, c1) that holds the projection of ``corners_level``
    (padded; None: out of view), and the corners' pixel coordinates (u, v) where they are
    exact: all in front of an undistorted camera."""
    intr = frame.intrinsics
    assert intr is not None
    pc = lf.from_level(corners_level)
    z = pc[:, 2]
    # Four corners: Python's min/max and floor on their floats (numpy's calls cost more
    # than the arithmetic here).
    zs = z.tolist()
    if all(x <= 0.05 for x in zs):
        return None, None
    if any(x <= 0.05 for x in zs):
        return (0, intr.height, 0, intr.width), None
    u = intr.fx * pc[:, 0] / z + intr.cx
    v = intr.fy * pc[:, 1] / z + intr.cy
    distorted = intr.is_distorted
    if distorted:
        pad += int(0.05 * max(intr.width, intr.height))
    us = u.tolist()
    vs = v.tolist()
    c0 = max(0, math.floor(min(us)) - pad)
    c1 = min(intr.width, math.ceil(max(us)) + 1 + pad)
    r0 = max(0, math.floor(min(vs)) - pad)
    r1 = min(intr.height, math.ceil(max(vs)) + 1 + pad)
    if c1 <= c0 or r1 <= r0:
        return None, None
    return (r0, r1, c0, c1), (None if distorted else (u, v))


def gather_evidence(
    cache: FrameCache,
    face: FaceFrame,
    viewpoint_level: NDArray[np.float64],
    s_lo: float,
    s_hi: float,
    h_max: float,
    stride: int = 1,
    thresholds_of: FaceConfig | None = None,
) -> Evidence:
    """Ray samples whose crossings fall in [s_lo, s_hi] × [0, h_max] of the face; of a depth
    image, the pixels of every ``stride``-th row and column. With ``thresholds_of``, the
    compiled gather of a depth image also gives each sample's inlier threshold under that
    config and their median (``Evidence.thresholds``, as ``detector._sample_thresholds``
    computes them) in the same pass; elsewhere they are left to the caller."""
    frame, lf = cache.frame, cache.lf
    if frame.organized:
        assert frame.depth is not None and frame.rays is not None
        intr = frame.intrinsics
        assert intr is not None
        if _k.HAVE_NUMBA and not intr.is_distorted:
            # The rectangle's projection and its rows' column bounds in one compiled call.
            n0, n1 = face.normal.tolist()
            o0, o1 = face.origin_ab.tolist()
            status, r0, r1, c0, c1, row_lo, row_hi = _k.face_roi(
                n0, n1, o0, o1, float(face.reference), float(s_lo), float(s_hi),
                float(h_max), lf.rows, float(lf.offset), float(intr.fx), float(intr.fy),
                float(intr.cx), float(intr.cy), int(intr.width), int(intr.height), 2,
            )  # fmt: skip
            roi = None if status == 0 else (r0, r1, c0, c1)
            uv = None
        else:
            corners = np.array(
                [face.point(s, h) for s in (s_lo, s_hi) for h in (-0.02, h_max)],
                dtype=np.float64,
            )
            roi, uv = _project_roi(frame, lf, corners, pad=2)
            row_lo = row_hi = None
        if roi is None:
            empty = np.empty(0, np.float32)
            return Evidence(empty, empty, empty, empty, np.empty((0, 3), np.float32), None)
        r0, r1, c0, c1 = roi
        if _k.HAVE_NUMBA:
            # A pixel's ray crosses the face rectangle where its centre lies in the
            # rectangle's projection (a convex quadrilateral): scan each row over that only
            # (padded; ~2/3 of the bounding rectangle's pixels on a d435 frame). face_roi
            # gave those bounds already for an undistorted camera.
            if row_lo is None and uv is not None:
                u, v = uv
                order = [0, 1, 3, 2]  # corners (s_lo, lo), (s_lo, hi), (s_hi, lo), (s_hi, hi)
                row_lo, row_hi = _k.quad_row_bounds(u[order], v[order], r0, r1, 2)
            elif row_lo is None:
                row_lo = np.full(r1 - r0, c0, np.int64)
                row_hi = np.full(r1 - r0, c1, np.int64)
            M = lf.columns
            rx, ry = frame.slopes()
            fc = thresholds_of
            s, h, d, g, lv, miss, t, t_med = _k.gather_crossings(
                frame.depth,
                rx,
                ry,
                r0,
                r1,
                c0,
                c1,
                stride,
                row_lo,
                row_hi,
                M,
                float(lf.offset),
                FAR_M,
                *face.kernel_args(viewpoint_level),
                float(s_lo),
                float(s_hi),
                float(h_max),
                float(fc.inlier_m) if fc is not None else 0.0,
                float(fc.inlier_quadratic) if fc is not None else 0.0,
                float(fc.inlier_max_m) if fc is not None else 0.0,
            )
            return Evidence(s, h, d, g, lv, miss, None if fc is None else (t, float(t_med)))
        z = frame.depth[r0:r1:stride, c0:c1:stride].ravel()
        ray = frame.rays[r0:r1:stride, c0:c1:stride].reshape(-1, 2)
        missing = z <= 0
        zz = np.where(missing, np.float32(FAR_M), z)
        pts = np.stack([ray[:, 0] * zz, ray[:, 1] * zz, zz], axis=1)
        level = lf.to_level(pts)
        rng = zz * np.sqrt(ray[:, 0] ** 2 + ray[:, 1] ** 2 + 1.0)
    else:
        level, rng = cache.cloud()
        missing = None
    ev = ray_crossings(level, rng, viewpoint_level, face, missing)
    keep = (ev.s >= s_lo) & (ev.s <= s_hi) & (ev.h >= -0.02) & (ev.h <= h_max)
    return ev.subset(keep)
