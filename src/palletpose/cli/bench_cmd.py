"""``palletpose bench``: time the detector on fixed-seed simulated frames, stage by stage.

Each preset runs in a fresh child interpreter started with ``OPENBLAS_NUM_THREADS=1``,
``OMP_NUM_THREADS=1``, ``MKL_NUM_THREADS=1`` (and ``PALLETPOSE_NO_NUMBA=1`` for
``--no-numba``): BLAS, OpenMP and the core read these when they load, and this process has
already imported numpy and the core by the time a command runs. The work itself is
:mod:`palletpose.bench`.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import typer

from palletpose.cli import app

__all__ = ["bench"]


@app.command()
def bench(
    preset: str = typer.Option("all", help="d435 (848×480), oakd_pro (1280×720), tof, all."),
    frames: int = typer.Option(200, "--frames", min=1, help="Timed frames per preset."),
    open3d: bool = typer.Option(
        True, "--open3d/--no-open3d", help="Also time the Open3D reference pipeline."
    ),
    stream_calls: int = typer.Option(
        10000, "--stream", min=0, help="Streaming detect calls (RSS every 500); 0 skips."
    ),
    stream_preset: str | None = typer.Option(
        None, "--stream-preset", help="Preset to stream (default: the first one run)."
    ),
    json_out: Path | None = typer.Option(None, "--json", help="Write the full report here."),
    md_out: Path | None = typer.Option(None, "--markdown", help="Write Markdown tables here."),
    numba: bool = typer.Option(
        True, "--numba/--no-numba", help="--no-numba sets PALLETPOSE_NO_NUMBA=1 for the run."
    ),
    seed: int = typer.Option(0, help="Seed of the frame set."),
    warmup: int = typer.Option(5, min=0, help="Untimed frames before timing."),
    scale: float = typer.Option(1.0, min=0.1, max=2.0, help="Render at this resolution factor."),
    mount: bool = typer.Option(
        False, "--mount/--no-mount", help="Pass the camera mount (no floor fit)."
    ),
    approach: int = typer.Option(
        0,
        "--approach",
        min=0,
        help="Frames from this many approach runs (a camera driving up to the pallet), in "
        "order, the detector reset per run; 0: independent scenes.",
    ),
    track_floor: bool | None = typer.Option(
        None,
        "--track-floor/--no-track-floor",
        help="Set floor.track (refine the previous frame's floor); default: the config's.",
    ),
    startup: bool = typer.Option(
        True, "--startup/--no-startup", help="Time import and first frame in fresh interpreters."
    ),
    pin: int | None = typer.Option(
        None, "--pin", help="Pin the runs to this CPU (os.sched_setaffinity)."
    ),
    config: Path | None = typer.Option(None, "--config", help="Detector config YAML."),
    repeat: int = typer.Option(
        1, "--repeat", min=1, help="Runs per preset; floats reported as the median of runs."
    ),
) -> None:
    """Benchmark ``detect``: per-stage median/p95/p99, recall, memory, start-up, streaming
    RSS, and the ratio to the Open3D reference — single-threaded, frames rendered first."""
    from rich.console import Console

    from palletpose.bench import NO_NUMBA_ENV, PRESETS, THREAD_ENV

    console = Console()
    err = Console(stderr=True)
    presets = list(PRESETS) if preset == "all" else [p.strip() for p in preset.split(",")]
    bad = [p for p in presets if p not in PRESETS]
    if bad or (stream_preset is not None and stream_preset not in presets):
        err.print(
            f"[red]error:[/red] unknown or unselected preset {bad or stream_preset}; choose "
            f"from {', '.join(PRESETS)} or all"
        )
        raise typer.Exit(2)
    if config is not None and not config.is_file():
        err.print(f"[red]error:[/red] {config}: no such config file")
        raise typer.Exit(2)
    streamed = stream_preset or presets[0]
    env = dict(os.environ)
    env.update(THREAD_ENV)
    if numba:
        env.pop(NO_NUMBA_ENV, None)
    else:
        env[NO_NUMBA_ENV] = "1"
    report: dict[str, Any] = {"environment": None, "presets": {}}
    runs: dict[str, list[dict[str, Any]]] = {p: [] for p in presets}
    with tempfile.TemporaryDirectory(prefix="palletpose-bench-") as tmp:
        # Repeat-major, each run a fresh interpreter; frames rendered once, then read back.
        for k, p in ((k, p) for k in range(repeat) for p in presets):
            if repeat > 1:
                err.print(f"[bench] run {k + 1}/{repeat}: {p}", highlight=False)
            spec = {
                "preset": p,
                "frames": frames,
                "seed": seed,
                "scale": scale,
                "warmup": warmup,
                "mount": mount,
                "approach": approach,
                "track_floor": track_floor,
                "open3d": open3d,
                "stream_calls": stream_calls if p == streamed and k == 0 else 0,
                "startup": startup,
                "config": str(config) if config else None,
                "pin": pin,
                # Only repeats read frames back; a single run keeps its memory to itself.
                "frames_cache": str(Path(tmp) / f"{p}.frames.pkl") if repeat > 1 else None,
            }
            spec_path, out_path = Path(tmp) / f"{p}.spec.json", Path(tmp) / f"{p}.{k}.json"
            spec_path.write_text(json.dumps(spec))
            cmd = [
                sys.executable,
                "-c",
                "from palletpose.cli.bench_cmd import _child; _child()",
                str(spec_path),
                str(out_path),
            ]
            rc = subprocess.run(cmd, env=env).returncode
            if rc != 0 or not out_path.is_file():
                err.print(f"[red]error:[/red] the {p} run failed (exit {rc})")
                raise typer.Exit(1)
            child = json.loads(out_path.read_text())
            if report["environment"] is None:
                report["environment"] = child["environment"]
            report["environment"]["load_avg_end"] = child["report"]["load_avg"]["end"]
            runs[p].append(child["report"])
    from palletpose.bench import median_of_runs

    for p in presets:
        report["presets"][p] = median_of_runs(runs[p]) if repeat > 1 else runs[p][0]
    _print_report(console, report)
    report = _finite(report)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(report, indent=1) + "\n")
        console.print(f"report written to {json_out}")
    if md_out is not None:
        from palletpose.bench import format_markdown

        md_out.parent.mkdir(parents=True, exist_ok=True)
        md_out.write_text(format_markdown(report))
        console.print(f"Markdown written to {md_out}")


def _child() -> None:
    """One preset in this (fresh) interpreter: ``argv`` = spec JSON, output JSON."""
    spec = json.loads(Path(sys.argv[1]).read_text())
    from palletpose.bench import environment, pin_cpu, run_preset
    from palletpose.config import DetectorConfig

    pin_cpu(spec.pop("pin"))  # before any work, so the start-up probes inherit it
    cfg_path = spec.pop("config")
    cfg = DetectorConfig.from_yaml(cfg_path) if cfg_path else DetectorConfig()
    if spec.get("track_floor") is not None:
        cfg.floor.track = bool(spec["track_floor"])
    env = environment()
    report = run_preset(
        spec.pop("preset"),
        frames=spec["frames"],
        seed=spec["seed"],
        scale=spec["scale"],
        warmup=spec["warmup"],
        mount=spec["mount"],
        approach=spec.get("approach", 0),
        open3d=spec["open3d"],
        stream_calls=spec["stream_calls"],
        startup=spec["startup"],
        config=cfg,
        frames_cache=spec["frames_cache"],
        progress=lambda m: print(f"[bench] {m}", file=sys.stderr, flush=True),
    )
    Path(sys.argv[2]).write_text(json.dumps({"environment": env, "report": report}))


def _finite(x: Any) -> Any:
    """NaN and inf become null: the JSON report stays standard JSON."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def _ms(x: Any, nd: int = 2) -> str:
    if not isinstance(x, int | float) or not math.isfinite(x):
        return "–"
    return f"{x:.{nd}f}"


