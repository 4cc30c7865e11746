"""Pallets before noisy walls: does rejecting a wall's depth-noise fringe change a detection?

    python benchmarks/wall_fringe.py [--sensors d435,tof]

Per sensor, one pallet on the floor before an 8 m wall: the wall 2.5 / 3.5 / 4.5 m away, the
pallet's back 0.15 / 0.3 / 0.8 / 1.5 m in front of it, EPAL short and long and ISO 1200×1000
short faces, yaw −15 / 0 / +15°, camera 0.5 m high pitched 5°, the sensor's noise model; and
rows of 2–4 EPALs side by side (short faces in one plane, 5 cm apart) 0.1 / 0.3 m before a
wall 3 / 4 m away, two seeds each: a wide, dense face plane beside a wall.
Each frame is detected twice: as the detector does (weaker planes that are the fringe of a
rejected wall plane are not examined) and with that check off. The report counts the
frames whose detections differ (bit for bit), the pallets found either way (the benchmark's
one-to-one matching: centre within 0.15 m, normal within 15°) and the fringe planes rejected.
The figures behind ``core.detector._noise_fringe``'s thresholds.
"""

from __future__ import annotations

import argparse
import sys
from unittest import mock

import numpy as np

import palletpose.core.detector as detector_module
from palletpose import PalletDetector
from palletpose.bench import BenchFrame, score_detections
from palletpose.sim import (
    PlacedPallet,
    Scene,
    camera_pose,
    get_sensor,
    make_frame,
    noise_from_name,
    props,
)
from palletpose.types import DetectionResult

__all__ = ["main", "sweep"]

_FACES = (("epal", "short"), ("epal", "long"), ("iso_1200x1000", "short"))


def _key(res) -> list[tuple]:
    return [
        (d.pallet_type, d.face, np.asarray(d.T_camera_pallet).tobytes()) for d in res.detections
    ]


def _scenes():
    """(pallets, wall x) of every scene: single pallets, then rows."""
    for wall_x in (2.5, 3.5, 4.5):
        for gap in (0.15, 0.3, 0.8, 1.5):
            for ptype, face in _FACES:
                body = 0.8 if (ptype, face) == ("epal", "long") else 1.2  # depth behind the face
                for yaw in (-15.0, 0.0, 15.0):
                    pallet_x = wall_x - gap - body
                    if pallet_x >= 0.8:
                        yield (
                            [PlacedPallet.facing(ptype, face, pallet_x, 0.1, np.radians(yaw))],
                            wall_x,
                        )
    for wall_x in (3.0, 4.0):
        for gap in (0.1, 0.3):
            for count in (2, 3, 4):
                for _seed in range(2):
                    x = wall_x - gap - 1.2
                    ys = [(k - (count - 1) / 2) * 0.85 for k in range(count)]
                    yield [PlacedPallet.facing("epal", "short", x, y, 0.0) for y in ys], wall_x


def sweep(sensor_name: str) -> dict[str, int]:
    """Frames, pallets, pallets found with and without the fringe check (the benchmark's
    one-to-one matching), frames whose detections differ, and fringe planes rejected, for
    one sensor."""
    sensor = get_sensor(sensor_name)
    noise = noise_from_name("default", sensor)
    det = PalletDetector()
    frames: list[BenchFrame] = []
    with_check: list[DetectionResult] = []
    without: list[DetectionResult] = []
    for pallets, wall_x in _scenes():
        wall = props.wall((wall_x + 0.1, -4.0), (wall_x + 0.1, 4.0), height=2.0)
        T = camera_pose(0.0, 0.0, 0.5, 0.0, np.radians(5.0))
        rng = np.random.default_rng([len(frames), 11])
        sim = make_frame(Scene(pallets=pallets, boxes=[wall]), T, sensor, noise, rng)
        frames.append(BenchFrame(sim.to_depth_frame(mount=False), sim.gt, {}))
        with_check.append(det.detect(frames[-1].depth))
        with mock.patch.object(detector_module, "_noise_fringe", lambda *a: None):
            without.append(det.detect(frames[-1].depth))
    a = score_detections(frames, with_check)
    b = score_detections(frames, without)
    return {
        "frames": len(frames),
        "pallets": a["gt_scored"],
        "found": a["true_positives"],
        "found_without": b["true_positives"],
        "false_positives": a["false_positives"],
        "false_positives_without": b["false_positives"],
        "differ": sum(_key(x) != _key(y) for x, y in zip(with_check, without, strict=True)),
        "fringes": sum(
            j.reason.startswith("plane is the depth-noise fringe")
            for r in with_check
            for j in r.rejected
        ),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sensors", default="d435,tof", help="comma list of sensor presets")
    args = ap.parse_args(argv)
    print(
        "| sensor | frames | pallets | found (false positives) | without the check |"
        " frames that differ | fringes |"
    )
    print("|---|---|---|---|---|---|---|")
    for name in args.sensors.split(","):
        r = sweep(name)
        print(
            f"| {name} | {r['frames']} | {r['pallets']} | {r['found']} ({r['false_positives']})"
            f" | {r['found_without']} ({r['false_positives_without']}) | {r['differ']} |"
            f" {r['fringes']} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
