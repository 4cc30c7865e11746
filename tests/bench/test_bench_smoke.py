"""Smoke test of the benchmark harness: structure only, never time (CI machines vary)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from palletpose.bench import (
    STAGES,
    format_markdown,
    prepare_frames,
    run_benchmark,
    run_open3d,
    stream,
    time_detector,
)
from palletpose.config import DetectorConfig
from palletpose.core.detector import PalletDetector

_TINY = {"frames": 3, "scale": 0.5, "warmup": 1}


@pytest.fixture(scope="module")
def report() -> dict:
    return run_benchmark(["tof"], open3d=False, startup=False, **_TINY)


def _finite(x: float) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def test_report_structure(report: dict) -> None:
    assert set(report) == {"environment", "presets"}
    env = report["environment"]
    for key in ("python", "numpy", "cpu_count", "thread_env", "load_avg"):
        assert key in env
    r = report["presets"]["tof"]
    assert (r["width"], r["height"], r["frames"]) == (320, 240, 3)
    for name in (*STAGES, "total", "wall", "common_stages"):
        for stat in ("median", "p95", "p99"):
            assert _finite(r["timings_ms"][name][stat]), (name, stat)
    assert r["timings_ms"]["wall"]["p99"] >= r["timings_ms"]["wall"]["median"]
    assert r["targets"] == {}  # scaled frames: the targets do not apply
    assert "open3d" not in r and "streaming" not in r and "startup" not in r


def test_recall_counted(report: dict) -> None:
    acc = report["presets"]["tof"]["accuracy"]
    assert acc["frames"] == 3
    assert acc["gt_scored"] >= 3  # one target pallet per frame, always in view
    assert acc["true_positives"] + acc["misses"] == acc["gt_scored"]
    assert 0.0 <= acc["recall"] <= 1.0


def test_memory_and_markdown(report: dict) -> None:
    m = report["presets"]["tof"]["memory"]
    for key in ("python_peak_mb_max", "python_peak_mb_median", "max_rss_mb", "frames_mb"):
        assert _finite(m[key]) and m[key] >= 0, key
    md = format_markdown(report)
    assert "| tof | 320×240 | 3 |" in md and "| face_ransac |" in md
    json.dumps(report)  # JSON-able as it stands


def test_frames_are_deterministic() -> None:
    a = prepare_frames("tof", 2, seed=3, scale=0.25)
    b = prepare_frames("tof", 2, seed=3, scale=0.25)
    for fa, fb in zip(a.frames, b.frames, strict=True):
        assert (fa.depth.depth == fb.depth.depth).all()
        assert fa.gt[0]["face_center"] == fb.gt[0]["face_center"]


def test_approach_runs_are_sequences_and_the_floor_is_tracked_within_each() -> None:
    fs = prepare_frames("tof", 6, seed=1, scale=0.5, approach=2)
    assert [(f.info["run"], f.info["step"]) for f in fs.frames] == [
        (0, 0),
        (0, 1),
        (0, 2),
        (1, 0),
        (1, 1),
        (1, 2),
    ]
    assert fs.run_starts == [0, 3]
    # Along a run the camera gets nearer the target; runs differ in scene.
    dist = [float(np.linalg.norm(f.gt[0]["face_center"])) for f in fs.frames if f.gt]
    assert dist[0] > dist[1] > dist[2]
    cfg = DetectorConfig()
    cfg.floor.track = True
    run = time_detector(PalletDetector(cfg), fs.depth_frames, warmup=0, resets=fs.run_starts)
    sources = [r.floor.source if r.floor else None for r in run.results]
    # Each run starts afresh; within it the floor is tracked (or held, once the target's
    # face fills the view at docking distance).
    assert sources[0] == sources[3] == "fitted"
    assert set(sources[1:3] + sources[4:]) <= {"tracked", "held"} and "tracked" in sources
    with pytest.raises(ValueError, match="approach runs need 2"):
        prepare_frames("tof", 3, approach=2)
    r = run_benchmark(
        ["tof"], open3d=False, startup=False, approach=2, config=cfg, frames=4, scale=0.5, warmup=1
    )
    assert r["presets"]["tof"]["floor"] == "tracked"
    assert r["presets"]["tof"]["approach_runs"] == 2
    assert "2 approach runs" in format_markdown(r)


def test_stream_structure() -> None:
    fs = prepare_frames("tof", 2, scale=0.25)
    st = stream(PalletDetector(), fs.depth_frames, 4, sample_every=2)
    assert [c for c, _ in st["rss_samples_mb"]] == [0, 2, 4]
    assert _finite(st["growth_mb"]) and isinstance(st["flat"], bool)
    assert len(st["chunk_median_ms"]) == 2


def test_open3d_missing_is_reported(tmp_path: Path) -> None:
    fake = tmp_path / "ref.py"
    fake.write_text(
        "INSTALL_HINT = 'pip install open3d-cpu'\n"
        "def available():\n    return False, 'ImportError: no open3d'\n"
    )
    out = run_open3d(prepare_frames("tof", 1, scale=0.25), reference=fake, complete=True)
    assert out["available"] is False
    assert "pip install open3d-cpu" in out["reason"]


def test_cli_smoke(tmp_path: Path) -> None:
    from palletpose.cli import _register, app

    _register()
    out = tmp_path / "bench.json"
    md = tmp_path / "bench.md"
    res = CliRunner().invoke(
        app,
        [
            "bench",
            "--preset",
            "tof",
            "--frames",
            "2",
            "--scale",
            "0.25",
            "--warmup",
            "0",
            "--stream",
            "0",
            "--no-open3d",
            "--no-startup",
            "--json",
            str(out),
            "--markdown",
            str(md),
        ],
    )
    assert res.exit_code == 0, res.output
    rep = json.loads(out.read_text())
    assert rep["environment"]["thread_env"]["OPENBLAS_NUM_THREADS"] == "1"
    assert rep["presets"]["tof"]["accuracy"]["frames"] == 2
    assert md.read_text().startswith("# palletpose benchmark")


def test_numpy_stage_times_runs_the_numpy_path_and_restores_the_switch(monkeypatch) -> None:
    import palletpose.core.template as template
    from palletpose.bench import numpy_stage_times
    from palletpose.core import _kernels, floor

    refine = floor._floor_from_seeds  # the pass times it by wrapping it for its duration
    calls = []
    integral = template._integral  # the template stage's numpy path only
    monkeypatch.setattr(template, "_integral", lambda M: calls.append(1) or integral(M))
    before = _kernels.HAVE_NUMBA
    fs = prepare_frames("tof", 2, seed=1, scale=0.5)
    times = numpy_stage_times(fs.depth_frames, warmup=0)
    assert len(times) == 2 and all(_finite(t) and t > 0 for t in times)
    assert calls, "the template stage did not take its numpy path"
    assert _kernels.HAVE_NUMBA == before and floor._floor_from_seeds is refine
    with pytest.raises(ValueError, match="frame: expected DepthFrame or PointCloudFrame"):
        numpy_stage_times([object()], warmup=0)  # not a frame: the switches are still restored
    assert _kernels.HAVE_NUMBA == before and floor._floor_from_seeds is refine


def test_numpy_completion_times_part_by_part() -> None:
    from palletpose.bench import OPEN3D_MISSING_PARTS, numpy_completion_times, numpy_stage_times
    from palletpose.core import _kernels, floor

    before = _kernels.HAVE_NUMBA
    refine = floor._floor_from_seeds
    fs = prepare_frames("tof", 2, seed=1, scale=0.5)
    parts = numpy_completion_times(fs.depth_frames, warmup=0)
    assert tuple(parts) == OPEN3D_MISSING_PARTS == (
        "evidence", "template", "pose", "floor_refine", "glue",
    )  # fmt: skip
    assert all(len(v) == 2 and all(_finite(x) and x >= 0 for x in v) for v in parts.values())
    # every frame fits its floor (simulated, floor in view): the refinement was timed
    assert all(x > 0 for x in parts["floor_refine"]) and all(x > 0 for x in parts["glue"])
    # the stages' own timers, as numpy_stage_times reads them (the same path, timed again)
    stages = numpy_stage_times(fs.depth_frames, warmup=0)
    assert all(x > 0 for x in stages)
    assert floor._floor_from_seeds is refine and _kernels.HAVE_NUMBA == before
    with pytest.raises(ValueError, match="frame: expected DepthFrame or PointCloudFrame"):
        numpy_completion_times([object()], warmup=0)  # both switches restored after an error
    assert floor._floor_from_seeds is refine and _kernels.HAVE_NUMBA == before


_FAKE_REFERENCE = """
from dataclasses import dataclass
STAGES = ("points", "floor")
INSTALL_HINT = "pip install open3d-cpu"
def available():
    return True, ""
