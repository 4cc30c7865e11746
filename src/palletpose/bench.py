"""Speed benchmark of the detector: per-stage times, accuracy kept, memory, start-up, streaming.

``run_preset("d435")`` (or :func:`run_benchmark` over several presets) builds a fixed-seed
set of simulated frames — one EPAL or ISO pallet face at 1.2–3.5 m, yaw ±30°, among 2–4
pieces of clutter (carton stacks, crates, uprights, sometimes a slab decoy or a wall) —
renders and noises *all* of them first, and then times only ``PalletDetector.detect``:

- per-stage (``DetectionResult.timings_ms``) and whole-call wall times: median, p95, p99;
- recall and precision against the ground truth, so a speed-up cannot hide a loss;
- peak Python allocation of one ``detect`` call (``tracemalloc``) and the process's max RSS;
- start-up in a fresh interpreter: ``import palletpose``, detector construction, first and
  second frame, separately;
- streaming: ``detect`` called ``stream`` times cycling over the frames, RSS sampled every
  500 calls; the growth must be flat; numba dispatchers (when numba is used) must not gain
  signatures (no recompilation per frame);
- the same frames through the Open3D reference pipeline (``benchmarks/open3d_reference.py``)
  when ``open3d`` is importable, and the ratio; the reference stops before the stages Open3D
  has no operation for, so it is also reported *completed* by their time in the detector's
  numpy path (:func:`numpy_stage_times`), frame by frame, and *whole*: completed with every
  part of the pipeline it leaves out (those stages, the floor's refinement from its seeds,
  the glue between stages; :func:`numpy_completion_times`), the whole call like for like.

Single thread: BLAS and OpenMP read their thread counts when they load, so
``OPENBLAS_NUM_THREADS=1``, ``OMP_NUM_THREADS=1`` and ``MKL_NUM_THREADS=1`` must be in the
environment *before numpy is imported* — ``palletpose bench`` runs each preset in a child
process started with :data:`THREAD_ENV`; :func:`environment` reports what was in force.
No command-line code lives here; see ``palletpose.cli.bench_cmd`` and ``benchmarks/``.
"""

from __future__ import annotations

import gc
import hashlib
import importlib.util
import json
import math
import os
import pickle
import platform
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from palletpose.config import DetectorConfig
from palletpose.core.detector import PalletDetector
from palletpose.types import DepthFrame, DetectionResult

__all__ = [
    "DEFAULT_FRAMES",
    "DEFAULT_STREAM_SAMPLE",
    "FLAT_RSS_TOLERANCE_MB",
    "NO_NUMBA_ENV",
    "OPEN3D_MISSING_PARTS",
    "OPEN3D_MISSING_STAGES",
    "PRESETS",
    "STAGES",
    "TARGETS",
    "THREAD_ENV",
    "BenchFrame",
    "DetectionScorer",
    "FrameSet",
    "bench_scenario",
    "cached_frames",
    "check_targets",
    "environment",
    "format_markdown",
    "jit_signatures",
    "load_open3d_reference",
    "measure_python_peak",
    "measure_startup",
    "median_of_runs",
    "numpy_completion_times",
    "numpy_path",
    "numpy_stage_times",
    "pin_cpu",
    "prepare_frames",
    "reset_peak_rss",
    "rss_mb",
    "run_benchmark",
    "run_open3d",
    "run_preset",
    "score_detections",
    "stats",
    "stream",
    "time_detector",
]

PRESETS = ("d435", "oakd_pro", "tof")
STAGES = (
    "points",
    "floor",
    "band",
    "voxels",
    "clusters",
    "outliers",
    "face_ransac",
    "evidence",
    "template",
    "pose",
)
# The stages the Open3D reference also has: the like-for-like part of the comparison.
COMMON_STAGES = STAGES[:7]
# The stages with no Open3D operation: numpy's time for them completes the reference.
OPEN3D_MISSING_STAGES = STAGES[7:]
# Everything the pipeline does that the Open3D reference leaves out: those stages, the
# floor's refinement from its RANSAC seeds (``segment_plane`` gives a plane and no noise
# model; the band needs both) and the glue between the stages (rejection records, the
# planes' members and spans, suppression, the result), all in numpy: the whole pipeline.
OPEN3D_MISSING_PARTS = (*OPEN3D_MISSING_STAGES, "floor_refine", "glue")
DEFAULT_FRAMES = 200
DEFAULT_STREAM_SAMPLE = 500
# RSS may move by allocator noise (arenas, page reuse); a leak of even 1 KB per call shows
# as 10 MB over 10 000 calls, well above this.
FLAT_RSS_TOLERANCE_MB = 4.0
THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
NO_NUMBA_ENV = "PALLETPOSE_NO_NUMBA"
# Targets of the performance issue, in ms (whole ``detect`` call, single thread).
TARGETS: dict[str, dict[str, float]] = {
    "d435": {"median": 5.0, "p99": 10.0},
    "oakd_pro": {"median": 10.0},
    "tof": {"median": 4.0},
}
TARGET_SPEEDUP = 10.0

Progress = Callable[[str], None]


def _say(progress: Progress | None, msg: str) -> None:
    if progress is not None:
        progress(msg)


# ------------------------------------------------------------------------ frames
def bench_scenario() -> Any:
    """The benchmark's scenario: one EPAL or ISO pallet face on the floor at 1.2–3.5 m, yaw
    ±30°, 2–4 clutter items (carton stacks, crates, uprights), a wall behind half the time,
    at most one slab decoy, no neighbour pallets and no occluder in front of the face."""
    from palletpose.sim import ScenarioConfig

    return ScenarioConfig(
        distance_m=(1.2, 3.5),
        yaw_deg=(-30.0, 30.0),
        pallet_types=["epal", "iso_1200x1000"],
        placement={"floor": 1.0, "stacked": 0.0, "row": 0.0, "rack": 0.0},
        extra_pallets=(0, 0),
        clutter=(2, 4),
        wall_probability=0.5,
        decoys={"count": (0, 1), "kinds": ["slab"]},
        occlusion={"probability": 0.0},
    )


@dataclass
class BenchFrame:
    """One prepared frame: what the detector takes, and the truth to score it against."""

    depth: DepthFrame
    gt: list[dict[str, Any]]
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class FrameSet:
    """Pre-rendered, pre-noised frames of one preset (only ``detect`` is timed on them)."""

    preset: str
    seed: int
    scale: float
    mount: bool
    frames: list[BenchFrame]
    prepare_s: float
    approach: int = 0  # > 0: the frames are this many approach runs, in order

    @property
    def run_starts(self) -> list[int]:
        """Indices of the frames that start an approach run (none for independent scenes)."""
        if not self.approach:
            return []
        runs = [f.info.get("run") for f in self.frames]
        return [k for k, r in enumerate(runs) if k == 0 or r != runs[k - 1]]

    @property
    def width(self) -> int:
        return self.frames[0].depth.intrinsics.width if self.frames else 0

    @property
    def height(self) -> int:
        return self.frames[0].depth.intrinsics.height if self.frames else 0

    @property
    def nbytes(self) -> int:
        return sum(int(f.depth.depth.nbytes) for f in self.frames)

    @property
    def depth_frames(self) -> list[DepthFrame]:
        return [f.depth for f in self.frames]


