"""The palletpose candidate pipeline written with Open3D's operations: the speed reference.

    OMP_NUM_THREADS=1 python benchmarks/open3d_reference.py [--preset d435] [--frames 20]

Stages, each timed like the detector's ``timings_ms`` (same names, same parameters as the
detector's defaults, read from a :class:`~palletpose.config.DetectorConfig`):

- ``points``: ``PointCloud.create_from_depth_image`` at the detector's pixel stride;
- ``floor``: ``segment_plane`` on a random sample of the lower image rows (as many points as
  the detector's floor RANSAC draws from), the normal turned to face the camera;
- ``band``: heights above that plane (numpy), kept between the band limits, a new cloud;
- ``voxels``: ``voxel_down_sample(0.02)``;
- ``clusters``: ``cluster_dbscan(eps=0.04, min_points=3)``, then the detector's size and
  extent gates;
- ``outliers``: ``remove_statistical_outlier(8, 2.5)`` per cluster;
- ``face_ransac``: ``segment_plane`` per cluster, up to ``max_planes`` near-vertical planes.

Two variants: ``matched`` (above: the detector's stride and floor sample, like for like; the
headline ratio) and ``plain`` (every pixel back-projected, the floor fitted on all lower-row
points: Open3D as one would first write it).

It stops there: there is no template matching, evidence or pose refit in Open3D to compare
with, so comparing its time with the detector's whole ``detect`` call *favours Open3D*.
It produces no poses. ``palletpose bench`` also reports it *completed*, frame by frame, with
the detector's own numpy path: with the missing stages (evidence, template, pose;
``palletpose.bench.numpy_stage_times``), and *whole* with every part of the pipeline it
leaves out (those stages, the floor's refinement from its RANSAC seeds, which
``segment_plane`` does not do, and the glue between stages;
``palletpose.bench.numpy_completion_times``): the whole pipeline as Open3D and numpy would
run it, like for like.
Open3D is an optional extra: ``pip install open3d-cpu`` (on Debian it
needs ``apt-get install -y libusb-1.0-0``). Set ``OMP_NUM_THREADS=1`` before Open3D is
imported; :class:`Open3DReference` also calls ``open3d.utility.set_max_threads(1)``.
"""

from __future__ import annotations

import os

if __name__ == "__main__":  # one thread, set before numpy's BLAS and Open3D's OpenMP load
    for _k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_k, "1")

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "INSTALL_HINT",
    "STAGES",
    "Open3DReference",
    "ReferenceParams",
    "ReferenceResult",
    "available",
    "open3d_version",
]

STAGES = ("points", "floor", "band", "voxels", "clusters", "outliers", "face_ransac")
INSTALL_HINT = (
    "pip install 'palletpose[bench]'  (or: pip install open3d-cpu; on Debian/Ubuntu it needs "
    "apt-get install -y libusb-1.0-0)"
)


def available() -> tuple[bool, str]:
    """Whether ``import open3d`` works here, and if not, why."""
    try:
        import open3d  # noqa: F401
    except (ImportError, OSError) as e:  # OSError: a missing shared library (libusb)
        return False, f"{type(e).__name__}: {e}"
    return True, ""


def open3d_version() -> str | None:
    try:
        import open3d

        return str(open3d.__version__)
    except (ImportError, OSError):
        return None


