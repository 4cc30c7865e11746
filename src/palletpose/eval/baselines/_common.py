"""Shared steps of the baselines: floor, height band, the largest vertical plane, a Detection.

The baselines reuse core's public floor and band helpers (read-only) so that they differ
from palletpose in what they do with the band, not in how the floor is found.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from palletpose.config import DetectorConfig
from palletpose.core.band import BandPoints, LevelFrame, band_points, level_frame
from palletpose.core.floor import FloorFitError, estimate_floor
from palletpose.core.points import prepare_frame
from palletpose.geometry import yaw_deg_of
from palletpose.types import DepthFrame, Detection, DetectionResult, FloorEstimate, Rejection

__all__ = [
    "BandView",
    "VerticalPlane",
    "band_view",
    "fit_vertical_plane",
    "make_detection",
    "result",
    "runs_of",
]

F64 = NDArray[np.float64]


@dataclass
class BandView:
    """A frame's band points in level coordinates with the floor and the level frame."""

    floor: FloorEstimate
    lf: LevelFrame
    band: BandPoints
    viewpoint: F64  # level coordinates of the sensor
    forward: F64


@dataclass
class VerticalPlane:
    """A vertical plane ``normal · (a, b) + offset = 0`` (normal towards the sensor)."""

    normal: F64
    offset: float
    inliers: NDArray[np.intp]

    @property
    def lateral(self) -> F64:
        return np.array([self.normal[1], -self.normal[0]])


def band_view(frame: DepthFrame, config: DetectorConfig) -> BandView | str:
    """The band of ``frame``, or the reason there is none."""
    prep = prepare_frame(frame, config.points)
    if not prep.has_valid(3):
        return "frame holds no valid depth"
    try:
        floor, noise = estimate_floor(prep, config.floor)
    except FloorFitError as e:
        return str(e)
    lf = level_frame(floor, prep.forward)
    band = band_points(prep, floor, noise, lf, config.points, config.band)
    vp = lf.to_level(prep.viewpoint[None, :].astype(np.float64))[0]
    return BandView(floor, lf, band, vp, prep.forward)


def _lsq_line(ab: NDArray, toward: F64) -> tuple[F64, float]:
    c = ab.mean(axis=0)
    d = ab - c
    _, vecs = np.linalg.eigh(d.T @ d)
    n = vecs[:, 0]
    if n @ (toward - c) < 0:
        n = -n
    return n, float(-n @ c)


def fit_vertical_plane(
    ab: NDArray,
    rng: NDArray,
    viewpoint_ab: F64,
    gen: np.random.Generator,
    *,
    iterations: int = 200,
    inlier_m: float = 0.02,
    inlier_quadratic: float = 0.00417,
    inlier_max_m: float = 0.08,
    max_angle_deg: float = 60.0,
    min_inliers: int = 30,
) -> VerticalPlane | None:
    """RANSAC the vertical plane with the most band points (a line in the floor plane).

    The inlier distance grows with range like stereo noise, ``clip(0.02 + 0.00417 z², ...)``,
    the thesis's values.
    """
    ab = np.asarray(ab, dtype=np.float64)
    n_pts = len(ab)
    if n_pts < min_inliers:
        return None
    thr = np.clip(
        inlier_m + inlier_quadratic * np.asarray(rng, np.float64) ** 2, inlier_m, inlier_max_m
    )
    i = gen.integers(0, n_pts, iterations)
    j = gen.integers(0, n_pts, iterations)
    d = ab[j] - ab[i]
    length = np.linalg.norm(d, axis=1)
    ok = length >= 0.1
    if not ok.any():
        return None
    d = d[ok] / length[ok, None]
    p = ab[i[ok]]
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    to_view = viewpoint_ab - p
    to_view /= np.linalg.norm(to_view, axis=1, keepdims=True) + 1e-12
    s = np.sign(np.einsum("ij,ij->i", n, to_view))
    n *= np.where(s == 0, 1.0, s)[:, None]
    gate = np.einsum("ij,ij->i", n, to_view) >= np.cos(np.radians(max_angle_deg))
    if not gate.any():
        return None
    n, p = n[gate], p[gate]
    off = -np.einsum("ij,ij->i", n, p)
    # Score hypotheses on a subsample to bound the cost, then refine on all points.
    sub = np.arange(n_pts) if n_pts <= 4000 else gen.choice(n_pts, 4000, replace=False)
    counts = (np.abs(ab[sub] @ n.T + off) <= thr[sub, None]).sum(axis=0)
    best = int(np.argmax(counts))
    normal, offset = n[best], float(off[best])
    mask = np.abs(ab @ normal + offset) <= thr
    for _ in range(2):
        if mask.sum() < 3:
            return None
        normal, offset = _lsq_line(ab[mask], viewpoint_ab)
        mask = np.abs(ab @ normal + offset) <= thr
    if mask.sum() < min_inliers:
        return None
    return VerticalPlane(normal, offset, np.flatnonzero(mask))


def make_detection(
    view: BandView,
    plane: VerticalPlane,
    s_center: float,
    h_center: float,
    origin_ab: F64,
    width: float,
    score: float,
    diagnostics: dict,
) -> Detection:
    """A generic (type-less) Detection of the face centred at lateral ``s_center`` and
    height ``h_center`` above the floor on ``plane``."""
    lf = view.lf
    n = plane.normal
    c_ab = origin_ab + plane.lateral * s_center
    c = lf.from_level(np.array([[c_ab[0], c_ab[1], h_center]]))[0]
    x = lf.dir_from_level(np.array([-n[0], -n[1], 0.0]))
    z = lf.dir_from_level(np.array([0.0, 0.0, 1.0]))
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, c
    return Detection(
        pallet_type="generic",
        face="face",
        score=float(score),
        face_center=c,
        face_normal=-x,
        floor_normal=z,
        yaw_deg=yaw_deg_of(x, z, view.forward),
        face_width_m=float(width),
        T_camera_pallet=T,
        pockets=np.zeros((0, 3)),
        diagnostics=diagnostics,
    )


def result(
    dets: list[Detection], reason: str | None, floor: FloorEstimate | None, t0: float
) -> DetectionResult:
    rej = [Rejection("baseline", reason)] if reason else []
    return DetectionResult(dets, rej, floor, {"total": 1000.0 * (time.perf_counter() - t0)})


def runs_of(occupied: NDArray[np.bool_], max_gap: int) -> list[tuple[int, int]]:
    """Runs [start, stop) of True bins, bridging gaps of at most ``max_gap`` empty bins."""
    idx = np.flatnonzero(occupied)
    if idx.size == 0:
        return []
    out = []
    start = prev = int(idx[0])
    for k in idx[1:]:
        k = int(k)
        if k - prev - 1 > max_gap:
            out.append((start, prev + 1))
            start = k
        prev = k
    out.append((start, prev + 1))
    return out
