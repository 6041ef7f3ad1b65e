"""The command line: `calbench calibrate ...`, `calbench evaluate ...`, `calbench sim ...`.

Each group's commands live in their own module and register on the Typer apps defined here.
Bad input (any CalbenchError) exits with status 2 and one clear line on stderr.
"""

from __future__ import annotations

import sys

import typer

from calbench.errors import CalbenchError

app = typer.Typer(
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    help="calbench: calibration workbench for vision-guided harvesting robots",
)
calibrate_app = typer.Typer(no_args_is_help=True, help="Run a calibration on files.")
evaluate_app = typer.Typer(no_args_is_help=True, help="Evaluate a result on other data.")
sim_app = typer.Typer(no_args_is_help=True, help="Simulator tools.")
app.add_typer(calibrate_app, name="calibrate")
app.add_typer(evaluate_app, name="evaluate")
app.add_typer(sim_app, name="sim")


def _register_commands() -> None:
    import importlib
    import pkgutil

    for info in pkgutil.iter_modules(__path__):
        if not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")


def main(argv: list[str] | None = None) -> None:
    """Entry point of the `calbench` script; exits 0 on success, 2 on bad input."""
    _register_commands()
    try:
        app(args=argv, prog_name="calbench")
    except CalbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
