"""The ``tofnav`` command: a thin typer layer over the pure core.

Each command group lives in its own module and is imported when it runs, so ``--help`` stays fast.
Known errors end as one line on stderr with exit code 2 (bad input) or 1 (the work failed).
"""

from __future__ import annotations

import typer

from tofnav_cli import __version__
from tofnav_cli.cli import common

app = typer.Typer(
    name="tofnav",
    help="Time-of-Flight camera recordings: calibration, obstacle and hole detection, costmaps, plans.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"tofnav {__version__}")
        raise typer.Exit


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    """tofnav: batch processing of ToF camera recordings."""


common.register_all(app)


def main() -> None:
    """Console entry point."""
    app()