def prepare_frames(
    preset: str,
    n: int = DEFAULT_FRAMES,
    seed: int = 0,
    *,
    scale: float = 1.0,
    mount: bool = False,
    scenario: Any = None,
    approach: int = 0,
    progress: Progress | None = None,
) -> FrameSet:
    """``n`` frames of ``preset`` from the benchmark scenario, deterministic in ``seed``.

    ``scale`` renders at a fraction of the resolution (tests); ``mount`` passes the exact
    camera mount so the detector skips the floor fit (default: the floor is fitted, so the
    ``floor`` stage is timed too). ``approach`` > 0: the frames are that many approach runs
    (a camera driving from the scenario's pose to the target's docking pose, seeds ``seed``,
    ``seed + 1``, ...) of ``n // approach`` frames each, in order; each frame's ``info``
    holds its ``run`` and ``step``. Only the depth and the ground truth are kept: the
    noise-free renders would take ~30 MB a frame.
    """
    from palletpose.sim import get_sensor

    if n < 1:
        raise ValueError(f"bench: need at least one frame, got {n}")
    if approach < 0 or (approach and n // approach < 2):
        raise ValueError(f"bench: approach runs need 2+ frames each, got {n} frames in {approach}")
    sensor = get_sensor(preset)
    if scale != 1.0:
        sensor = sensor.scaled(scale)
    cfg = scenario if scenario is not None else bench_scenario()
    t = time.perf_counter()
    frames: list[BenchFrame] = []
    for k, (sim, run, step) in enumerate(_sim_frames(cfg, n, seed, sensor, approach)):
        df = sim.to_depth_frame(mount=mount)
        df.depth = np.ascontiguousarray(df.depth, dtype=np.float32)
        df.source = f"{preset}/{seed}/{k:04d}"
        info = dict(sim.info)
        if approach:
            info.update(run=run, step=step)
        frames.append(BenchFrame(df, sim.gt, info))
        if (k + 1) % 50 == 0:
            _say(progress, f"{preset}: rendered {k + 1}/{n} frames")
    return FrameSet(preset, seed, scale, mount, frames, time.perf_counter() - t, approach)


def _sim_frames(cfg: Any, n: int, seed: int, sensor: Any, approach: int) -> Iterator[tuple]:
    """(frame, run, step): independent scenes, or ``approach`` runs of ``n // approach``."""
    from palletpose.sim import generate_frames
    from palletpose.sim.trajectory import approach_frames

    if not approach:
        for k, sim in enumerate(generate_frames(cfg, n, seed, sensor)):
            yield sim, 0, k
        return
    per = n // approach
    for run in range(approach):
        for step, sim in enumerate(approach_frames(cfg, None, seed + run, sensor, n=per)):
            yield sim, run, step


# ------------------------------------------------------------------------ statistics
def stats(values: Sequence[float] | NDArray[np.float64]) -> dict[str, float]:
    """Median, p95, p99, mean, min, max (ms) of a sample."""
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return {k: float("nan") for k in ("median", "p95", "p99", "mean", "min", "max")}
    p50, p95, p99 = np.percentile(a, [50, 95, 99])
    return {
        "median": round(float(p50), 4),
        "p95": round(float(p95), 4),
        "p99": round(float(p99), 4),
        "mean": round(float(a.mean()), 4),
        "min": round(float(a.min()), 4),
        "max": round(float(a.max()), 4),
    }


def _stage_names(seen: Sequence[str]) -> list[str]:
    """Known stages in pipeline order, then any new ones the core reports."""
    extra = [k for k in seen if k not in STAGES and k != "total"]
    return [*STAGES, *dict.fromkeys(extra)]


def rss_mb() -> float:
    """Current resident set size of this process (MB)."""
    try:
        import psutil

        return psutil.Process().memory_info().rss / 2**20
    except ImportError:
        pass
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return max_rss_mb()


def max_rss_mb() -> float:
    """Peak RSS of this process so far: ``VmHWM`` where /proc has it, else ``getrusage``.

    Linux's ``ru_maxrss`` survives fork and exec — a child starts with its parent's peak —
    so a fresh interpreter started from a big process would report the parent's number;
    ``VmHWM`` belongs to the current address space only."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        pass
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 2**20 if sys.platform == "darwin" else r / 1024


def reset_peak_rss() -> bool:
    """Reset this process's peak RSS (``VmHWM``) to its current RSS, so a later
    :func:`max_rss_mb` covers only what ran in between; False where Linux's
    ``/proc/self/clear_refs`` is not available."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        return False
    return True


# ------------------------------------------------------------------------ timing
@dataclass
class TimedRun:
    """Raw samples of a timed pass: per-stage ms, whole-call wall ms, per-frame outcomes."""

    stages: dict[str, list[float]]
    wall_ms: list[float]
    results: list[DetectionResult]


def time_detector(
    detector: PalletDetector,
    frames: Sequence[DepthFrame],
    *,
    warmup: int = 5,
    keep_results: bool = True,
    resets: Sequence[int] = (),
    on_result: Callable[[int, DetectionResult], None] | None = None,
) -> TimedRun:
    """Run ``warmup`` frames untimed, then time every frame once, in order; ``reset()`` the
    detector (untimed) before each frame index in ``resets`` (the start of a sequence).
    ``on_result(k, result)`` is called after each timed call, untimed (the benchmark scores
    there and keeps no results: a stream does not hold its results either)."""
    for i in range(min(warmup, len(frames)) if warmup > 0 else 0):
        detector.detect(frames[i])
    gc.collect()  # start from a clean heap so the first timed frames don't pay for warm-up
    wall: list[float] = []
    per_frame: list[dict[str, float]] = []
    results: list[DetectionResult] = []
    starts = set(resets)
    for k, f in enumerate(frames):
        if k in starts:
            detector.reset()
        t = time.perf_counter_ns()
        r = detector.detect(f)
        wall.append((time.perf_counter_ns() - t) / 1e6)
        per_frame.append(r.timings_ms)
        if on_result is not None:
            on_result(k, r)
        if keep_results:
            results.append(r)
    names = _stage_names([k for t in per_frame for k in t])
    # A stage a frame never reached (no cluster, early exit) took 0 ms in that frame.
    stages = {s: [float(t.get(s, 0.0)) for t in per_frame] for s in names}
    stages["total"] = [float(t.get("total", 0.0)) for t in per_frame]
    return TimedRun(stages, wall, results)


def summarize_run(run: TimedRun) -> dict[str, dict[str, float]]:
    """Stats of every stage, the detector's own ``total`` and the external ``wall`` time."""
    out = {s: stats(v) for s, v in run.stages.items()}
    out["wall"] = stats(run.wall_ms)
    common = np.sum([run.stages[s] for s in COMMON_STAGES if s in run.stages], axis=0)
    out["common_stages"] = stats(common)
    return out


# ------------------------------------------------------------------------ accuracy
class DetectionScorer:
    """:func:`score_detections` one frame at a time: only the counts and centre errors are
    kept, so a timed pass need not hold its results (whose objects the garbage collector
    would then traverse, mid-pass)."""

    def __init__(self) -> None:
        # Imported now, not at the first frame: mid-pass, the modules' memory would count
        # as the timed pass's RSS growth.
        from palletpose.eval.matching import match_faces
        from palletpose.eval.records import estimate_from_detection, estimate_from_dict

        self._match, self._det, self._gt = match_faces, estimate_from_detection, estimate_from_dict
        self.frames = self.tp = self.fp = self.misses = self.ignored = 0
        self.scored = self.found_frames = 0
        self.candidates = 0
        self.center_err: list[float] = []

    def add(self, frame: BenchFrame, result: DetectionResult) -> None:
        k = self.frames
        gts = [self._gt(g, f"frame {k}", gt=True) for g in frame.gt]
        dets = [self._det(d) for d in result.detections]
        m = self._match(dets, gts)
        n_scored = sum(g.scored for g in gts)
        self.frames += 1
        self.scored += n_scored
        self.tp += len(m.pairs)
        self.fp += len(m.false_positives)
        self.misses += len(m.misses)
        self.ignored += len(m.ignored)
        self.found_frames += bool(n_scored) and not m.misses
        self.candidates += result.candidates
        self.center_err += [
            float(np.linalg.norm(dets[d].center - gts[g].center)) for d, g in m.pairs
        ]

    def summary(self) -> dict:
        tp, fp, scored, err = self.tp, self.fp, self.scored, self.center_err
        return {
            "frames": self.frames,
            "gt_scored": scored,
            "true_positives": tp,
            "false_positives": fp,
            "misses": self.misses,
            "ignored": self.ignored,
            "recall": round(tp / scored, 4) if scored else float("nan"),
            "precision": round(tp / (tp + fp), 4) if tp + fp else float("nan"),
            "frames_all_found": self.found_frames,
            "center_error_mm_median": round(1000 * float(np.median(err)), 2)
            if err
            else float("nan"),
            "candidates_mean": round(self.candidates / self.frames, 3)
            if self.frames
            else float("nan"),
        }


def score_detections(frames: Sequence[BenchFrame], results: Sequence[DetectionResult]) -> dict:
    """Recall and precision of the detections against the ground truth (the evaluation's
    one-to-one matching: centre within 0.15 m, normal within 15°)."""
    scorer = DetectionScorer()
    for f, r in zip(frames, results, strict=True):
        scorer.add(f, r)
    return scorer.summary()


# ------------------------------------------------------------------------ memory
def measure_python_peak(
    detector: PalletDetector, frames: Sequence[DepthFrame], n: int = 20
) -> dict[str, float]:
    """Peak Python-heap growth (tracemalloc, numpy buffers included) of one ``detect`` call,
    over the first ``n`` frames. A separate pass: tracemalloc slows every allocation, so the
    timed pass runs without it."""
    was_tracing = tracemalloc.is_tracing()
    if not was_tracing:
        tracemalloc.start()
    peaks: list[float] = []
    try:
        for f in frames[:n]:
            gc.collect()
            tracemalloc.reset_peak()
            base, _ = tracemalloc.get_traced_memory()
            detector.detect(f)
            _, peak = tracemalloc.get_traced_memory()
            peaks.append((peak - base) / 2**20)
    finally:
        if not was_tracing:
            tracemalloc.stop()
    return {
        "python_peak_mb_max": round(max(peaks), 3) if peaks else float("nan"),
        "python_peak_mb_median": round(float(np.median(peaks)), 3) if peaks else float("nan"),
        "python_peak_frames": len(peaks),
    }


# ------------------------------------------------------------------------ start-up
_STARTUP_SCRIPT = r"""
import json, sys, time
t0 = time.perf_counter()
import palletpose
t1 = time.perf_counter()
import numpy as np
from palletpose import CameraIntrinsics, DepthFrame, PalletDetector
spec = json.load(open(sys.argv[1]))
T = np.asarray(spec["T"]) if spec["T"] is not None else None
frame = DepthFrame(np.load(spec["depth"]), CameraIntrinsics(**spec["intrinsics"]), T)
t2 = time.perf_counter()
det = PalletDetector()
t3 = time.perf_counter()
r = det.detect(frame)
t4 = time.perf_counter()
det.detect(frame)
t5 = time.perf_counter()
print(json.dumps({
    "import_ms": 1e3 * (t1 - t0), "load_frame_ms": 1e3 * (t2 - t1),
    "detector_init_ms": 1e3 * (t3 - t2), "first_frame_ms": 1e3 * (t4 - t3),
    "second_frame_ms": 1e3 * (t5 - t4), "detections": len(r.detections),
    "max_rss_mb": max_rss_mb(), "modules": len(sys.modules),
}))
"""


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(THREAD_ENV)
    return env


def measure_startup(frame: DepthFrame, repeats: int = 3, timeout_s: float = 300.0) -> dict:
    """Start-up in fresh interpreters: ``import palletpose``, detector construction, the
    first and the second ``detect`` of ``frame``, each timed apart, plus the bare
    interpreter (``python -c pass``) and the whole process wall time. Median of ``repeats``.
    """
    env = _child_env()
    runs: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory(prefix="palletpose-bench-") as tmp:
        depth_path = Path(tmp) / "frame.npy"
        np.save(depth_path, np.asarray(frame.depth, dtype=np.float32))
        intr = frame.intrinsics
        spec = {
            "depth": str(depth_path),
            "intrinsics": {
                "width": intr.width,
                "height": intr.height,
                "fx": intr.fx,
                "fy": intr.fy,
                "cx": intr.cx,
                "cy": intr.cy,
                "distortion": list(intr.distortion),
            },
            "T": None if frame.T_base_camera is None else np.asarray(frame.T_base_camera).tolist(),
        }
        spec_path = Path(tmp) / "spec.json"
        spec_path.write_text(json.dumps(spec))
        for _ in range(max(1, repeats)):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", "pass"], env=env, check=True, timeout=timeout_s)
            bare = 1e3 * (time.perf_counter() - t)
            t = time.perf_counter()
            # The probe's own peak RSS: VmHWM (max_rss_mb), imported after the timings.
            script = _STARTUP_SCRIPT.replace(
                "print(json.dumps", "from palletpose.bench import max_rss_mb\nprint(json.dumps"
            )
            proc = subprocess.run(
                [sys.executable, "-c", script, str(spec_path)],
                env=env,
                capture_output=True,
                text=True,
                timeout=timeout_s,
            )
            wall = 1e3 * (time.perf_counter() - t)
            if proc.returncode != 0:
                raise RuntimeError(f"bench: start-up probe failed:\n{proc.stderr.strip()}")
            rec = json.loads(proc.stdout.strip().splitlines()[-1])
            rec["process_wall_ms"] = wall
            rec["interpreter_ms"] = bare
            rec["import_and_first_frame_ms"] = (
                rec["import_ms"] + rec["detector_init_ms"] + rec["first_frame_ms"]
            )
            runs.append(rec)
    keys = [k for k in runs[0] if k not in ("detections", "modules")]
    out: dict[str, Any] = {k: round(float(np.median([r[k] for r in runs])), 3) for k in keys}
    out["repeats"] = len(runs)
    out["modules"] = int(runs[0]["modules"])
    out["runs"] = [{k: round(float(v), 3) for k, v in r.items()} for r in runs]
    return out


# ------------------------------------------------------------------------ streaming
def jit_signatures() -> int | None:
    """Compiled signatures summed over the numba dispatchers of loaded palletpose modules;
    None when numba is not loaded. Growth during a stream means per-frame recompilation."""
    if "numba" not in sys.modules:
        return None
    try:
        from numba.core.dispatcher import Dispatcher
    except ImportError:
        return None
    seen: set[int] = set()
    total = 0
    for name, mod in list(sys.modules.items()):
        if not name.startswith("palletpose") or mod is None:
            continue
        for value in list(vars(mod).values()):
            if isinstance(value, Dispatcher) and id(value) not in seen:
                seen.add(id(value))
                total += len(value.signatures)
    return total


def stream(
    detector: PalletDetector,
    frames: Sequence[DepthFrame],
    calls: int,
    *,
    sample_every: int = DEFAULT_STREAM_SAMPLE,
    progress: Progress | None = None,
) -> dict:
    """``calls`` detect calls cycling over ``frames``, RSS sampled every ``sample_every``.

    ``growth_mb`` is the last sample less the first (taken before the first call);
    ``growth_after_first_chunk_mb`` leaves out the first chunk, where caches and allocator
    arenas settle; ``flat`` means that one stays within :data:`FLAT_RSS_TOLERANCE_MB`.
    ``slope_mb_per_1k`` is a least-squares slope over the second half of the samples.
    """
    if calls < 1 or not frames:
        raise ValueError("bench: streaming needs frames and at least one call")
    gc.collect()
    jit_before = jit_signatures()
    objects_before = len(gc.get_objects())
    samples: list[tuple[int, float]] = [(0, round(rss_mb(), 3))]
    times = np.empty(calls, dtype=np.float64)
    t_start = time.perf_counter()
    for i in range(calls):
        f = frames[i % len(frames)]
        t = time.perf_counter_ns()
        detector.detect(f)
        times[i] = (time.perf_counter_ns() - t) / 1e6
        if (i + 1) % sample_every == 0 or i + 1 == calls:
            samples.append((i + 1, round(rss_mb(), 3)))
            if (i + 1) % (sample_every * 4) == 0:
                _say(progress, f"stream: {i + 1}/{calls} calls, RSS {samples[-1][1]:.1f} MB")
    elapsed = time.perf_counter() - t_start
    gc.collect()
    objects_after = len(gc.get_objects())
    jit_after = jit_signatures()
    rss = np.array([s[1] for s in samples])
    x = np.array([s[0] for s in samples], dtype=np.float64)
    half = len(samples) // 2
    slope = float("nan")
    if len(samples) - half >= 2:
        slope = float(np.polyfit(x[half:] / 1000.0, rss[half:], 1)[0])
    after_first = float(rss[-1] - rss[1]) if len(rss) > 2 else float(rss[-1] - rss[0])
    chunks = [times[i : i + sample_every] for i in range(0, calls, sample_every)]
    return {
        "calls": calls,
        "distinct_frames": len(frames),
        "sample_every": sample_every,
        "elapsed_s": round(elapsed, 3),
        "rss_samples_mb": samples,
        "rss_start_mb": float(rss[0]),
        "rss_end_mb": float(rss[-1]),
        "rss_max_mb": float(rss.max()),
        "growth_mb": round(float(rss[-1] - rss[0]), 3),
        "growth_after_first_chunk_mb": round(after_first, 3),
        "slope_mb_per_1k": round(slope, 4),
        "flat": bool(abs(after_first) <= FLAT_RSS_TOLERANCE_MB),
        "python_objects_before": objects_before,
        "python_objects_after": objects_after,
        "jit_signatures_before": jit_before,
        "jit_signatures_after": jit_after,
        "recompiled": None if jit_before is None else jit_after != jit_before,
        "chunk_median_ms": [round(float(np.median(c)), 4) for c in chunks],
        "timings_ms": stats(times),
    }


# ------------------------------------------------------------------------ Open3D
def load_open3d_reference(path: str | Path | None = None) -> tuple[ModuleType | None, str]:
    """The reference module ``benchmarks/open3d_reference.py`` and why not, if it can't be had.

    Looked for at ``path``, ``$PALLETPOSE_OPEN3D_REFERENCE`` or ``benchmarks/`` of the source
    checkout this package was installed from (editable installs)."""
    candidates = [Path(p) for p in (path, os.environ.get("PALLETPOSE_OPEN3D_REFERENCE")) if p]
    candidates.append(Path(__file__).resolve().parents[2] / "benchmarks" / "open3d_reference.py")
    where = next((p for p in candidates if p.is_file()), None)
    if where is None:
        return None, (
            "benchmarks/open3d_reference.py not found (install palletpose editable from a "
            "checkout, or set PALLETPOSE_OPEN3D_REFERENCE)"
        )
    spec = importlib.util.spec_from_file_location("palletpose_open3d_reference", where)
    if spec is None or spec.loader is None:
        return None, f"cannot load {where}"
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while being built
    spec.loader.exec_module(module)
    ok, why = module.available()
    if not ok:
        return None, f"open3d is not importable ({why}); install it with: {module.INSTALL_HINT}"
    return module, ""


@contextmanager
def numpy_path() -> Iterator[None]:
    """Within it the detector takes its pure-numpy path (the compiled kernels switched off:
    every stage reads the switch at call time); the switch is restored on the way out."""
    from palletpose.core import _kernels

    was = _kernels.HAVE_NUMBA
    _kernels.HAVE_NUMBA = False
    try:
        yield
    finally:
        _kernels.HAVE_NUMBA = was


def numpy_stage_times(
    frames: Sequence[DepthFrame],
    config: DetectorConfig | None = None,
    stages: Sequence[str] = OPEN3D_MISSING_STAGES,
    *,
    warmup: int = 3,
) -> list[float]:
    """Per frame, the summed time (ms) of ``stages`` in the detector's pure-numpy path (the
    compiled kernels switched off for the call): what the stages Open3D has no operation
    for cost in a pipeline written with Open3D and numpy (:func:`run_open3d`'s
    ``completed`` figures)."""
    return [
        float(sum(timers.get(s, 0.0) for s in stages))
        for timers, _, _ in _numpy_pass(frames, config, warmup)
    ]


@contextmanager
def _timed_calls(module: ModuleType, name: str, spans_ms: list[float]) -> Iterator[None]:
    """Within it each call of ``module.name`` (looked up at call time by its callers) adds
    its duration to ``spans_ms``; the function is put back on the way out."""
    fn = getattr(module, name)

    def timed(*args: Any, **kwargs: Any) -> Any:
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spans_ms.append(1000.0 * (time.perf_counter() - t))

    setattr(module, name, timed)
    try:
        yield
    finally:
        setattr(module, name, fn)


def _numpy_pass(
    frames: Sequence[DepthFrame], config: DetectorConfig | None, warmup: int
) -> list[tuple[dict[str, float], float, float]]:
    """Each frame through the detector's pure-numpy path, after ``warmup`` untimed ones:
    its stage timers, the whole call's wall time and the floor's refinement from its seeds
    (``floor._floor_from_seeds``, timed inside the floor stage), in ms. Both switches (the
    kernels, the timed refinement) are restored on the way out, after an error too."""
    from palletpose.core import floor

    spans: list[float] = []
    out: list[tuple[dict[str, float], float, float]] = []
    with numpy_path(), _timed_calls(floor, "_floor_from_seeds", spans):
        detector = PalletDetector(config or DetectorConfig())
        for f in frames[: max(0, warmup)]:
            detector.detect(f)
        for f in frames:
            spans.clear()
            t = time.perf_counter()
            r = detector.detect(f)
            wall = 1000.0 * (time.perf_counter() - t)
            out.append((r.timings_ms, wall, float(sum(spans))))
    return out


def numpy_completion_times(
    frames: Sequence[DepthFrame],
    config: DetectorConfig | None = None,
    *,
    warmup: int = 3,
) -> dict[str, list[float]]:
    """Per frame and per part of :data:`OPEN3D_MISSING_PARTS`, its time (ms) in the
    detector's pure-numpy path: each stage Open3D has no operation for (its timer), the
    floor's refinement from its seeds (inside the floor stage) and the glue (the whole call
    less every stage timer). Added to the Open3D reference's time, frame by frame, they
    give the whole pipeline written with Open3D's operations and numpy (:func:`run_open3d`'s
    ``completed_whole``)."""
    out: dict[str, list[float]] = {k: [] for k in OPEN3D_MISSING_PARTS}
    for timers, wall, refine in _numpy_pass(frames, config, warmup):
        for s in OPEN3D_MISSING_STAGES:
            out[s].append(float(timers.get(s, 0.0)))
        out["floor_refine"].append(refine)
        out["glue"].append(max(0.0, wall - float(sum(timers.get(s, 0.0) for s in STAGES))))
    return out


def run_open3d(
    frames: FrameSet,
    config: DetectorConfig | None = None,
    *,
    warmup: int = 3,
    variants: Sequence[str] = ("matched", "plain"),
    reference: str | Path | None = None,
    extra_ms: Sequence[float] | None = None,
    complete: bool = False,
    extra_parts: dict[str, Sequence[float]] | None = None,
) -> dict:
    """Time the Open3D reference on the same frames, per variant (``matched``: the
    detector's stride and floor sample; ``plain``: full resolution). ``available: False``
    with the reason and the install command when open3d or the reference is missing.

    ``extra_ms`` (one value per frame, :func:`numpy_stage_times`): the reference stops
    before the stages Open3D has no operation for; each variant's ``completed`` wall times
    add those stages' numpy times frame by frame: the whole pipeline written with Open3D's
    operations and numpy. ``extra_parts`` (:func:`numpy_completion_times`, one value per
    frame and part): the ``completed_whole`` wall times add all of them, the missing stages,
    the floor's refinement and the glue: the same pipeline, like for like (``extra_ms``,
    when not given, is their missing stages' sum). ``complete``: measure ``extra_parts``
    here (when neither is given), once the reference is known to run."""
    module, why = load_open3d_reference(reference)
    if module is None:
        return {"available": False, "reason": why}
    cfg = config or DetectorConfig()
    if complete and extra_ms is None and extra_parts is None:
        extra_parts = numpy_completion_times(frames.depth_frames, cfg)
    whole_ms: list[float] | None = None
    if extra_parts is not None:
        missing = [k for k in OPEN3D_MISSING_PARTS if k not in extra_parts]
        if missing:
            raise ValueError(f"run_open3d: extra_parts lacks {', '.join(missing)}")
        n_frames = len(frames.depth_frames)
        for k in OPEN3D_MISSING_PARTS:
            if len(extra_parts[k]) != n_frames:
                raise ValueError(
                    f"run_open3d: extra_parts[{k!r}] has {len(extra_parts[k])} values for"
                    f" {n_frames} frames"
                )
        whole_ms = [
            float(sum(v)) for v in zip(*(extra_parts[k] for k in OPEN3D_MISSING_PARTS), strict=True)
        ]
        if extra_ms is None:
            extra_ms = [
                float(sum(v))
                for v in zip(*(extra_parts[k] for k in OPEN3D_MISSING_STAGES), strict=True)
            ]
    makers = {
        "matched": module.ReferenceParams.from_detector_config,
        "plain": module.ReferenceParams.plain,
    }
    out: dict[str, Any] = {"available": True, "version": module.open3d_version(), "variants": {}}
    dfs = frames.depth_frames
    for variant in variants:
        params = makers[variant](cfg)
        ref = module.Open3DReference(params)
        out["threads"] = ref.threads
        for f in dfs[: max(0, warmup)]:
            ref.run(f.depth, f.intrinsics)
        gc.collect()
        per_stage: dict[str, list[float]] = {s: [] for s in (*module.STAGES, "total")}
        wall: list[float] = []
        work: dict[str, list[int]] = {
            k: [] for k in ("points", "band_points", "voxels", "clusters", "faces")
        }
        for f in dfs:
            t = time.perf_counter_ns()
            r = ref.run(f.depth, f.intrinsics)
            wall.append((time.perf_counter_ns() - t) / 1e6)
            for s in per_stage:
                per_stage[s].append(float(r.timings_ms.get(s, 0.0)))
            for k in work:
                work[k].append(getattr(r, k))
        timings = {s: stats(v) for s, v in per_stage.items()}
        timings["wall"] = stats(wall)
        out["variants"][variant] = {
            "params": {k: getattr(params, k) for k in params.__dataclass_fields__},
            "timings_ms": timings,
            "work_mean": {k: round(float(np.mean(v)), 2) for k, v in work.items()},
        }
        if extra_ms is not None:
            if len(extra_ms) != len(wall):
                raise ValueError(
                    f"run_open3d: extra_ms has {len(extra_ms)} values for {len(wall)} frames"
                )
            out["variants"][variant]["completed"] = {
                "stages_added": list(OPEN3D_MISSING_STAGES),
                "added_ms": stats(list(extra_ms)),
                "wall": stats([w + x for w, x in zip(wall, extra_ms, strict=True)]),
            }
        if whole_ms is not None and extra_parts is not None:
            out["variants"][variant]["completed_whole"] = {
                "parts_added": list(OPEN3D_MISSING_PARTS),
                "added_ms": stats(whole_ms),
                "parts_ms": {k: stats(list(extra_parts[k])) for k in OPEN3D_MISSING_PARTS},
                "wall": stats([w + x for w, x in zip(wall, whole_ms, strict=True)]),
            }
    return out


def _compare(o3d: dict, timings: dict) -> None:
    """Ratios palletpose/Open3D (median whole-call wall times) per variant; the headline
    ``ratio``/``speedup`` is the ``matched`` variant's (the like-for-like one)."""
    pp = timings["wall"]["median"]
    common = timings["common_stages"]["median"]
    for v in o3d["variants"].values():
        ref = v["timings_ms"]["wall"]["median"]
        v["ratio"] = round(pp / ref, 4) if ref > 0 else float("nan")
        v["speedup"] = round(ref / pp, 3) if pp > 0 else float("nan")
        v["speedup_common_stages"] = round(ref / common, 3) if common > 0 else float("nan")
        if "completed" in v:
            full = v["completed"]["wall"]["median"]
            v["speedup_completed"] = round(full / pp, 3) if pp > 0 else float("nan")
        if "completed_whole" in v:
            full = v["completed_whole"]["wall"]["median"]
            v["speedup_whole"] = round(full / pp, 3) if pp > 0 else float("nan")
    head = o3d["variants"].get("matched") or next(iter(o3d["variants"].values()))
    o3d["timings_ms"] = head["timings_ms"]
    for k in ("ratio", "speedup", "speedup_common_stages", "speedup_completed", "speedup_whole"):
        if k in head:
            o3d[k] = head[k]


# ------------------------------------------------------------------------ targets
def _finite_number(x: Any) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def check_targets(report: dict) -> dict:
    """The issue's targets against a preset report: {name: {limit, value, ok}}. Empty for
    a scaled-down preset (the targets are for full-resolution frames)."""
    out: dict[str, dict[str, Any]] = {}
    if report.get("scale", 1.0) != 1.0:
        return out
    wall = report["timings_ms"]["wall"]
    for stat, limit in TARGETS.get(report["preset"], {}).items():
        out[f"{stat} ≤ {limit:g} ms"] = {
            "limit": limit,
            "value": wall[stat],
            "ok": bool(wall[stat] <= limit),
        }
    o3d = report.get("open3d") or {}
    if o3d.get("available"):
        # Three readings of "the same pipeline written with Open3D's operations" (matched
        # variant): the whole pipeline, Open3D's part completed in numpy with everything
        # else the pipeline does (the missing stages, the floor's refinement, the glue:
        # like for like); completed with the missing stages only (the reading of earlier
        # rounds, which leaves the rest out); Open3D's part alone (the strictest).
        if _finite_number(o3d.get("speedup_whole")):
            out[f"≥ {TARGET_SPEEDUP:g}× Open3D whole pipeline"] = {
                "limit": TARGET_SPEEDUP,
                "value": o3d["speedup_whole"],
                "ok": bool(o3d["speedup_whole"] >= TARGET_SPEEDUP),
            }
        if _finite_number(o3d.get("speedup_completed")):
            out[f"≥ {TARGET_SPEEDUP:g}× Open3D completed"] = {
                "limit": TARGET_SPEEDUP,
                "value": o3d["speedup_completed"],
                "ok": bool(o3d["speedup_completed"] >= TARGET_SPEEDUP),
            }
        out[f"≥ {TARGET_SPEEDUP:g}× Open3D part alone"] = {
            "limit": TARGET_SPEEDUP,
            "value": o3d["speedup"],
            "ok": bool(o3d["speedup"] >= TARGET_SPEEDUP),
        }
    st = report.get("streaming")
    if st:
        out["streaming RSS flat"] = {
            "limit": FLAT_RSS_TOLERANCE_MB,
            "value": st["growth_after_first_chunk_mb"],
            "ok": bool(st["flat"]) and not st.get("recompiled"),
        }
    return out


# ------------------------------------------------------------------------ environment
def pin_cpu(cpu: int | None) -> list[int] | None:
    """Pin this process (and the children it starts) to ``cpu``; the affinity in force."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    return sorted(os.sched_getaffinity(0))


def _loadavg() -> list[float] | None:
    return [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git_state() -> dict[str, Any] | None:
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--", "src"],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        diff = b""
        if dirty:  # tells two runs on different uncommitted edits apart
            diff = subprocess.run(
                ["git", "-C", str(root), "diff", "--no-ext-diff", "HEAD", "--", "src"],
                capture_output=True,
                timeout=10,
            ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    out: dict[str, Any] = {"commit": head, "src_modified": bool(dirty)}
    if dirty:
        out["diff_sha1"] = hashlib.sha1(diff).hexdigest()[:10]
    return out


def environment() -> dict[str, Any]:
    """What the numbers depend on: machine, load, thread settings, versions, commit."""
    import scipy

    affinity = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    numba_version = None
    if importlib.util.find_spec("numba") is not None:
        try:
            import numba

            numba_version = str(numba.__version__)
        except ImportError:
            pass
    blas = None
    try:
        from threadpoolctl import threadpool_info

        blas = [
            {k: p.get(k) for k in ("internal_api", "num_threads", "version")}
            for p in threadpool_info()
        ]
    except ImportError:
        pass
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "affinity": affinity,
        "load_avg": _loadavg(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba_version,
        # The core's rule (palletpose.core._kernels): these values force the fallback.
        "numba_disabled": os.environ.get(NO_NUMBA_ENV, "").lower() in ("1", "true", "yes"),
        "thread_env": {k: os.environ.get(k) for k in THREAD_ENV},
        "threadpools": blas,
        "git": _git_state(),
    }


# ------------------------------------------------------------------------ runs
def cached_frames(
    cache: str | Path | None,
    preset: str,
    n: int,
    seed: int = 0,
    *,
    scale: float = 1.0,
    mount: bool = False,
    approach: int = 0,
    progress: Progress | None = None,
) -> FrameSet:
    """:func:`prepare_frames`, kept in the file ``cache`` between runs: read back when it
    holds frames prepared with the same arguments, rendered (and written there) otherwise,
    as when it holds anything else."""
    key = (preset, n, seed, scale, mount, approach)
    if cache is not None and Path(cache).is_file():
        with open(cache, "rb") as f:
            stored = pickle.load(f)
        if isinstance(stored, tuple) and len(stored) == 2 and stored[0] == key:
            _say(progress, f"{preset}: {n} prepared frames read from {cache}")
            return stored[1]
    _say(progress, f"{preset}: rendering {n} frames (seed {seed}) before timing")
    fs = prepare_frames(
        preset, n, seed, scale=scale, mount=mount, approach=approach, progress=progress
    )
    if cache is not None:
        Path(cache).parent.mkdir(parents=True, exist_ok=True)
        with open(cache, "wb") as f:
            pickle.dump((key, fs), f, protocol=pickle.HIGHEST_PROTOCOL)
    return fs


def run_preset(
    preset: str,
    *,
    frames: int = DEFAULT_FRAMES,
    seed: int = 0,
    scale: float = 1.0,
    warmup: int = 5,
    mount: bool = False,
    approach: int = 0,
    open3d: bool = True,
    open3d_variants: Sequence[str] = ("matched", "plain"),
    stream_calls: int = 0,
    startup: bool = True,
    memory_frames: int = 20,
    config: DetectorConfig | None = None,
    frames_cache: str | Path | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Benchmark one preset; a JSON-able report (see the module docstring).

    ``frames_cache``: a pickle file of the prepared frames, written on the first run and read
    by later ones (repeated runs then skip the rendering; use only files you wrote).
    ``approach``: frames from that many approach runs (:func:`prepare_frames`), the detector
    reset at the start of each run (with ``floor.track`` on, the floor is then tracked)."""
    cfg = config or DetectorConfig()
    load_start = _loadavg()
    rss_before = rss_mb()
    fs = cached_frames(
        frames_cache,
        preset,
        frames,
        seed,
        scale=scale,
        mount=mount,
        approach=approach,
        progress=progress,
    )
    dfs = fs.depth_frames
    detector = PalletDetector(cfg)
    _say(progress, f"{preset}: timing detect on {len(dfs)} frames ({fs.width}×{fs.height})")
    for f in dfs[: max(0, warmup)]:  # first calls load code (numba cache, lazy imports)
        detector.detect(f)
    gc.collect()
    rss_timing = rss_mb()
    # Neither the rendering's transient peak nor the first-call loading is the detector's
    # steady state: the peak is measured over the timed pass alone.
    peak_reset = reset_peak_rss()
    detector.reset()
    # Scored frame by frame and not kept: 200 results held through the pass made the
    # garbage collector traverse the whole heap mid-pass (a 40 ms collection, and 14 smaller
    # ones, in 200 d435 frames), which a stream, dropping its results, does not see.
    scorer = DetectionScorer()
    run = time_detector(
        detector,
        dfs,
        warmup=0,
        resets=fs.run_starts,
        keep_results=False,
        on_result=lambda k, r: scorer.add(fs.frames[k], r),
    )
    rss_peak_timed = max_rss_mb() if peak_reset else float("nan")
    timings = summarize_run(run)
    accuracy = scorer.summary()
    del run
    memory = measure_python_peak(detector, dfs, memory_frames)
    memory["rss_mb"] = round(rss_mb(), 2)
    memory["rss_before_frames_mb"] = round(rss_before, 2)
    memory["rss_before_timing_mb"] = round(rss_timing, 2)
    memory["rss_peak_timed_mb"] = round(rss_peak_timed, 2)
    # What the timed detect pass added on top of the frames and the loaded libraries.
    memory["rss_peak_timed_over_start_mb"] = round(rss_peak_timed - rss_timing, 2)
    memory["frames_mb"] = round(fs.nbytes / 2**20, 2)
    memory["max_rss_mb"] = round(max_rss_mb(), 2)
    report: dict[str, Any] = {
        "preset": preset,
        "width": fs.width,
        "height": fs.height,
        "frames": len(dfs),
        "warmup": warmup,
        "seed": seed,
        "scale": scale,
        "floor": "mount" if mount else ("tracked" if cfg.floor.track else "fitted"),
        "approach_runs": fs.approach,
        "prepare_s": round(fs.prepare_s, 2),
        "timings_ms": timings,
        "accuracy": accuracy,
        "memory": memory,
        "jit_signatures": jit_signatures(),
        # Per run: other people may commit or edit the core while a long benchmark runs.
        "git": _git_state(),
    }
    if startup:
        _say(progress, f"{preset}: start-up in fresh interpreters")
        report["startup"] = measure_startup(dfs[0])
    if stream_calls > 0:
        _say(progress, f"{preset}: streaming {stream_calls} calls")
        report["streaming"] = stream(detector, dfs, stream_calls, progress=progress)
    if open3d:
        _say(
            progress,
            f"{preset}: Open3D reference on the same {len(dfs)} frames, and the parts it"
            " leaves out in numpy",
        )
        o3d = run_open3d(fs, cfg, variants=open3d_variants, complete=True)
        if o3d.get("available"):
            _compare(o3d, timings)
        report["open3d"] = o3d
        report["memory"]["max_rss_mb_with_open3d"] = round(max_rss_mb(), 2)
    report["load_avg"] = {
        "start": load_start,
        "end": _loadavg(),
    }
    report["targets"] = check_targets(report)
    return report


def run_benchmark(
    presets: Sequence[str] = PRESETS,
    *,
    stream_preset: str | None = None,
    stream_calls: int = 0,
    repeat: int = 1,
    progress: Progress | None = None,
    **kwargs: Any,
) -> dict[str, Any]:
    """Benchmark several presets in this process, ``repeat`` times each (merged with
    :func:`median_of_runs`); streaming on ``stream_preset`` only (default the first), in
    the first repeat. ``kwargs`` go to :func:`run_preset`."""
    unknown = [p for p in presets if p not in PRESETS]
    if unknown:
        raise ValueError(f"bench: unknown preset(s) {unknown}; choose from {list(PRESETS)}")
    target = stream_preset or (presets[0] if presets else None)
    out: dict[str, Any] = {"environment": environment(), "presets": {}}
    runs: dict[str, list[dict[str, Any]]] = {p: [] for p in presets}
    for k in range(max(1, repeat)):
        for p in presets:  # repeat-major: a burst of load hits every preset alike
            calls = stream_calls if p == target and k == 0 else 0
            runs[p].append(run_preset(p, stream_calls=calls, progress=progress, **kwargs))
    for p in presets:
        out["presets"][p] = median_of_runs(runs[p]) if len(runs[p]) > 1 else runs[p][0]
    out["environment"]["load_avg_end"] = _loadavg()
    return out


def _merge(values: list[Any]) -> Any:
    first = values[0]
    if isinstance(first, dict):
        keys = dict.fromkeys(k for v in values if isinstance(v, dict) for k in v)
        return {k: _merge([v[k] for v in values if isinstance(v, dict) and k in v]) for k in keys}
    nums = [v for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
    if isinstance(first, float) and len(nums) == len(values):
        finite = [float(v) for v in nums if np.isfinite(v)]
        return round(float(np.median(finite)), 4) if finite else first
    return first  # counts, names, lists (RSS samples, single runs): the first run's


def median_of_runs(reports: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Several reports of one preset merged: every float (times, ratios, memory) is the
    median over the runs, everything else the first run's; ``runs_wall_median_ms`` and
    ``runs_load_avg`` keep each run's headline and load; targets are re-checked."""
    if not reports:
        raise ValueError("bench: no runs to merge")
    merged = _merge(list(reports))
    merged["repeats"] = len(reports)
    merged["runs_wall_median_ms"] = [r["timings_ms"]["wall"]["median"] for r in reports]
    merged["runs_load_avg"] = [r.get("load_avg") for r in reports]
    merged["runs_git"] = [r.get("git") for r in reports]
    first_git = reports[0].get("git")
    merged["git"] = first_git  # not a key-wise mix of the runs' states
    merged["code_changed_between_runs"] = any(r.get("git") != first_git for r in reports)
    merged["targets"] = check_targets(merged)
    return merged


# ------------------------------------------------------------------------ report
def _f(x: Any, nd: int = 2) -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and not np.isfinite(x):
        return "–"
    return f"{x:.{nd}f}" if isinstance(x, float) else str(x)


def _o3d_variant(report: dict[str, Any], name: str) -> dict[str, Any] | None:
    o = report.get("open3d") or {}
    return o.get("variants", {}).get(name) if o.get("available") else None


def format_markdown(report: dict[str, Any]) -> str:
    """The report of :func:`run_benchmark` (or the CLI) as Markdown tables."""
    env = report.get("environment", {})
    lines = ["# palletpose benchmark", ""]
    lines.append(
        f"- machine: {env.get('cpu')} ({env.get('cpu_count')} CPUs, affinity "
        f"{env.get('affinity')}), load average {env.get('load_avg')} → "
        f"{env.get('load_avg_end')}"
    )
    lines.append(
        f"- Python {env.get('python')}, numpy {env.get('numpy')}, scipy {env.get('scipy')}, "
        f"numba {env.get('numba') or 'not installed'}"
        + (" (disabled by PALLETPOSE_NO_NUMBA)" if env.get("numba_disabled") else "")
    )
    lines.append(f"- threads: {env.get('thread_env')}; git {env.get('git')}")
    lines.append("")
    lines.append(
        "| preset | size | frames | median ms | p95 ms | p99 ms | recall | precision | "
        "Open3D ms matched / plain | speedup matched / plain | peak Python MB | max RSS MB "
        "| targets |"
    )
    lines.append("|" + "---|" * 13)
    for name, r in report.get("presets", {}).items():
        w = r["timings_ms"]["wall"]
        vm, vp = _o3d_variant(r, "matched"), _o3d_variant(r, "plain")
        o_ms = " / ".join(_f(v["timings_ms"]["wall"]["median"]) if v else "–" for v in (vm, vp))
        o_x = " / ".join(_f(v["speedup"], 2) + "×" if v else "–" for v in (vm, vp))
        targets = ", ".join(
            f"{k} {'✓' if v['ok'] else '✗'}" for k, v in r.get("targets", {}).items()
        )
        lines.append(
            f"| {name} | {r['width']}×{r['height']} | {r['frames']} | {_f(w['median'])} | "
            f"{_f(w['p95'])} | {_f(w['p99'])} | {_f(r['accuracy']['recall'], 3)} | "
            f"{_f(r['accuracy']['precision'], 3)} | {o_ms} | {o_x} | "
            f"{_f(r['memory']['python_peak_mb_max'], 1)} | {_f(r['memory']['max_rss_mb'], 0)} | "
            f"{targets or '–'} |"
        )
    for name, r in report.get("presets", {}).items():
        t = r["timings_ms"]
        o = r.get("open3d") or {}
        variants = o.get("variants", {}) if o.get("available") else {}
        runs = f", median of {r['repeats']} runs" if r.get("repeats", 1) > 1 else ""
        if r.get("approach_runs"):
            runs = f", {r['approach_runs']} approach runs{runs}"
        lines += ["", f"## {name} ({r['width']}×{r['height']}, floor {r['floor']}{runs})", ""]
        lines.append(
            "| stage | median ms | p95 ms | p99 ms |"
            + "".join(f" Open3D {v} median ms |" for v in variants)
        )
        lines.append("|---|---|---|---|" + "---|" * len(variants))
        for s, v in t.items():
            refs = []
            for ov in variants.values():
                key = "total" if s == "common_stages" else s
                refs.append(ov["timings_ms"].get(key, {}).get("median") if s != "total" else None)
            lines.append(
                f"| {s} | {_f(v['median'], 3)} | {_f(v['p95'], 3)} | {_f(v['p99'], 3)} |"
                + "".join(f" {_f(x, 3)} |" for x in refs)
            )
        if o and not o.get("available"):
            lines += ["", f"Open3D reference skipped: {o.get('reason')}"]
        for vname, ov in variants.items():
            lines += [
                "",
                f"Open3D {o['version']} {vname} ({o['threads']} thread): ratio "
                f"palletpose/Open3D {_f(ov['ratio'], 3)}, speedup {_f(ov['speedup'], 2)}× on "
                f"the whole call, {_f(ov['speedup_common_stages'], 2)}× on the common stages; "
                f"mean work per frame {ov['work_mean']}.",
            ]
            if "completed" in ov:
                c = ov["completed"]
                lines[-1] += (
                    f" Completed with the numpy time of the stages it has no operation for "
                    f"({', '.join(c['stages_added'])}: median {_f(c['added_ms']['median'])} ms"
                    f" a frame): {_f(c['wall']['median'])} ms, p99 {_f(c['wall']['p99'])}; "
                    f"speedup {_f(ov.get('speedup_completed'), 2)}× on the whole call."
                )
            if "completed_whole" in ov:
                c = ov["completed_whole"]
                parts = ", ".join(f"{k} {_f(v['median'], 2)}" for k, v in c["parts_ms"].items())
                lines[-1] += (
                    f" The whole pipeline (Open3D's part and, in numpy, every part it leaves "
                    f"out; medians ms: {parts}): {_f(c['wall']['median'])} ms, p99 "
                    f"{_f(c['wall']['p99'])}; speedup {_f(ov.get('speedup_whole'), 2)}× on the "
                    f"whole call, like for like."
                )
        m = r["memory"]
        lines += [
            "",
            f"Memory: peak Python allocation per detect {_f(m['python_peak_mb_max'], 2)} MB "
            f"(median {_f(m['python_peak_mb_median'], 2)}); RSS before timing "
            f"{_f(m.get('rss_before_timing_mb'), 0)} MB (with {_f(m['frames_mb'], 0)} MB of "
            f"prepared frames), peak during the timed pass {_f(m.get('rss_peak_timed_mb'), 0)} "
            f"MB (+{_f(m.get('rss_peak_timed_over_start_mb'), 1)} MB); process max RSS "
            f"{_f(m['max_rss_mb'], 0)} MB (rendering included).",
        ]
        su = r.get("startup")
        if su:
            lines.append(
                f"Start-up (fresh interpreter, median of {su['repeats']}): interpreter "
                f"{_f(su['interpreter_ms'], 0)} ms, import {_f(su['import_ms'], 0)} ms, detector "
                f"{_f(su['detector_init_ms'], 1)} ms, first frame {_f(su['first_frame_ms'], 1)} "
                f"ms, second {_f(su['second_frame_ms'], 1)} ms; process max RSS "
                f"{_f(su['max_rss_mb'], 0)} MB."
            )
        st = r.get("streaming")
        if st:
            lines.append(
                f"Streaming {st['calls']} calls over {st['distinct_frames']} frames in "
                f"{_f(st['elapsed_s'], 0)} s: RSS {_f(st['rss_start_mb'], 1)} → "
                f"{_f(st['rss_end_mb'], 1)} MB (growth {_f(st['growth_mb'], 2)} MB, "
                f"{_f(st['growth_after_first_chunk_mb'], 2)} MB after the first "
                f"{st['sample_every']}; {'flat' if st['flat'] else 'NOT flat'}), median "
                f"{_f(st['timings_ms']['median'], 2)} ms, p99 {_f(st['timings_ms']['p99'], 2)} "
                f"ms; JIT signatures {st['jit_signatures_before']} → "
                f"{st['jit_signatures_after']}."
            )
        la = r.get("load_avg") or {}
        lines.append(f"Load average at start / end: {la.get('start')} / {la.get('end')}.")
        lines.append(f"Code: {r.get('git')}.")
        if r.get("repeats", 1) > 1:
            lines.append(
                f"Runs: median wall ms {r['runs_wall_median_ms']}, load averages "
                f"{[x.get('start') if x else None for x in r['runs_load_avg']]}."
            )
            if r.get("code_changed_between_runs"):
                lines.append(f"**Warning: the code changed between runs**: {r['runs_git']}.")
    return "\n".join(lines) + "\n"
