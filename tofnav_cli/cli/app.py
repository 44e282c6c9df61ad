"""The ``tofnav`` command: a thin typer layer over the pure core.

Each command group lives in its own module and is imported when it runs, so ``--help`` stays fast.
Known errors end as one line on stderr with exit code 2 (bad input) or 1 (the work failed); so do
click's usage errors (unknown flags, values out of range, missing arguments); Ctrl-C ends with one
line and exit code 130.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Annotated, Any

import typer

# typer carries its own copy of click: its exceptions are these, not the click package's
from typer._click.core import Context
from typer._click.exceptions import ClickException, NoArgsIsHelpError
from typer.core import TyperGroup

from tofnav_cli import __version__
from tofnav_cli.cli import common

INTERRUPTED = 130


class _Root(TyperGroup):
    """The root command: usage errors and interruptions as one line instead of click's or rich's blocks."""

    def main(  # type: ignore[override]
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        try:
            result = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
            code = result if isinstance(result, int) else 0
        except NoArgsIsHelpError as exc:
            code = exc.exit_code  # typer printed the help already
        except ClickException as exc:
            common.print_error(usage_message(exc))
            code = exc.exit_code
        except typer.Abort:
            code = _interrupted().exit_code
        if standalone_mode:
            sys.exit(code)
        return code

    def make_context(self, *args: Any, **kwargs: Any) -> Any:
        try:
            return super().make_context(*args, **kwargs)
        except KeyboardInterrupt:
            raise _interrupted() from None

    def invoke(self, ctx: Context) -> Any:
        try:
            return super().invoke(ctx)
        except BaseException as exc:
            cause = common.interruption(exc)
            if cause is None:
                raise
            raise _interrupted(cause) from None


def _interrupted(cause: KeyboardInterrupt | None = None) -> typer.Exit:
    if isinstance(cause, common.Terminated):
        common.echo("tofnav: error: terminated (SIGTERM); partial outputs removed", err=True)
        return typer.Exit(common.TERMINATED_EXIT)
    common.echo("tofnav: interrupted", err=True)
    return typer.Exit(INTERRUPTED)


def usage_message(exc: ClickException) -> str:
    """click's message with the command it is about and where its usage is described, on one line."""
    ctx: typer.Context | None = getattr(exc, "ctx", None)
    message = " ".join(exc.format_message().split())
    given = _rejected_value(exc)
    if given is not None:
        message = f"{message} (given {given})"
    if ctx is None:
        return message
    command = ctx.command_path.partition(" ")[2]
    where = f"{command}: " if command else ""
    return f"{where}{message} (see 'tofnav {command + ' ' if command else ''}--help')"


def _rejected_value(exc: ClickException) -> object | None:
    """The value a range check refused: typer validates through pydantic, whose error keeps the input."""
    errors = getattr(exc.__cause__, "errors", None)
    try:
        return errors()[0]["input"] if callable(errors) else None
    except (IndexError, KeyError, TypeError):
        return None


app = typer.Typer(
    name="tofnav",
    cls=_Root,
    help="Time-of-Flight camera recordings: calibration, obstacle and hole detection, costmaps, plans.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=common.MARKUP,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"tofnav {__version__}")
        raise typer.Exit


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version.")
    ] = False,
) -> None:
    """tofnav: batch processing of ToF camera recordings."""


common.register_all(app)


def main() -> None:
    """Console entry point."""
    try:
        app(prog_name="tofnav")
    except KeyboardInterrupt as exc:  # while typer builds the command, before any work
        code = _interrupted(exc).exit_code
    except SystemExit as exc:
        if exc.code not in (INTERRUPTED, common.TERMINATED_EXIT):
            raise
        code = int(exc.code)
    else:
        return
    # the temporaries are gone already; an interrupt that landed in Python code an extension ran
    # while importing makes the interpreter kill itself with SIGINT after finalization instead
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
