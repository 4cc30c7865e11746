"""How far the detector finds a pallet: simulated frames of one pallet at growing distance.

    python benchmarks/range_reach.py [--sensor d435] [--distances 3.5,4,4.5,5,5.5]
        [--set points.depth_max_m=4.0]

Per distance, 36 frames: EPAL and ISO 1200×1000, both faces, yaw −20 / 0 / +20°, camera
0.15 m (level), 0.5 m (pitched 5°) and 1 m (10°) high, 0.1 m to the side, the sensor's noise
model, floor fitted. Detections are matched to the truth as the benchmark matches them (one to
one, centre within 0.15 m, normal within 15°).
The figures behind ``docs/detector.md``'s "Settings that trade range or recall for speed": the
range the default ``points.depth_max_m`` keeps within reach.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from palletpose import PalletDetector
from palletpose.bench import BenchFrame, score_detections
from palletpose.config import DetectorConfig
from palletpose.sim import PlacedPallet, Scene, camera_pose, get_sensor, make_frame, noise_from_name

__all__ = ["main", "reach"]

_FACES = (
    ("epal", "short"),
    ("epal", "long"),
    ("iso_1200x1000", "short"),
    ("iso_1200x1000", "long"),
)
_YAWS = (-20.0, 0.0, 20.0)
_CAMERAS = ((0.15, 0.0), (0.5, 5.0), (1.0, 10.0))  # height m, pitch down deg


def reach(
    sensor_name: str, distances: list[float], config: DetectorConfig | None = None
) -> list[dict[str, float]]:
    """Per distance: frames, found, and the median centre error (mm) of those found."""
    sensor = get_sensor(sensor_name)
    noise = noise_from_name("default", sensor)
    det = PalletDetector(config)
    out = []
    for dist in distances:
        frames, results = [], []
        for ptype, face in _FACES:
            for yaw in _YAWS:
                for cam_h, pitch in _CAMERAS:
                    pallet = PlacedPallet.facing(ptype, face, dist, 0.1, np.radians(yaw))
                    T = camera_pose(0.0, 0.0, cam_h, 0.0, np.radians(pitch))
                    rng = np.random.default_rng([len(frames), 7])
                    sim = make_frame(Scene(pallets=[pallet]), T, sensor, noise, rng)
                    frames.append(BenchFrame(sim.to_depth_frame(mount=False), sim.gt, {}))
                    results.append(det.detect(frames[-1].depth))
        acc = score_detections(frames, results)  # the benchmark's one-to-one matching
        out.append(
            {
                "distance_m": dist,
                "frames": len(frames),
                "found": acc["true_positives"],
                "center_error_mm_median": acc["center_error_mm_median"],
            }
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sensor", default="d435")
    ap.add_argument("--distances", default="3.5,4,4.5,5,5.5", help="comma list, m")
    ap.add_argument("--set", default="", help="section.field=value[,...] config overrides")
    args = ap.parse_args(argv)
    try:
        distances = [float(x) for x in args.distances.split(",")]
    except ValueError:
        print(
            f"--distances: expected a comma list of metres, got {args.distances!r}", file=sys.stderr
        )
        return 2
    config = None
    if args.set:
        from compare_configs import parse_config  # the same NAME=a.b=v syntax

        try:
            config = parse_config(f"cfg={args.set}")[1]
        except ValueError as e:
            print(f"--set: {e}", file=sys.stderr)
            return 2
    try:
        rows = reach(args.sensor, distances, config)
    except ValueError as e:
        print(f"--sensor: {e}", file=sys.stderr)
        return 2
    print("| distance m | found | centre error mm (median) |\n|---|---|---|")
    for r in rows:
        print(
            f"| {r['distance_m']:g} | {r['found']}/{r['frames']} | "
            f"{r['center_error_mm_median']:.1f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
