"""The tracked floor (``floor.track``): refined from the previous frame's, or fitted afresh
with the reason when that floor no longer holds."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from conftest import Case, match, render_case

from palletpose.bench import bench_scenario
from palletpose.config import DetectorConfig, FloorConfig, PointsConfig
from palletpose.core.detector import PalletDetector
from palletpose.core.floor import TrackLost, estimate_floor, track_floor
from palletpose.core.points import prepare_frame
from palletpose.io.base import FrameItem
from palletpose.pipeline import DetectionPipeline
from palletpose.sim import get_sensor
from palletpose.sim.trajectory import approach_frames


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))


def _prepared(case: Case, seed: int = 0):
    frame = render_case(case, noise="default", seed=seed)
    return frame, prepare_frame(frame.to_depth_frame(mount=False), PointsConfig())


def test_tracked_floor_follows_the_camera_to_the_next_frame():
    # The previous frame's camera was 3 cm lower and pitched 1° less: its fitted floor is
    # the prior for the next frame.
    _, prev = _prepared(Case("epal", "short", 2.2, 0.0, 5.0, 0.47, 9.0), seed=1)
    prior, _ = estimate_floor(prev, FloorConfig())
    frame, prep = _prepared(Case("epal", "short", 2.0, 0.0, 5.0, 0.5, 10.0), seed=2)
    got = track_floor(prep, FloorConfig(), prior)
    assert not isinstance(got, str), got
    floor, noise = got
    assert floor.source == "tracked"
    assert _angle_deg(floor.normal, frame.T_world_camera[2, :3]) < 0.3
    assert floor.camera_height_m == pytest.approx(0.5, abs=0.005)
    assert floor.pitch_deg == pytest.approx(10.0, abs=0.3)
    assert floor.inliers >= FloorConfig().min_inliers and noise.sigma(2.0) > 0


def test_tracked_floor_names_why_the_previous_floor_does_not_hold():
    _, prep = _prepared(Case("epal", "short", 2.0, 0.0, 0.0, 0.5, 10.0))
    fitted, _ = estimate_floor(prep, FloorConfig())
    # A prior 20 cm off: its refinement finds too little floor near it, or a height jump.
    off = replace(fitted, offset=fitted.offset - 0.2, camera_height_m=fitted.camera_height_m - 0.2)
    lost = track_floor(prep, FloorConfig(), off)
    assert isinstance(lost, TrackLost)
    assert lost.reason.startswith(("camera height moved", "0 floor inliers"))
    # A strict step limit turns a small tilt between frames into a fresh fit.
    tilted = replace(fitted, normal=_rotate_x(fitted.normal, 1.0))
    lost = track_floor(prep, FloorConfig(track_max_step_deg=0.2), tilted)
    assert isinstance(lost, TrackLost) and not lost.out_of_view
    assert lost.reason.startswith("floor tilted") and lost.reason.endswith("(max 0.2)")
    # No depth in the lower rows, where the floor is sampled: out of view.
    lost = track_floor(_floorless(prep), FloorConfig(), fitted)
    assert lost == TrackLost("only 0 floor samples (need 200)", True)


def _floorless(prep: Any) -> Any:
    depth = prep.depth.copy()
    depth[int(0.35 * depth.shape[0]) :] = 0.0
    return replace(prep, depth=depth)


def _rotate_x(v: np.ndarray, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ v


def _approach(n: int, seed: int = 2) -> list[Any]:
    # The benchmark's scene (one pallet among clutter) along an approach to docking distance.
    return list(approach_frames(bench_scenario(), None, seed, get_sensor("d435"), n=n))


def test_detector_tracks_the_floor_along_an_approach_and_finds_the_pallet():
    frames = _approach(6)
    cfg = DetectorConfig()
    cfg.floor.track = True
    det = PalletDetector(cfg)
    sources, errors = [], []
    for f in frames:
        r = det.detect(f.to_depth_frame(mount=False))
        assert r.floor is not None
        sources.append(r.floor.source)
        n_true = f.T_world_camera[2, :3]
        assert _angle_deg(r.floor.normal, n_true) < 0.5
        assert r.floor.camera_height_m == pytest.approx(f.T_world_camera[2, 3], abs=0.01)
        for g in f.gt:
            if g.get("scored", True):
                d = match(r, g)
                assert d is not None, f"frame {f.index}: pallet not found"
                errors.append(float(np.linalg.norm(d.face_center - g["face_center"])))
    assert sources == ["fitted"] + ["tracked"] * (len(frames) - 1)
    assert len(errors) == len(frames) and max(errors) < 0.015
    # reset() forgets the floor; a frame of another size does too.
    det.reset()
    assert det.detect(frames[0].to_depth_frame(mount=False)).floor.source == "fitted"
    big = render_case(Case("epal", "short", 2.0, 0.0, 0.0, 0.5, 10.0), noise="default")
    assert det.detect(big.to_depth_frame(mount=False)).floor.source == "fitted"


def test_detector_fits_afresh_when_the_track_is_lost_and_says_so():
    cfg = DetectorConfig()
    cfg.floor.track = True
    det = PalletDetector(cfg)
    first = render_case(Case("epal", "short", 2.0, 0.0, 0.0, 0.5, 10.0), noise="default")
    assert det.detect(first.to_depth_frame(mount=False)).floor.source == "fitted"
    # The camera is suddenly 30 cm higher (another scene): not a step a stream makes.
    frame = render_case(Case("epal", "short", 2.0, 0.0, 0.0, 0.8, 10.0), noise="default")
    r = det.detect(frame.to_depth_frame(mount=False))
    assert r.floor is not None and r.floor.source == "fitted"
    assert r.floor.camera_height_m == pytest.approx(0.8, abs=0.005)
    lost = [w for w in r.warnings if w.startswith("floor track lost: ")]
    assert len(lost) == 1 and lost[0].endswith("; fitted afresh")
    # The track picks up from the new floor on the next frame.
    assert det.detect(frame.to_depth_frame(mount=False)).floor.source == "tracked"


def test_mount_wins_over_tracking_and_tracking_off_fits_every_frame():
    frame = render_case(Case("epal", "short", 2.0, 0.0, 0.0, 0.5, 10.0), noise="default")
    cfg = DetectorConfig()
    cfg.floor.track = True
    det = PalletDetector(cfg)
    assert [det.detect(frame.to_depth_frame(mount=True)).floor.source for _ in range(2)] == [
        "mount",
        "mount",
    ]
    plain = PalletDetector()
    assert [plain.detect(frame.to_depth_frame(mount=False)).floor.source for _ in range(2)] == [
        "fitted",
        "fitted",
    ]


def test_detector_holds_the_floor_while_none_is_in_view_then_gives_up():
    frame = render_case(Case("epal", "short", 1.6, 0.0, 0.0, 0.5, 10.0), noise="default")
    seen = frame.to_depth_frame(mount=False)
    # Something fills the upper rows and nothing the lower ones, where the floor is sampled.
    depth = seen.depth.copy()
    top = int(0.35 * depth.shape[0])
    depth[:top][depth[:top] == 0] = 3.0
    depth[top:] = 0.0
    blind = replace(seen, depth=depth)
    cfg = DetectorConfig()
    cfg.floor.track = True
    cfg.floor.track_hold_frames = 2
    det = PalletDetector(cfg)
    first = det.detect(seen).floor
    results = [det.detect(blind) for _ in range(3)]
    held = [r.floor for r in results[:2]]
    assert [f.source for f in held] == ["held", "held"]
    assert all(f.offset == first.offset and (f.normal == first.normal).all() for f in held)
    assert results[1].warnings == [
        "floor out of view (only 0 floor samples (need 200)): holding the previous floor"
        " (2 of 2 frames)"
    ]
    # The hold has run out: a fresh fit, which finds no floor, and says why.
    assert results[2].floor is None
    assert results[2].warnings[0].startswith("floor track lost: only 0 floor samples")
    assert [j.stage for j in results[2].rejected] == ["floor"]
    # The floor comes back into view: fitted, then tracked.
    assert [det.detect(seen).floor.source for _ in range(2)] == ["fitted", "tracked"]


class _ListReader:
    name = "list"

    def __init__(self, path: str, frames: list[Any], topic: str | None = None) -> None:
        self.path = path
        self._frames = frames
        self._topic = topic

    def __iter__(self):
        for k, f in enumerate(self._frames):
            yield FrameItem(source=f"{self.path}/{k}", frame=f, topic=self._topic, index=k)

    def count(self) -> int:
        return len(self._frames)

    def info(self) -> Any:
        return None

    def close(self) -> None:
        pass


def test_pipeline_starts_a_fresh_floor_for_each_input():
    frames = [f.to_depth_frame(mount=False) for f in _approach(3)]
    cfg = DetectorConfig()
    cfg.floor.track = True
    records = [
        o.record
        for o in DetectionPipeline(
            [_ListReader("a", frames), _ListReader("b", frames)], config=cfg, diagnostics=True
        ).outcomes()
    ]
    assert [r["floor"]["source"] for r in records] == ["fitted", "tracked", "tracked"] * 2


def test_a_stream_of_clouds_is_tracked_too():
    from palletpose.core.points import ray_table
    from palletpose.types import PointCloudFrame

    cfg = DetectorConfig()
    cfg.floor.track = True
    det = PalletDetector(cfg)
    out = []
    for seed, cam_h in ((0, 0.50), (1, 0.51)):  # the camera rises 1 cm between the clouds
        frame = render_case(Case("epal", "short", 2.0, 0.0, 5.0, cam_h, 8.0), "default", seed)
        d = frame.depth
        rays = ray_table(frame.intrinsics)
        pts = np.stack([rays[..., 0] * d, rays[..., 1] * d, d], axis=-1)[d > 0]
        r = det.detect(PointCloudFrame(pts))
        out.append((r.floor.source, r.floor.camera_height_m, len(r.detections)))
    assert [o[0] for o in out] == ["fitted", "tracked"]
    assert out[1][1] == pytest.approx(0.51, abs=0.005)
    assert out[0][2] == out[1][2] == 1