@dataclass(frozen=True)
class ReferenceParams:
    """The detector's default parameters, as far as Open3D's operations take them.

    ``matched`` (the default) uses the detector's pixel stride and floor sample size: the
    like-for-like comparison. :meth:`plain` is what one writes with Open3D out of the box:
    every pixel back-projected and the floor plane fitted on all lower-row points.
    """

    variant: str = "matched"
    stride: int = 2
    depth_min_m: float = 0.3
    depth_max_m: float = 6.0
    floor_lower_fraction: float = 0.6
    floor_sample_points: int = 3000  # 0: fit the floor on every lower-row point
    floor_inlier_m: float = 0.03  # detector: 2 cm at 1 m growing with range; 3 cm fixed here
    floor_iterations: int = 64
    band_min_m: float = 0.01
    band_max_m: float = 0.20
    voxel_m: float = 0.02
    dbscan_eps_m: float = 0.04
    # Two neighbours within eps seed a cluster: drops isolated specks as the detector's
    # min_voxels gate would, and is the usual setting for DBSCAN on voxel centres.
    dbscan_min_points: int = 3
    min_voxels: int = 8
    max_voxels: int = 20000
    min_extent_m: float = 0.25
    outlier_neighbours: int = 8
    outlier_std_ratio: float = 2.5
    face_inlier_m: float = 0.02
    face_iterations: int = 96
    face_min_inliers: int = 12
    face_max_planes: int = 3
    face_max_tilt_deg: float = 20.0

    @classmethod
    def plain(cls, cfg: Any) -> ReferenceParams:
        """Full resolution, floor RANSAC over all lower-row points, else as ``cfg``."""
        return replace(
            cls.from_detector_config(cfg), variant="plain", stride=1, floor_sample_points=0
        )

    @classmethod
    def from_detector_config(cls, cfg: Any) -> ReferenceParams:
        """The parameters of a :class:`~palletpose.config.DetectorConfig`."""
        return cls(
            stride=int(cfg.points.detect_stride),
            depth_min_m=float(cfg.points.depth_min_m),
            depth_max_m=float(cfg.points.depth_max_m),
            floor_lower_fraction=float(cfg.floor.lower_fraction),
            floor_sample_points=int(cfg.floor.sample_points),
            floor_iterations=int(cfg.floor.iterations),
            band_min_m=float(cfg.band.min_m),
            band_max_m=float(cfg.band.max_m),
            voxel_m=float(cfg.cluster.voxel_m),
            dbscan_eps_m=float(cfg.cluster.tolerance_m),
            min_voxels=int(cfg.cluster.min_voxels),
            max_voxels=int(cfg.cluster.max_voxels),
            min_extent_m=float(cfg.cluster.min_extent_m),
            outlier_neighbours=int(cfg.outliers.neighbours),
            outlier_std_ratio=float(cfg.outliers.std_ratio),
            face_inlier_m=float(cfg.face.inlier_m),
            face_iterations=int(cfg.face.iterations),
            face_min_inliers=int(cfg.face.min_inliers),
            face_max_planes=int(cfg.face.max_planes),
        )


@dataclass
class ReferenceResult:
    """Per-stage times (ms) and what each stage produced, to show the work was comparable."""

    timings_ms: dict[str, float]
    points: int = 0
    band_points: int = 0
    voxels: int = 0
    clusters: int = 0
    faces: int = 0
    floor_found: bool = False
    face_planes: list[NDArray[np.float64]] = field(default_factory=list)


