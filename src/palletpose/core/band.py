"""Stages 2b–3: height band above the floor, range pass-through, voxel downsample.

Points are expressed in a *level frame* built from the floor: ``a`` forward (the viewing
direction projected on the floor), ``b`` to the left, ``h`` height above the floor. The band
keeps heights within [min, max] above each reference surface (the floor, rack beams), with
the lower edge raised where the measured floor noise would leak floor points into it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from palletpose.config import BandConfig, ClusterConfig, PointsConfig
from palletpose.core import _kernels as _k
from palletpose.core.floor import FloorNoise
from palletpose.core.points import PreparedFrame, ray_row_bounds, ray_table
from palletpose.geometry import cross3
from palletpose.types import FloorEstimate

__all__ = [
    "BandPoints",
    "LevelFrame",
    "VoxelSet",
    "band_points",
    "level_frame",
    "level_frame_at",
    "voxelize",
]

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]


@dataclass(frozen=True)
class LevelFrame:
    """Floor-aligned axes in the input frame: forward ``e_a``, left ``e_b``, up ``e_h``."""

    e_a: F64
    e_b: F64
    e_h: F64
    offset: float  # height = e_h · p + offset

    # The axes as matrices, built once per frame (every candidate transforms a few points).
    @cached_property
    def _rows(self) -> F64:
        # np.stack's values, without its set-up cost (a few microseconds, every frame).
        return np.array((self.e_a, self.e_b, self.e_h))

    @property
    def rows(self) -> F64:
        """The axes as the rows of a 3×3 matrix: ``(q - offset ê_h) @ rows`` is level point
        ``q`` in the input frame."""
        return self._rows

    @cached_property
    def columns(self) -> F64:
        """The axes as the columns of a 3×3 matrix: ``p @ columns`` (plus the offset on the
        third) is ``p`` in level coordinates."""
        return np.ascontiguousarray(self._rows.T)

    @cached_property
    def _cols(self) -> dict[np.dtype, NDArray]:
        return {}

    def to_level(self, p: NDArray) -> NDArray:
        M = self._cols.get(p.dtype)
        if M is None:
            M = self._cols[p.dtype] = self.columns.astype(p.dtype)
        out = p @ M
        out[:, 2] += p.dtype.type(self.offset)
        return out

    def from_level(self, q: NDArray) -> NDArray:
        q2 = np.array(q, dtype=np.float64)  # a copy
        q2[..., 2] -= self.offset
        return q2 @ self._rows

    def point_from_level(self, q: NDArray) -> tuple[float, float, float]:
        """:meth:`from_level` of one point, as three floats."""
        if _k.HAVE_NUMBA:
            x, y, z = _k.point_from_level(
                np.asarray(q, dtype=np.float64).reshape(3), self._rows, float(self.offset)
            )
            return float(x), float(y), float(z)
        p = self.from_level(np.asarray(q)[None])[0]
        return float(p[0]), float(p[1]), float(p[2])

    def dir_from_level(self, v: NDArray) -> NDArray:
        return np.asarray(v, dtype=np.float64) @ self._rows


def level_frame_at(floor: FloorEstimate, forward: F64, viewpoint: F64) -> tuple[LevelFrame, F64]:
    """:func:`level_frame` and the ``viewpoint`` in its level coordinates (``to_level``): in
    one compiled call where numba is (the same values; numpy's calls on 3-vectors cost
    ~30 us a frame)."""
    if _k.HAVE_NUMBA:
        e_a, e_b, e_h, vp = _k.level_axes(
            np.asarray(floor.normal, dtype=np.float64),
            np.asarray(forward, dtype=np.float64),
            np.asarray(viewpoint, dtype=np.float64),
            float(floor.offset),
        )
        return LevelFrame(e_a, e_b, e_h, float(floor.offset)), vp
    lf = level_frame(floor, forward)
    return lf, lf.to_level(np.asarray(viewpoint, dtype=np.float64)[None, :])[0]


def level_frame(floor: FloorEstimate, forward: F64) -> LevelFrame:
    up = floor.normal / np.linalg.norm(floor.normal)
    f = forward - up * (forward @ up)
    if np.linalg.norm(f) < 1e-6:  # looking straight down: any horizontal axis will do
        f = cross3(up, [1.0, 0.0, 0.0])
        if np.linalg.norm(f) < 1e-6:
            f = cross3(up, [0.0, 1.0, 0.0])
    f = f / np.linalg.norm(f)
    left = cross3(up, f)
    return LevelFrame(f, left, up, float(floor.offset))


@dataclass
class BandPoints:
    """Points in the height band: level coordinates, range, and pixel indices if organized."""

    level: F32  # N×3 (a, b, h)
    rng: F32  # range from the viewpoint
    rows: NDArray[np.intp] | None
    cols: NDArray[np.intp] | None
    reference: NDArray[np.float32]  # the reference height each point's band belongs to


def band_points(
    frame: PreparedFrame,
    floor: FloorEstimate,
    noise: FloorNoise,
    lf: LevelFrame,
    points_cfg: PointsConfig,
    band_cfg: BandConfig,
) -> BandPoints:
    """Select the band points of the detection pass (strided pixels for organized frames)."""
    refs = np.asarray(band_cfg.reference_heights_m, dtype=np.float32)
    if frame.organized and _k.HAVE_NUMBA:
        assert frame.depth is not None and frame.rays is not None
        M = lf.columns
        if frame.intrinsics is not None and frame.rays is ray_table(frame.intrinsics):
            row_bounds = ray_row_bounds(frame.intrinsics)
        else:  # rays of unknown origin: no row is skipped
            row_bounds = np.tile([-1e30, 1e30, -1e30, 1e30], (frame.depth.shape[0], 1))
        level, rng, rows, cols = _k.band_select(
            frame.depth,
            *frame.slopes(),
            row_bounds,
            points_cfg.detect_stride,
            M,
            float(lf.offset),
            float(points_cfg.depth_min_m),
            float(points_cfg.depth_max_m),
            float(refs.min() + band_cfg.min_m),
            float(refs.max() + band_cfg.max_m),
        )
        hh = level[:, 2]
        return _per_reference(level, rng, rows, cols, hh, refs, noise, band_cfg)
    if frame.organized:
        assert frame.depth is not None and frame.rays is not None
        s = points_cfg.detect_stride
        z = frame.depth[::s, ::s]
        rays = frame.rays[::s, ::s]
        # height = z * (n · ray) + offset, without back-projecting every pixel.
        n = lf.e_h.astype(np.float32)
        k = rays[..., 0] * n[0] + rays[..., 1] * n[1] + n[2]
        h = z * k + np.float32(lf.offset)
        ok = (z >= points_cfg.depth_min_m) & (z <= points_cfg.depth_max_m)
        lo_all = refs.min() + band_cfg.min_m
        hi_all = refs.max() + band_cfg.max_m
        ok &= (h >= lo_all) & (h <= hi_all)
        rr, cc = np.nonzero(ok)
        zz = z[rr, cc]
        hh = h[rr, cc]
        r = rays[rr, cc]
        pts = np.stack([r[:, 0] * zz, r[:, 1] * zz, zz], axis=1)
        rows, cols = rr * s, cc * s
        rng = zz * np.sqrt(r[:, 0] ** 2 + r[:, 1] ** 2 + 1.0)
    else:
        assert frame.points is not None
        pts = frame.points
        d = pts - frame.viewpoint.astype(np.float32)
        depth_along = d @ frame.forward.astype(np.float32)
        hh = pts @ lf.e_h.astype(np.float32) + np.float32(lf.offset)
        ok = (depth_along >= points_cfg.depth_min_m) & (depth_along <= points_cfg.depth_max_m)
        ok &= (hh >= refs.min() + band_cfg.min_m) & (hh <= refs.max() + band_cfg.max_m)
        pts = pts[ok]
        hh = hh[ok]
        rng = np.linalg.norm(d[ok], axis=1)
        rows = cols = None
    level = lf.to_level(pts.astype(np.float32))
    return _per_reference(level, rng, rows, cols, hh, refs, noise, band_cfg)


def _per_reference(level, rng, rows, cols, hh, refs, noise, band_cfg) -> BandPoints:
    # Per-reference band with the noise-raised lower edge.
    f32 = np.float32
    if _k.HAVE_NUMBA and hh.dtype == f32 and rng.dtype == f32:
        # The same float32 arithmetic numpy does below (FloorNoise's Python floats meet
        # float32 arrays).
        ref_of = _k.band_keep(
            # contiguous always: a column view of one or no rows would be, and would compile
            # a second signature mid-stream (~0.2 s, the first time after an install)
            np.ascontiguousarray(hh),
            rng,
            refs,
            f32(noise.c0),
            f32(noise.c2),
            f32(band_cfg.noise_margin_sigma),
            f32(band_cfg.min_m),
            f32(band_cfg.max_m),
        )
        if rows is not None and cols is not None and level.flags.c_contiguous:
            return BandPoints(*_k.band_compact(level, rng, rows, cols, ref_of))
        keep = ~np.isnan(ref_of)
        return BandPoints(
            level=level[keep],
            rng=rng[keep],
            rows=None if rows is None else rows[keep],
            cols=None if cols is None else cols[keep],
            reference=ref_of[keep],
        )
    lo_edge = np.maximum(
        band_cfg.min_m, band_cfg.noise_margin_sigma * noise.sigma(rng).astype(np.float32)
    ).astype(np.float32)
    ref_of = np.full(len(hh), np.nan, dtype=np.float32)
    for ref in refs:
        rel = hh - ref
        m = (rel >= lo_edge) & (rel <= band_cfg.max_m) & np.isnan(ref_of)
        ref_of[m] = ref
    keep = ~np.isnan(ref_of)
    return BandPoints(
        level=level[keep],
        rng=rng[keep].astype(np.float32),
        rows=None if rows is None else rows[keep],
        cols=None if cols is None else cols[keep],
        reference=ref_of[keep],
    )


@dataclass
class VoxelSet:
    """Voxel centroids (level coordinates) with point counts and the voxel of each point."""

    centroid: F32  # V×3
    count: NDArray[np.int64]
    point_voxel: NDArray[np.intp]  # N, index into voxels
    reference: NDArray[np.float32]  # V, band reference of each voxel


def voxelize(band: BandPoints, config: ClusterConfig) -> VoxelSet:
    """Downsample to ``voxel_m`` voxels with integer keys (centroid of each voxel's points)."""
    q = band.level
    if len(q) == 0:
        return VoxelSet(
            np.empty((0, 3), np.float32),
            np.empty(0, np.int64),
            np.empty(0, np.intp),
            np.empty(0, np.float32),
        )
    if _k.HAVE_NUMBA and q.dtype == np.float32 and band.reference.dtype == np.float32:
        q = np.ascontiguousarray(q)
        key = _k.voxel_keys(q, np.float32(config.voxel_m))
        # Any order of equal keys gives the same voxels (sums in point order).
        cent, count, inv, ref = _k.voxel_reduce(q, key, _k.radix_order(key), band.reference)
        return VoxelSet(cent, count, inv, ref)
    ijk = np.floor(q / np.float32(config.voxel_m)).astype(np.int64)
    ijk -= ijk.min(axis=0)
    dims = ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    uniq, inv = np.unique(key, return_inverse=True)
    count = np.bincount(inv, minlength=len(uniq))
    cent = np.empty((len(uniq), 3), dtype=np.float32)
    for d in range(3):
        cent[:, d] = np.bincount(inv, weights=q[:, d], minlength=len(uniq)) / count
    ref = np.zeros(len(uniq), dtype=np.float32)
    ref[inv] = band.reference
    return VoxelSet(cent, count, inv.astype(np.intp), ref)
