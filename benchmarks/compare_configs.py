"""Detector configurations compared on the same frames, interleaved frame by frame.

    python benchmarks/compare_configs.py --preset d435 default= range4=points.depth_max_m=4.0
    python benchmarks/compare_configs.py --preset all --repeat 2 default= mine=my.yaml

Each configuration is ``NAME=`` (the defaults), ``NAME=PATH.yaml`` (``DetectorConfig.from_yaml``)
or ``NAME=section.field=value[,section.field=value...]``; the first is the baseline. One
detector per configuration runs on every benchmark frame (those of ``palletpose bench``,
seed 0; the floor fitted unless ``--mount``), the configurations in a rotating order, so a
slower stretch of the machine falls on all of them alike: on this VM, whose speed drifts by a
fifth between runs, that is what makes a 5 % difference visible. Reported per configuration:
the whole call's median / p95 / p99 (ms), the median over frames of its time divided by the
baseline's on the same frame, the stage medians, and recall, precision and median centre
error (the benchmark's matching). A speed figure, not a test: run it alone, single thread
(the script sets the thread variables before numpy loads).
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from palletpose.bench import STAGES, FrameSet, prepare_frames, score_detections  # noqa: E402
from palletpose.config import DetectorConfig  # noqa: E402
from palletpose.core.detector import PalletDetector  # noqa: E402

__all__ = ["compare", "main", "parse_config"]

PRESETS = ("d435", "oakd_pro", "tof")


def parse_config(spec: str) -> tuple[str, DetectorConfig]:
    """``NAME=``, ``NAME=PATH.yaml`` or ``NAME=a.b=v[,a.b=v]`` as (name, config)."""
    name, sep, rest = spec.partition("=")
    if not sep or not name:
        raise ValueError(f"config {spec!r}: expected NAME=, NAME=PATH.yaml or NAME=a.b=value")
    if not rest:
        return name, DetectorConfig()
    if rest.endswith((".yaml", ".yml")):
        return name, DetectorConfig.from_yaml(rest)
    data: dict[str, Any] = {}
    for item in rest.split(","):
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"config {name}: expected section.field=value, got {item!r}")
        node = data
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = yaml.safe_load(value)
    try:
        return name, DetectorConfig.model_validate(data)
    except ValueError as e:
        raise ValueError(f"config {name}: {e}") from e


def compare(
    fs: FrameSet, configs: list[tuple[str, DetectorConfig]], repeat: int = 1, warmup: int = 3
) -> dict[str, dict[str, Any]]:
    """Time every configuration on every frame of ``fs``, interleaved; see the module doc."""
    dets = {name: PalletDetector(cfg) for name, cfg in configs}
    names = list(dets)
    for d in dets.values():
        for f in fs.frames[:warmup]:
            d.detect(f.depth)
    wall: dict[str, list[float]] = {k: [] for k in names}
    stages: dict[str, dict[str, list[float]]] = {k: {s: [] for s in STAGES} for k in names}
    results: dict[str, list[Any]] = {k: [] for k in names}
    for rep in range(repeat):
        for i, f in enumerate(fs.frames):
            j = (i + rep) % len(names)
            for name in names[j:] + names[:j]:
                t = time.perf_counter_ns()
                r = dets[name].detect(f.depth)
                wall[name].append((time.perf_counter_ns() - t) / 1e6)
                for s in STAGES:
                    stages[name][s].append(r.timings_ms.get(s, 0.0))
                if rep == 0:
                    results[name].append(r)
    base = np.asarray(wall[names[0]])
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        w = np.asarray(wall[name])
        acc = score_detections(fs.frames, results[name])
        out[name] = {
            "median_ms": float(np.median(w)),
            "p95_ms": float(np.percentile(w, 95)),
            "p99_ms": float(np.percentile(w, 99)),
            "ratio_to_baseline": float(np.median(w / base)),
            "stages_ms": {s: float(np.median(v)) for s, v in stages[name].items()},
            "recall": acc["recall"],
            "precision": acc["precision"],
            "center_error_mm_median": acc["center_error_mm_median"],
        }
    return out


def _table(preset: str, res: dict[str, dict[str, Any]]) -> str:
    lines = [
        f"### {preset}",
        "",
        "| config | median ms | p95 | p99 | per-frame ratio | recall | precision | centre mm |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in res.items():
        lines.append(
            f"| {name} | {r['median_ms']:.2f} | {r['p95_ms']:.2f} | {r['p99_ms']:.2f} | "
            f"{r['ratio_to_baseline']:.3f} | {r['recall']:.3f} | {r['precision']:.3f} | "
            f"{r['center_error_mm_median']:.2f} |"
        )
    stage_line = "; ".join(
        f"{name}: " + " ".join(f"{s} {v:.2f}" for s, v in r["stages_ms"].items())
        for name, r in res.items()
    )
    return "\n".join([*lines, "", f"Stage medians (ms) — {stage_line}", ""])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("configs", nargs="+", help="NAME=, NAME=PATH.yaml or NAME=a.b=value")
    ap.add_argument("--preset", default="d435", help="d435, oakd_pro, tof, a comma list or all")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=1, help="passes over the frames")
    ap.add_argument("--scale", type=float, default=1.0, help="render smaller (smoke tests)")
    ap.add_argument(
        "--mount", action="store_true", help="frames carry the exact camera mount: no floor fit"
    )
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = ap.parse_args(argv)
    try:
        configs = [parse_config(s) for s in args.configs]
    except ValueError as e:
        print(e, file=sys.stderr)
        return 2
    if len({n for n, _ in configs}) != len(configs):
        print("configs: names must differ", file=sys.stderr)
        return 2
    presets = PRESETS if args.preset == "all" else tuple(args.preset.split(","))
    report: dict[str, Any] = {}
    for preset in presets:
        try:
            fs = prepare_frames(preset, args.frames, seed=0, scale=args.scale, mount=args.mount)
        except (KeyError, ValueError) as e:
            print(f"--preset {preset}: {e}", file=sys.stderr)
            return 2
        report[preset] = compare(fs, configs, repeat=args.repeat)
        print(_table(preset + (" (known mount)" if args.mount else ""), report[preset]))
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