class Open3DReference:
    """Runs the reference pipeline on depth images; one instance serves a whole frame set."""

    def __init__(self, params: ReferenceParams | None = None, seed: int = 0) -> None:
        import open3d as o3d

        self.o3d = o3d
        self.params = params or ReferenceParams()
        self.seed = seed
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        # Single thread: the comparison is one core against one core.
        if hasattr(o3d.utility, "set_max_threads"):
            o3d.utility.set_max_threads(1)
        self._intrinsics: dict[tuple[Any, ...], Any] = {}

    @property
    def threads(self) -> int | None:
        u = self.o3d.utility
        return int(u.get_max_threads()) if hasattr(u, "get_max_threads") else None

    def _pinhole(self, intr: Any) -> Any:
        key = (intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
        cam = self._intrinsics.get(key)
        if cam is None:
            cam = self.o3d.camera.PinholeCameraIntrinsic(*key)
            self._intrinsics[key] = cam
        return cam

    def run(self, depth: NDArray[np.float32], intrinsics: Any) -> ReferenceResult:
        """One frame: ``depth`` in metres (0 = no return), ``intrinsics`` a CameraIntrinsics."""
        o3d, p = self.o3d, self.params
        ms: dict[str, float] = {}
        out = ReferenceResult(ms)
        o3d.utility.random.seed(self.seed)  # the same RANSAC draws every time a frame is run
        rng = np.random.default_rng(self.seed)
        t_all = time.perf_counter()

        t = time.perf_counter()
        image = o3d.geometry.Image(np.ascontiguousarray(depth, dtype=np.float32))
        cloud = o3d.geometry.PointCloud.create_from_depth_image(
            image,
            self._pinhole(intrinsics),
            depth_scale=1.0,
            depth_trunc=p.depth_max_m,
            stride=p.stride,
        )
        pts = np.asarray(cloud.points)
        pts = pts[pts[:, 2] >= p.depth_min_m]
        out.points = len(pts)
        ms["points"] = _since(t)

        t = time.perf_counter()
        # Lower image rows: v >= v0 <=> y / z >= (v0 - cy) / fy in the optical frame.
        v0 = intrinsics.height * (1.0 - p.floor_lower_fraction)
        low = pts[pts[:, 1] >= pts[:, 2] * ((v0 - intrinsics.cy) / intrinsics.fy)]
        if 0 < p.floor_sample_points < len(low):
            low = low[rng.choice(len(low), p.floor_sample_points, replace=False)]
        plane = None
        if len(low) >= 3:
            floor_cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(low))
            model, _inl = floor_cloud.segment_plane(p.floor_inlier_m, 3, p.floor_iterations)
            plane = np.asarray(model, dtype=np.float64).ravel()
            if plane[3] < 0:  # normal toward the camera: heights above the floor are positive
                plane = -plane
        ms["floor"] = _since(t)
        if plane is None or len(pts) == 0:
            return self._finish(out, t_all)
        out.floor_found = True

        t = time.perf_counter()
        h = pts @ plane[:3] + plane[3]
        band = pts[(h >= p.band_min_m) & (h <= p.band_max_m)]
        band_cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(band))
        out.band_points = len(band)
        ms["band"] = _since(t)

        t = time.perf_counter()
        vox = band_cloud.voxel_down_sample(p.voxel_m)
        out.voxels = len(vox.points)
        ms["voxels"] = _since(t)

        t = time.perf_counter()
        clusters: list[Any] = []
        if out.voxels:
            labels = np.asarray(vox.cluster_dbscan(p.dbscan_eps_m, p.dbscan_min_points))
            vpts = np.asarray(vox.points)
            up = plane[:3]
            for k in range(int(labels.max()) + 1 if len(labels) else 0):
                idx = np.flatnonzero(labels == k)
                if not p.min_voxels <= len(idx) <= p.max_voxels:
                    continue
                c = vpts[idx]
                flat = c - np.outer(c @ up, up)  # extent on the floor plane
                if float(np.ptp(flat, axis=0).max()) < p.min_extent_m:
                    continue
                clusters.append(vox.select_by_index(idx.tolist()))
        out.clusters = len(clusters)
        ms["clusters"] = _since(t)

        ms["outliers"] = 0.0
        ms["face_ransac"] = 0.0
        max_dot = float(np.sin(np.radians(p.face_max_tilt_deg)))
        for cl in clusters:
            t = time.perf_counter()
            kept, _ind = cl.remove_statistical_outlier(p.outlier_neighbours, p.outlier_std_ratio)
            ms["outliers"] += _since(t)
            t = time.perf_counter()
            rest = kept
            for _ in range(p.face_max_planes):
                if len(rest.points) < p.face_min_inliers:
                    break
                model, inl = rest.segment_plane(p.face_inlier_m, 3, p.face_iterations)
                if len(inl) < p.face_min_inliers:
                    break
                n = np.asarray(model, dtype=np.float64).ravel()
                if abs(float(n[:3] @ plane[:3])) <= max_dot:  # a vertical face, not the top
                    out.face_planes.append(n)
                rest = rest.select_by_index(inl, invert=True)
            ms["face_ransac"] += _since(t)
        out.faces = len(out.face_planes)
        return self._finish(out, t_all)

    @staticmethod
    def _finish(out: ReferenceResult, t_all: float) -> ReferenceResult:
        for s in STAGES:
            out.timings_ms.setdefault(s, 0.0)
        out.timings_ms["total"] = _since(t_all)
        return out


def _since(t: float) -> float:
    return 1000.0 * (time.perf_counter() - t)


def main() -> None:
    """Time the reference alone on a few benchmark frames (the comparison lives in
    ``palletpose bench``)."""
    import argparse
    import statistics

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--preset", default="d435")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--plain", action="store_true", help="the full-resolution variant")
    args = ap.parse_args()
    ok, why = available()
    if not ok:
        raise SystemExit(f"open3d is not importable ({why}); install it with: {INSTALL_HINT}")
    from palletpose.bench import prepare_frames
    from palletpose.config import DetectorConfig

    fs = prepare_frames(args.preset, args.frames)
    cfg = DetectorConfig()
    make = ReferenceParams.plain if args.plain else ReferenceParams.from_detector_config
    ref = Open3DReference(make(cfg))
    totals = []
    for f in fs.frames:
        r = ref.run(f.depth.depth, f.depth.intrinsics)
        totals.append(r.timings_ms["total"])
        print(
            f"{r.timings_ms['total']:8.2f} ms  points {r.points:6d}  band {r.band_points:6d}  "
            f"voxels {r.voxels:5d}  clusters {r.clusters:2d}  faces {r.faces:2d}"
        )
    print(f"median {statistics.median(totals):.2f} ms over {len(totals)} frames")


if __name__ == "__main__":
    main()
