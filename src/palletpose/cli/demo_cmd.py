"""``palletpose demo``: detect pallets in the built-in simulated warehouse frame."""

from __future__ import annotations

from pathlib import Path

import typer

from palletpose.cli import app

__all__ = ["demo"]


@app.command()
def demo(
    seed: int = typer.Option(0, help="Noise seed of the simulated frame."),
    sensor: str = typer.Option("d435", help="Sensor preset: d435, d455, oakd_pro, tof, ideal."),
    noise: str = typer.Option("default", help="'default' (the sensor's noise) or 'ideal'."),
    mount: bool = typer.Option(
        False,
        "--mount/--no-mount",
        help="Give the detector the camera mount instead of fitting the floor.",
    ),
    save: Path | None = typer.Option(None, "--save", help="Write an overlay picture (PNG) here."),
    config: Path | None = typer.Option(None, "--config", help="Detector config YAML."),
) -> None:
    """Render the demo warehouse frame, detect pallets and compare with the ground truth."""
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from palletpose import DetectorConfig, PalletDetector
    from palletpose.sim import demo_frame

    console = Console()
    try:
        cfg = DetectorConfig.from_yaml(config) if config else DetectorConfig()
        frame = demo_frame(seed=seed, sensor=sensor, noise=noise)
    except ValueError as e:
        console.print(f"[red]error:[/red] {e}")
        raise typer.Exit(2) from None
    detector = PalletDetector(cfg)
    depth_frame = frame.to_depth_frame(mount=mount)
    # The first call in a process loads the compiled kernels; a stream pays that once.
    first_ms = detector.detect(depth_frame).timings_ms["total"]
    result = detector.detect(depth_frame)
    intr = frame.intrinsics
    console.print(
        f"[bold]palletpose demo[/bold]: simulated {sensor} frame {intr.width}×{intr.height}, "
        f"noise {noise}, seed {seed}; floor "
        + ("from the camera mount" if mount else "fitted automatically")
    )
    if result.floor is not None:
        fl = result.floor
        console.print(
            f"floor: camera height {fl.camera_height_m:.3f} m, pitch {fl.pitch_deg:.2f}°, "
            f"roll {fl.roll_deg:.2f}° ({fl.source}, {fl.inliers} inliers)"
        )
    table = Table(title="pallets: detection vs ground truth (camera optical frame)")
    for col in (
        "gt type/face",
        "detected",
        "score",
        "centre x y z (m)",
        "yaw °",
        "Δpos mm",
        "Δyaw °",
    ):
        table.add_column(
            col, justify="right" if col not in ("gt type/face", "detected") else "left"
        )
    used: set[int] = set()
    for g in frame.gt:
        c_gt = np.asarray(g["face_center"])
        best, best_d = None, 0.15
        for i, d in enumerate(result.detections):
            dist = float(np.linalg.norm(d.face_center - c_gt))
            if i not in used and dist < best_d:
                best, best_d = i, dist
        gt_name = f"{g['type']}/{g['face']}" + ("" if g.get("scored", True) else " (not scored)")
        if best is None:
            table.add_row(gt_name, "[red]missed[/red]", "", _fmt(c_gt), f"{_gt_yaw(g):.2f}", "", "")
            continue
        used.add(best)
        d = result.detections[best]
        dyaw = _angle_between_on_floor(d.face_normal, np.asarray(g["face_normal"]), d.floor_normal)
        table.add_row(
            gt_name,
            f"{d.pallet_type}/{d.face}",
            f"{d.score:.2f}",
            _fmt(d.face_center),
            f"{d.yaw_deg:.2f}",
            f"{1000 * best_d:.1f}",
            f"{dyaw:.2f}",
        )
    for i, d in enumerate(result.detections):
        if i not in used:
            table.add_row(
                "[red]none (false positive)[/red]",
                f"{d.pallet_type}/{d.face}",
                f"{d.score:.2f}",
                _fmt(d.face_center),
                f"{d.yaw_deg:.2f}",
                "",
                "",
            )
    console.print(table)
    stages = ", ".join(f"{k} {v:.1f}" for k, v in result.timings_ms.items() if k != "total")
    from palletpose.core._kernels import HAVE_NUMBA

    loading = ", loading compiled kernels" if HAVE_NUMBA else ""
    console.print(
        f"detector time {result.timings_ms['total']:.1f} ms per frame ({stages}; the first "
        f"call took {first_ms:.0f} ms{loading}); "
        f"{result.candidates} candidates, {len(result.rejected)} rejections, "
        f"{frame.decoys} decoy(s) in the scene"
    )
    if save is not None:
        from palletpose.io.png import write_png
        from palletpose.viz.overlay import render_overlay

        write_png(save, render_overlay(frame.depth, intr, result, frame.gt))
        console.print(f"overlay written to {save}")


def _fmt(v) -> str:
    return " ".join(f"{float(x):+.2f}" for x in v)


def _gt_yaw(g) -> float:
    import numpy as np

    from palletpose.geometry import yaw_deg_of

    return yaw_deg_of(-np.asarray(g["face_normal"]), np.asarray(g["floor_normal"]))


def _angle_between_on_floor(n_a, n_b, up) -> float:
    import numpy as np

    from palletpose.geometry import signed_angle_about

    return abs(float(np.degrees(signed_angle_about(n_b, n_a, up))))
