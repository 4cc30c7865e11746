"""Check that a change leaves the detector's output exactly as it was (for exact speed-ups).

    python benchmarks/compare_records.py save REF.pkl [--frames 120] [--presets d435,tof]
    python benchmarks/compare_records.py compare REF.pkl

``save`` runs the default detector on the benchmark frames of each preset (those of
``palletpose bench``, seed 0) and stores every detection (type, face, pose, pockets, width,
yaw, diagnostics) and every rejection record (stage, reason, value, threshold, candidate,
centre, details). ``compare`` runs the current code on the same frames and reports the
frames whose detections or rejection records differ, bit for bit; it exits with status 1 if
any do. To compare two commits, save with one checked out (or ``PYTHONPATH`` at a worktree's
``src``) and compare with the other. ``--cache DIR`` keeps the rendered frames between runs.

``compare --atol M`` is for changes that round differently (reassociated sums, a polynomial
exponential) and should change nothing else: detections must agree in type, face and count,
and rejection records in stage, reason and candidate, frame by frame; poses, pockets, widths,
yaws and rejection values within ``M`` (metres, degrees, the value's own unit). It reports the
largest differences it saw, and exits with status 1 on any frame outside them.

Run ``compare`` twice after a change to the compiled kernels: numba's code as compiled in the
process that first needs it and as loaded from its cache afterwards can round differently in
the last bits (poses within ~4e-14 m; the same outcomes), so the first run after a change may
report differences that the second does not. Compare like with like (both runs from a warm
cache).
"""

from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path
from typing import Any

import numpy as np

from palletpose import PalletDetector
from palletpose.bench import FrameSet, cached_frames

__all__ = ["main", "records"]


def _frames(preset: str, n: int, cache: Path | None) -> FrameSet:
    """The benchmark frames of ``preset`` (seed 0), kept under ``cache`` between runs."""
    return cached_frames(None if cache is None else cache / f"{preset}_{n}.frames.pkl", preset, n)


def records(fs: FrameSet) -> list[tuple[list[Any], list[str]]]:
    """Per frame: the detections' exact values and the rejection records' reprs."""
    det = PalletDetector()
    out = []
    for frame in fs.frames:
        r = det.detect(frame.depth)
        dets = [
            (
                d.pallet_type,
                d.face,
                np.asarray(d.T_camera_pallet).tobytes(),
                np.asarray(d.pockets).tobytes(),
                d.face_width_m,
                d.yaw_deg,
                repr(d.diagnostics),
            )
            for d in r.detections
        ]
        rejs = [
            repr((j.stage, j.reason, j.value, j.threshold, j.candidate, j.center, j.details))
            for j in r.rejected
        ]
        near_dets = [
            (
                (d.pallet_type, d.face),
                np.concatenate(
                    [
                        np.asarray(d.T_camera_pallet, float).ravel(),
                        np.asarray(d.pockets, float).ravel(),
                        [d.face_width_m, d.yaw_deg],
                    ]
                ),
            )
            for d in r.detections
        ]
        near_rejs = [
            ((j.stage, j.reason, j.candidate), np.asarray([j.value], float)) for j in r.rejected
        ]
        out.append((dets, rejs, near_dets, near_rejs))
    return out


def _near_differences(want: list, got: list) -> tuple[bool, float]:
    """Whether two frames' (keys, values) lists agree in their keys, and the largest
    difference of their values (inf where the keys disagree)."""
    if [k for k, _ in want] != [k for k, _ in got]:
        return False, float("inf")
    worst = 0.0
    for (_, a), (_, b) in zip(want, got, strict=True):
        both = np.isfinite(a) & np.isfinite(b)
        if not np.array_equal(np.isfinite(a), np.isfinite(b)):
            return True, float("inf")
        if both.any():
            worst = max(worst, float(np.max(np.abs(a[both] - b[both]))))
    return True, worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", choices=("save", "compare"))
    ap.add_argument("reference", type=Path)
    ap.add_argument("--frames", type=int, default=120, help="frames per preset (save)")
    ap.add_argument("--presets", default="d435,oakd_pro,tof", help="comma list (save)")
    ap.add_argument("--cache", type=Path, default=None, help="keep rendered frames here")
    ap.add_argument(
        "--atol",
        type=float,
        default=None,
        help="compare: the same outcomes, values within this tolerance (not bit for bit)",
    )
    args = ap.parse_args(argv)
    if args.mode == "save":
        ref = {}
        for preset in args.presets.split(","):
            fs = _frames(preset, args.frames, args.cache)
            ref[preset] = records(fs)
            print(f"{preset}: {len(fs.frames)} frames recorded")
        with args.reference.open("wb") as f:
            pickle.dump(ref, f)
        return 0
    if not args.reference.exists():
        print(f"reference: {args.reference} does not exist (run 'save' first)", file=sys.stderr)
        return 2
    with args.reference.open("rb") as f:
        ref = pickle.load(f)
    differing = 0
    for preset, want in ref.items():
        got = records(_frames(preset, len(want), args.cache))
        if args.atol is not None:
            if len(want[0]) < 4:
                print(f"{preset}: the reference predates --atol; save it again", file=sys.stderr)
                return 2
            outcome, beyond, worst_det, worst_rej = [], [], 0.0, 0.0
            for i, (a, b) in enumerate(zip(want, got, strict=True)):
                same_d, wd = _near_differences(a[2], b[2])
                same_r, wr = _near_differences(a[3], b[3])
                if not (same_d and same_r):
                    outcome.append(i)
                    continue
                worst_det, worst_rej = max(worst_det, wd), max(worst_rej, wr)
                if max(wd, wr) > args.atol:
                    beyond.append(i)
            differing += len(outcome) + len(beyond)
            print(
                f"{preset}: {len(want)} frames; outcomes differ in {len(outcome)}"
                f"{' ' + str(outcome[:10]) if outcome else ''}, values beyond {args.atol:g} in "
                f"{len(beyond)}{' ' + str(beyond[:10]) if beyond else ''}; largest differences:"
                f" detections {worst_det:.3g}, rejection values {worst_rej:.3g}"
            )
            continue
        det_diff = [i for i, (a, b) in enumerate(zip(want, got, strict=True)) if a[0] != b[0]]
        rej_diff = [i for i, (a, b) in enumerate(zip(want, got, strict=True)) if a[1] != b[1]]
        differing += len(set(det_diff) | set(rej_diff))
        print(
            f"{preset}: {len(want)} frames; detections differ in {len(det_diff)}"
            f"{' ' + str(det_diff[:10]) if det_diff else ''}, rejection records in "
            f"{len(rej_diff)}{' ' + str(rej_diff[:10]) if rej_diff else ''}"
        )
    return 1 if differing else 0


if __name__ == "__main__":
    raise SystemExit(main())
