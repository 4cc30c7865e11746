"""The ``palletpose`` command line: a thin typer shell over the library.

Each command lives in its own module under ``palletpose.cli`` and registers itself on
``app``; heavy imports happen inside the commands so ``palletpose --help`` stays fast.
"""

from __future__ import annotations

import typer

__all__ = ["app", "main"]

app = typer.Typer(
    name="palletpose",
    help="Find pallets in depth frames and point clouds and estimate their pose.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Command modules; importing one registers its commands on ``app``.
_COMMAND_MODULES = (
    "palletpose.cli.detect_cmd",
    "palletpose.cli.demo_cmd",
    "palletpose.cli.config_cmd",
    "palletpose.cli.simulate_cmd",
    "palletpose.cli.evaluate_cmd",
    "palletpose.cli.bench_cmd",
    "palletpose.cli.info_cmd",
    "palletpose.cli.warmup_cmd",
)


def _register() -> None:
    import importlib

    for name in _COMMAND_MODULES:
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name != name:  # a command module exists but its import failed: say so
                raise


def main() -> None:
    _register()
    app()
