"""Each stage's mean time with the compiled kernels and in the pure-numpy path, side by side.

    taskset -c 1 python benchmarks/stage_means.py d435 [--frames 200] [--cache DIR]

Runs the default detector on the benchmark frames of a preset (those of ``palletpose
bench``, seed 0) twice, with ``_kernels.HAVE_NUMBA`` on and off (read at call time by every
stage), and prints each stage's mean over the frames, their ratio, and the time outside the
stage timers (the glue: rejections, suppression, the result). The means add up, which the
report's medians do not: this is the table that shows where a whole-call ratio comes from.
"""

from __future__ import annotations

import argparse
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np

from palletpose import PalletDetector
from palletpose.bench import STAGES, FrameSet, cached_frames, numpy_path
from palletpose.core import _kernels

__all__ = ["main", "stage_means"]


def _frames(preset: str, n: int, cache: Path | None) -> FrameSet:
    """The benchmark frames of ``preset`` (seed 0), kept under ``cache`` between runs."""
    return cached_frames(None if cache is None else cache / f"{preset}_{n}.frames.pkl", preset, n)


def stage_means(fs: FrameSet, compiled: bool, warmup: int = 5) -> dict[str, float]:
    """Mean ms per frame of each stage, of the whole call (``wall``) and of the rest
    (``untimed``), with the compiled kernels on (where numba is) or off."""
    with nullcontext() if compiled else numpy_path():
        det = PalletDetector()
        for f in fs.frames[:warmup]:
            det.detect(f.depth)
        per: dict[str, list[float]] = {s: [] for s in (*STAGES, "wall", "untimed")}
        for f in fs.frames:
            t = time.perf_counter()
            r = det.detect(f.depth)
            wall = (time.perf_counter() - t) * 1e3
            staged = 0.0
            for s in STAGES:
                v = float(r.timings_ms.get(s, 0.0))
                per[s].append(v)
                staged += v
            per["wall"].append(wall)
            per["untimed"].append(wall - staged)
        return {k: float(np.mean(v)) for k, v in per.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("preset")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--cache", type=Path, default=None)
    args = ap.parse_args(argv)
    fs = _frames(args.preset, args.frames, args.cache)
    fast = stage_means(fs, compiled=True)
    slow = stage_means(fs, compiled=False)
    if not _kernels.HAVE_NUMBA:
        print("numba is not available: both columns are the numpy path")
    print(f"{args.preset}: {len(fs.frames)} frames, mean ms per frame")
    print(f"{'stage':12s} {'compiled':>9s} {'numpy':>9s} {'ratio':>7s}")
    for k in (*STAGES, "untimed", "wall"):
        a, b = fast[k], slow[k]
        ratio = f"{b / a:6.1f}×" if a > 0 else "      –"
        print(f"{k:12s} {a:9.3f} {b:9.3f} {ratio}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