def open3d_version():
    return "fake"
@dataclass
class ReferenceParams:
    stride: int = 2
    @classmethod
    def from_detector_config(cls, cfg):
        return cls()
    plain = from_detector_config
class _Result:
    timings_ms = {"points": 1.0, "floor": 2.0, "total": 3.0}
    points = band_points = voxels = clusters = faces = 0
class Open3DReference:
    threads = 1
    def __init__(self, params):
        pass
    def run(self, depth, intrinsics):
        return _Result()
"""


def test_open3d_reference_completed_by_the_numpy_stages(tmp_path: Path) -> None:
    fake = tmp_path / "ref.py"
    fake.write_text(_FAKE_REFERENCE)
    fs = prepare_frames("tof", 3, scale=0.25)
    extra = [10.0, 30.0, 20.0]
    out = run_open3d(fs, variants=("matched",), reference=fake, extra_ms=extra)
    c = out["variants"]["matched"]["completed"]
    assert c["stages_added"] == list(STAGES[7:]) == ["evidence", "template", "pose"]
    assert c["added_ms"]["median"] == 20.0
    wall = out["variants"]["matched"]["timings_ms"]["wall"]["median"]
    assert 20.0 <= c["wall"]["median"] <= 20.0 + 3 * wall + 1.0  # each frame's sum
    with pytest.raises(ValueError, match="extra_ms has 2 values for 3 frames"):
        run_open3d(fs, variants=("matched",), reference=fake, extra_ms=extra[:2])
    # complete=True measures the numpy stages itself, once the reference is known to run
    own = run_open3d(fs, variants=("matched",), reference=fake, complete=True)
    added = own["variants"]["matched"]["completed"]["added_ms"]
    assert added["min"] >= 0 and added["max"] > 0
    whole = own["variants"]["matched"]["completed_whole"]
    assert whole["parts_added"] == ["evidence", "template", "pose", "floor_refine", "glue"]
    assert whole["added_ms"]["min"] > added["min"]  # the refinement and the glue on top


def test_open3d_reference_completed_with_every_part_it_leaves_out(tmp_path: Path) -> None:
    from palletpose.bench import _compare

    fake = tmp_path / "ref.py"
    fake.write_text(_FAKE_REFERENCE)
    fs = prepare_frames("tof", 3, scale=0.25)
    parts = {
        "evidence": [1.0, 2.0, 3.0],
        "template": [1.0, 1.0, 1.0],
        "pose": [0.0, 1.0, 0.0],
        "floor_refine": [2.0, 2.0, 4.0],
        "glue": [1.0, 0.5, 1.5],
    }
    out = run_open3d(fs, variants=("matched",), reference=fake, extra_parts=parts)
    v = out["variants"]["matched"]
    # the missing stages alone (2, 4, 4 ms) and every part (5, 6.5, 9.5 ms), frame by frame
    assert v["completed"]["added_ms"]["median"] == 4.0
    assert v["completed_whole"]["added_ms"]["median"] == 6.5
    assert v["completed_whole"]["parts_ms"]["floor_refine"]["max"] == 4.0
    assert v["completed_whole"]["wall"]["min"] >= 5.0
    _compare(out, {"wall": {"median": 0.5}, "common_stages": {"median": 0.25}})
    assert out["speedup_whole"] == round(v["completed_whole"]["wall"]["median"] / 0.5, 3)
    assert out["speedup_whole"] > out["speedup_completed"] > out["speedup"]
    with pytest.raises(ValueError, match=r"extra_parts\['glue'\] has 2 values for 3 frames"):
        run_open3d(
            fs, variants=("matched",), reference=fake, extra_parts={**parts, "glue": [1.0, 1.0]}
        )
    with pytest.raises(ValueError, match="extra_parts lacks floor_refine"):
        run_open3d(
            fs,
            variants=("matched",),
            reference=fake,
            extra_parts={k: v for k, v in parts.items() if k != "floor_refine"},
        )


def test_results_scored_frame_by_frame_match_the_kept_ones() -> None:
    from palletpose.bench import DetectionScorer, score_detections

    fs = prepare_frames("tof", 3, seed=2, scale=0.5)
    scorer = DetectionScorer()
    seen: list[int] = []

    def score(k, r) -> None:
        seen.append(k)
        scorer.add(fs.frames[k], r)

    run = time_detector(
        PalletDetector(), fs.depth_frames, warmup=0, keep_results=False, on_result=score
    )
    assert seen == [0, 1, 2] and run.results == [] and len(run.wall_ms) == 3
    kept = time_detector(PalletDetector(), fs.depth_frames, warmup=0)
    want = score_detections(fs.frames, kept.results)
    assert scorer.summary() == want and want["gt_scored"] >= 3


def _target_report(
    median: float, p99: float, speedup: float, completed: float | None, whole: float | None = None
) -> dict:
    o3d: dict = {"available": True, "speedup": speedup}
    if completed is not None:
        o3d["speedup_completed"] = completed
    if whole is not None:
        o3d["speedup_whole"] = whole
    return {
        "preset": "d435",
        "scale": 1.0,
        "timings_ms": {"wall": {"median": median, "p99": p99}},
        "open3d": o3d,
    }


def test_check_targets_marks_every_open3d_reading() -> None:
    from palletpose.bench import check_targets

    t = check_targets(_target_report(3.7, 7.0, 5.04, 9.1, 10.3))
    assert {k: v["ok"] for k, v in t.items()} == {
        "median ≤ 5 ms": True,
        "p99 ≤ 10 ms": True,
        "≥ 10× Open3D whole pipeline": True,
        "≥ 10× Open3D completed": False,
        "≥ 10× Open3D part alone": False,
    }
    assert t["≥ 10× Open3D whole pipeline"]["value"] == 10.3
    t = check_targets(_target_report(3.7, 7.0, 5.04, 10.2))
    assert {k: v["ok"] for k, v in t.items()} == {
        "median ≤ 5 ms": True,
        "p99 ≤ 10 ms": True,
        "≥ 10× Open3D completed": True,
        "≥ 10× Open3D part alone": False,
    }
    assert t["≥ 10× Open3D completed"]["value"] == 10.2
    assert t["≥ 10× Open3D part alone"]["value"] == 5.04
    # a slow call misses its limits; a reference without its numpy completion (or with a
    # NaN one) gets only the strict reading
    t = check_targets(_target_report(5.2, 10.5, 11.0, float("nan")))
    assert {k: v["ok"] for k, v in t.items()} == {
        "median ≤ 5 ms": False,
        "p99 ≤ 10 ms": False,
        "≥ 10× Open3D part alone": True,
    }
    assert "≥ 10× Open3D completed" not in check_targets(_target_report(3.7, 7.0, 5.0, None))
    # the targets are for full-resolution frames only
    assert check_targets({**_target_report(3.7, 7.0, 5.0, 9.0), "scale": 0.5}) == {}


def test_cached_frames_reads_back_only_frames_prepared_alike(tmp_path: Path) -> None:
    from palletpose.bench import cached_frames

    path = tmp_path / "sub" / "tof.frames.pkl"
    said: list[str] = []
    first = cached_frames(path, "tof", 2, scale=0.25, progress=said.append)
    assert path.is_file() and said[-1].startswith("tof: rendering 2 frames")
    again = cached_frames(path, "tof", 2, scale=0.25, progress=said.append)
    assert said[-1] == f"tof: 2 prepared frames read from {path}"
    assert len(again.frames) == 2
    for a, b in zip(first.frames, again.frames, strict=True):
        np.testing.assert_array_equal(a.depth.depth, b.depth.depth)
    # other arguments (another seed) or a file that holds something else: rendered afresh
    other = cached_frames(path, "tof", 2, seed=1, scale=0.25, progress=said.append)
    assert said[-1].startswith("tof: rendering 2 frames (seed 1)")
    assert not np.array_equal(other.frames[0].depth.depth, first.frames[0].depth.depth)
    path.write_bytes(__import__("pickle").dumps(first))
    cached_frames(path, "tof", 2, scale=0.25, progress=said.append)
    assert said[-1].startswith("tof: rendering 2 frames (seed 0)")


def test_numpy_path_switches_the_kernels_off_and_restores_them() -> None:
    from palletpose.bench import numpy_path
    from palletpose.core import _kernels

    was = _kernels.HAVE_NUMBA
    with pytest.raises(RuntimeError, match="inside"):
        with numpy_path():
            assert _kernels.HAVE_NUMBA is False
            raise RuntimeError("inside")
    assert _kernels.HAVE_NUMBA is was
