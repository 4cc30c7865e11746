"""``palletpose detect``: the thin command over :mod:`palletpose.pipeline`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from palletpose.cli import app

__all__ = ["detect_command"]


def _fail(msg: str, code: int = 2) -> typer.Exit:
    from rich.console import Console

    Console(stderr=True).print(f"[red]error:[/red] {msg}", highlight=False)
    return typer.Exit(code)


@app.command("detect")
def detect_command(
    inputs: list[str] = typer.Argument(
        ...,
        help="Depth PNG/NPY files or folders, PCD/PLY clouds, ROS bags (.db3, .mcap, .bag, "
        "bag folders) or 'realsense[:SERIAL]'.",
        show_default=False,
    ),
    camera: Path | None = typer.Option(
        None,
        "--camera",
        "-c",
        help="camera_info YAML (default: camera_info.yaml beside the input).",
    ),
    output: str | None = typer.Option(
        None, "--output", "-o", help="JSON Lines of detections, one record per frame ('-': stdout)."
    ),
    csv_out: Path | None = typer.Option(None, "--csv", help="CSV, one row per detection."),
    bag_out: Path | None = typer.Option(
        None, "--bag-out", help="ROS 2 bag folder of Detection3DArray, PoseStamped, MarkerArray."
    ),
    bag_storage: str = typer.Option("sqlite3", "--bag-storage", help="sqlite3 or mcap."),
    viz: Path | None = typer.Option(None, "--viz", help="Rerun recording (.rrd) of the run."),
    overlay: Path | None = typer.Option(
        None, "--overlay", help="Folder for PNG overlays of detections on the depth images."
    ),
    config: Path | None = typer.Option(None, "--config", help="Detector config YAML."),
    up: str = typer.Option(
        "optical", "--up", help="Clouds: 'optical' (y down, z forward) or 'z' (z up)."
    ),
    mount: str | None = typer.Option(
        None,
        "--mount",
        help="T_base_camera: YAML/JSON file or inline (4x4, {xyz, rpy} or 'x y z roll pitch yaw').",
    ),
    depth_scale: float | None = typer.Option(
        None, "--depth-scale", help="Metres per unit of 16-bit depth (default 0.001)."
    ),
    topic: list[str] = typer.Option(
        [], "--topic", "-t", help="Bag topic to read (repeatable; a CameraInfo topic pairs)."
    ),
    base_frame: str | None = typer.Option(
        None, "--base-frame", help="TF frame of the robot base for the mount from /tf_static."
    ),
    reader: str | None = typer.Option(
        None, "--reader", help="Reader to use instead of the guess (see palletpose info)."
    ),
    track_floor: bool | None = typer.Option(
        None,
        "--track-floor/--no-track-floor",
        help="Frames of one moving camera: refine the previous frame's floor (floor.track; "
        "default: the config's, off).",
    ),
    diagnostics: bool = typer.Option(
        False, "--diagnostics", help="Include the floor and rejected candidates in records."
    ),
    max_frames: int | None = typer.Option(None, "--max-frames", help="Stop after N frames."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar, table or summary."),
) -> None:
    """Detect pallets in depth images, clouds, bags or a live camera."""
    from palletpose.config import DetectorConfig
    from palletpose.core.detector import PalletDetector
    from palletpose.io.base import ReaderOptions
    from palletpose.io.errors import InputError
    from palletpose.io.mount import read_mount
    from palletpose.io.registry import reader_names
    from palletpose.pipeline import DetectionPipeline

    if up in ("z", "z_up", "zup"):
        up = "z_up"
    elif up != "optical":
        raise _fail(f"--up must be 'optical' or 'z', got {up!r}")
    if reader is not None and reader not in reader_names():
        raise _fail(f"--reader {reader!r}: known readers are {', '.join(reader_names())}")
    try:
        cfg = DetectorConfig.from_yaml(config) if config else DetectorConfig()
        if track_floor is not None:
            cfg.floor.track = track_floor
        T_mount = read_mount(mount) if mount else None
        options = ReaderOptions(
            camera=str(camera) if camera else None,
            depth_scale=depth_scale,
            up=up,
            mount=T_mount,
            topics=tuple(topic),
            base_frame=base_frame,
        )
        detector = PalletDetector(cfg)
    except (InputError, ValueError) as e:
        raise _fail(str(e)) from None

    writers: list[Any] = []
    try:
        writers = _open_writers(output, csv_out, bag_out, bag_storage, viz, overlay)
    except (InputError, OSError, ValueError) as e:
        for w in writers:
            w.abort()
        raise _fail(str(e)) from None

    from rich.console import Console

    console = Console(stderr=output == "-")
    errors = Console(stderr=True)
    progress, on_open, on_frame = _progress(quiet, errors)
    rows: list[dict[str, Any]] = []

    def frame_done(outcome: Any) -> None:
        if on_frame is not None:
            on_frame(outcome)
        if len(rows) < 25:
            rows.append(outcome.record)

    pipeline = DetectionPipeline(
        inputs,
        detector=detector,
        writers=writers,
        options=options,
        reader=reader,
        diagnostics=diagnostics,
        max_frames=max_frames,
        on_frame=frame_done,
        on_open=on_open,
    )
    try:
        if progress is not None:
            with progress:
                summary = pipeline.run()
        else:
            summary = pipeline.run()
    except OSError as e:
        raise _fail(f"cannot write the output: {e}", 1) from None
    if not quiet:
        _report(console, rows, summary)
    if summary.ok == 0:
        if quiet:
            for msg in summary.first_errors[:3]:
                errors.print(f"[red]error:[/red] {msg}", highlight=False)
        raise typer.Exit(1)


def _open_writers(
    output: str | None,
    csv_out: Path | None,
    bag_out: Path | None,
    bag_storage: str,
    viz: Path | None,
    overlay: Path | None,
) -> list[Any]:
    from palletpose.io.writers import CsvWriter, JsonlWriter

    writers: list[Any] = []
    try:
        if output:
            writers.append(JsonlWriter(output))
        if csv_out:
            writers.append(CsvWriter(csv_out))
        if bag_out:
            from palletpose.io.bag_writer import ResultsBagWriter

            writers.append(ResultsBagWriter(bag_out, bag_storage))
        if viz:
            from palletpose.viz.rerun_viz import RerunWriter

            writers.append(RerunWriter(viz))
        if overlay:
            from palletpose.viz.overlay import OverlayWriter

            writers.append(OverlayWriter(overlay))
    except BaseException:
        for w in writers:
            w.abort()
        raise
    return writers


def _progress(quiet: bool, console: Any) -> tuple[Any, Any, Any]:
    if quiet or not console.is_terminal:
        return None, None, None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    )
    state: dict[str, Any] = {}

    def on_open(reader: Any) -> None:
        name = Path(reader.path).name or reader.path
        state["task"] = progress.add_task(name, total=reader.count())

    def on_frame(outcome: Any) -> None:
        if "task" in state:
            progress.advance(state["task"])

    return progress, on_open, on_frame


def _report(console: Any, rows: list[dict[str, Any]], summary: Any) -> None:
    from rich.table import Table

    if summary.frames <= 25:
        table = Table(title="detections", show_lines=False)
        for col in ("frame", "pallets", "best", "range m", "yaw°", "ms"):
            table.add_column(col, justify="right" if col in ("range m", "yaw°", "ms") else "left")
        for rec in rows:
            name = "/".join(Path(str(rec.get("source", ""))).parts[-2:])
            if rec.get("topic"):
                name = f"{rec['topic']} @ {rec.get('stamp_ns')}"
            if "error" in rec:
                table.add_row(name, "[red]error[/red]", "", "", "", "")
                continue
            dets = rec["detections"]
            if not dets:
                table.add_row(str(name), "0", "", "", "", f"{rec['timing_ms'].get('total', 0):.1f}")
                continue
            best = max(dets, key=lambda d: d["score"])
            rng = sum(c * c for c in best["face_center"]) ** 0.5
            table.add_row(
                str(name),
                str(len(dets)),
                f"{best['pallet_type']} {best['face']} {best['score']:.2f}",
                f"{rng:.2f}",
                f"{best['yaw_deg']:.1f}",
                f"{rec['timing_ms'].get('total', 0):.1f}",
            )
        console.print(table)
    t = summary.timing()
    types = ", ".join(f"{k} {v}" for k, v in sorted(summary.by_type.items())) or "none"
    line = (
        f"{summary.frames} frames: {summary.ok} read, {summary.errors} errors; "
        f"{summary.detections} pallets in {summary.with_detections} frames ({types})"
    )
    if t:
        line += f"; detector {t['mean']:.1f} ms mean, {t['p95']:.1f} ms p95"
    if summary.interrupted:
        line += " [yellow](interrupted)[/yellow]"
    console.print(line, highlight=False)
    if summary.errors:
        for msg in summary.first_errors:
            console.print(f"[red]error:[/red] {msg}", highlight=False)
