"""``palletpose warmup``: compile the detector's kernels now, not on the first frames."""

from __future__ import annotations

from pathlib import Path

import typer

from palletpose.cli import app

__all__ = ["warmup_command"]


@app.command("warmup")
def warmup_command(
    config: Path | None = typer.Option(None, "--config", help="Detector config YAML."),
) -> None:
    """Compile (or load from numba's cache) the code of every detector path, on simulated
    frames: after an install this takes about a minute once; a deployment can run it when
    it is provisioned, so that no frame pays for it."""
    from rich.console import Console

    from palletpose import DetectorConfig
    from palletpose.warmup import warm_up

    console = Console()
    try:
        cfg = DetectorConfig.from_yaml(config) if config else DetectorConfig()
    except (OSError, ValueError) as e:
        Console(stderr=True).print(f"[red]error:[/red] {e}", highlight=False)
        raise typer.Exit(1) from None
    report = warm_up(cfg)
    if not report.compiled:
        console.print(
            f"numba is not installed: nothing to compile ({report.frames} frames in"
            f" {report.seconds:.1f} s on the numpy paths). pip install 'palletpose[fast]'",
            highlight=False,
        )
        return
    console.print(
        f"warmed up: {report.frames} frames in {report.seconds:.1f} s,"
        f" {report.signatures_after} compiled signatures loaded",
        highlight=False,
    )