def _print_report(console: Any, report: dict[str, Any]) -> None:
    from rich.table import Table

    env = report["environment"] or {}
    console.print(
        f"[bold]palletpose bench[/bold]: {env.get('cpu')} ({env.get('cpu_count')} CPUs, "
        f"affinity {env.get('affinity')}), load {env.get('load_avg')} → "
        f"{env.get('load_avg_end')}; threads {env.get('thread_env')}; numba "
        f"{env.get('numba') or 'not installed'}"
        + (" (PALLETPOSE_NO_NUMBA=1)" if env.get("numba_disabled") else "")
        + f"; git {env.get('git')}",
        highlight=False,
    )
    summary = Table(title="detect, whole call (wall ms)")
    for col in ("preset", "size", "frames", "median", "p95", "p99", "recall", "precision"):
        summary.add_column(col, justify="left" if col == "preset" else "right")
    versus = Table(title="Open3D reference (median ms) and memory")
    for col in (
        "preset",
        "O3D matched",
        "O3D plain",
        "speedup m / p",
        "common / completed / whole",
        "peak Py MB",
        "max RSS MB",
    ):
        versus.add_column(col, justify="left" if col == "preset" else "right")
    targets: list[str] = []
    for name, r in report["presets"].items():
        w = r["timings_ms"]["wall"]
        summary.add_row(
            name,
            f"{r['width']}×{r['height']}",
            str(r["frames"]),
            _ms(w["median"]),
            _ms(w["p95"]),
            _ms(w["p99"]),
            _ms(r["accuracy"]["recall"], 3),
            _ms(r["accuracy"]["precision"], 3),
        )
        o = r.get("open3d") or {}
        vs = [o.get("variants", {}).get(v) for v in ("matched", "plain")]
        versus.add_row(
            name,
            *(_ms(v["timings_ms"]["wall"]["median"]) if v else "–" for v in vs),
            " / ".join(_ms(v["speedup"]) + "×" if v else "–" for v in vs),
            " / ".join(
                _ms(o[k]) + "×" if k in o else "–"
                for k in ("speedup_common_stages", "speedup_completed", "speedup_whole")
            ),
            _ms(r["memory"]["python_peak_mb_max"], 1),
            _ms(r["memory"]["max_rss_mb"], 0),
        )
        for k, v in r.get("targets", {}).items():
            mark = "[green]met[/green]" if v["ok"] else "[red]missed[/red]"
            targets.append(f"{name}: {k} {mark} ({_ms(v['value'])})")
    console.print(summary)
    console.print(versus)
    if targets:
        console.print("targets: " + "; ".join(targets), highlight=False)
    for name, r in report["presets"].items():
        o = r.get("open3d") or {}
        variants = o.get("variants", {}) if o.get("available") else {}
        runs = f", median of {r['repeats']} runs" if r.get("repeats", 1) > 1 else ""
        if r.get("approach_runs"):
            runs = f", {r['approach_runs']} approach runs{runs}"
        t = Table(title=f"{name} per stage (ms; floor {r['floor']}{runs})")
        t.add_column("stage")
        for col in ("median", "p95", "p99"):
            t.add_column(col, justify="right")
        for v in variants:
            t.add_column(f"Open3D {v}", justify="right")
        for s, v in r["timings_ms"].items():
            key = "total" if s == "common_stages" else s
            refs = [
                _ms(ov["timings_ms"].get(key, {}).get("median"), 3) if s != "total" else "–"
                for ov in variants.values()
            ]
            t.add_row(s, _ms(v["median"], 3), _ms(v["p95"], 3), _ms(v["p99"], 3), *refs)
        console.print(t)
        if o and not o.get("available"):
            console.print(f"[yellow]Open3D comparison skipped:[/yellow] {o.get('reason')}")
        m = r["memory"]
        console.print(
            f"memory: peak Python allocation per detect {_ms(m['python_peak_mb_max'])} MB; RSS "
            f"{_ms(m.get('rss_before_timing_mb'), 0)} MB before timing ({_ms(m['frames_mb'], 0)} "
            f"MB of frames), timed-pass peak +{_ms(m.get('rss_peak_timed_over_start_mb'), 1)} MB; "
            f"process max RSS {_ms(m['max_rss_mb'], 0)} MB (rendering included)",
            highlight=False,
        )
        su = r.get("startup")
        if su:
            console.print(
                f"start-up: import {_ms(su['import_ms'], 0)} ms, first frame "
                f"{_ms(su['first_frame_ms'], 1)} ms (second {_ms(su['second_frame_ms'], 1)} ms), "
                f"interpreter {_ms(su['interpreter_ms'], 0)} ms, RSS {_ms(su['max_rss_mb'], 0)} MB",
                highlight=False,
            )
        st = r.get("streaming")
        if st:
            console.print(
                f"streaming: {st['calls']} calls, RSS {_ms(st['rss_start_mb'], 1)} → "
                f"{_ms(st['rss_end_mb'], 1)} MB (growth {_ms(st['growth_mb'])} MB, "
                f"{_ms(st['growth_after_first_chunk_mb'])} MB after the first chunk: "
                + ("[green]flat[/green]" if st["flat"] else "[red]growing[/red]")
                + f"), JIT signatures {st['jit_signatures_before']} → "
                f"{st['jit_signatures_after']}, median {_ms(st['timings_ms']['median'])} ms",
                highlight=False,
            )
