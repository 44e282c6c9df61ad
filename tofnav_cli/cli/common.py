"""What every command shares: error reporting, JSON output, progress on a terminal, command registration."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer

from tofnav_cli.errors import TofnavError
from tofnav_cli.text import printable

if TYPE_CHECKING:
    from tofnav_cli.config import Config

T = TypeVar("T")


COMMAND_MODULES = (
    "info",
    "ingest",
    "datasets",
    "calibrate",
    "process",
    "evaluate",
    "plan",
    "demo",
    "config_cmd",
    "compile",
)


def register_all(app: typer.Typer) -> None:
    """Attach every command module to the app (each module defines ``register(app)``)."""
    import importlib

    for name in COMMAND_MODULES:
        importlib.import_module(f"tofnav_cli.cli.{name}").register(app)


# help is printed as plain text: rich markup would take units such as [s] and [m] for its tags
MARKUP: Any = None


def group(help_text: str) -> typer.Typer:
    """A command group (``tofnav GROUP COMMAND``): help without markup, the group's help when bare."""
    return typer.Typer(help=help_text, no_args_is_help=True, rich_markup_mode=MARKUP)


ConfigOption = Annotated[
    Path | None, typer.Option("--config", metavar="FILE", help="A TOML file over the thesis defaults.")
]
ReportDir = Annotated[
    Path | None, typer.Option("--report", metavar="DIR", help="Directory for the HTML report (self-contained).")
]
MaxFrames = Annotated[int | None, typer.Option("--max-frames", metavar="N", min=1, help="Stop after N frames.")]


def output_option(help_text: str, metavar: str = "FILE") -> Any:
    """``-o/--output``, with what the command writes there as its help; ``metavar`` FILE, DIR or PATH
    (either)."""
    return typer.Option("-o", "--output", metavar=metavar, help=help_text)


def recording_output(text: str, several: bool = False, fmt: str | None = None) -> str:
    """``-o`` of a command that writes a recording, checked by the output guard's suffix rule; the
    path it chose is said on stderr."""
    from tofnav_cli.io.output_guard import recording_path

    chosen = recording_path(text, "-o", several, fmt)
    if chosen.note is not None:
        echo(f"tofnav: note: {chosen.note}", err=True)
    return chosen.path


def load_config_option(path: Path | None) -> Config:
    """The configuration of a command: the thesis defaults, then ``--config FILE.toml`` over them."""
    from tofnav_cli.config import load_config

    return load_config(path)


def echo(line: str, err: bool = False) -> None:
    """Print one line of results (or of diagnostics, ``err``) with its control characters escaped."""
    typer.echo(printable(line), err=err)


def echo_lines(text: str) -> None:
    """Print a block of several lines, each escaped."""
    for line in text.splitlines():
        echo(line)


def print_error(message: object) -> None:
    echo(f"tofnav: error: {message}", err=True)


def print_warning(message: object) -> None:
    echo(f"tofnav: warning: {message}", err=True)


def fail(error: TofnavError) -> typer.Exit:
    """Print a known error as one line and return the exit to raise."""
    print_error(error)
    return typer.Exit(error.exit_code)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every atomic writer discards its temporary on the way out."""


TERMINATED_EXIT = 128 + 15  # the shell's code for a process ended by SIGTERM


def _terminate(signum: int, frame: Any) -> None:
    raise Terminated


def interruption(exc: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C (or SIGTERM) behind an exception, also when it surfaced as another exception (a
    compiled kernel returns a SystemError, a reader may wrap it)."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def interrupted(exc: BaseException) -> bool:
    return interruption(exc) is not None


def guarded(func: Any) -> Any:
    """Decorator for command bodies: a TofnavError or an I/O failure becomes one line on stderr and its
    exit code; SIGTERM ends the command as Ctrl-C does, with exit 143."""
    import functools
    import signal
    import threading

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGTERM, _terminate) if main else None
        try:
            return func(*args, **kwargs)
        except TofnavError as error:
            if interrupted(error):
                raise  # a reader that wrapped the interrupt: the root command reports it
            raise fail(error) from None
        except OSError as error:
            from tofnav_cli.io.output_guard import describe_os_error

            raise fail(TofnavError(describe_os_error(error))) from None
        except Terminated:
            typer.echo("tofnav: error: terminated (SIGTERM); partial outputs removed", err=True)
            raise typer.Exit(TERMINATED_EXIT) from None
        finally:
            # None: a handler installed outside Python, which cannot be put back from here
            if main and previous is not None:
                signal.signal(signal.SIGTERM, previous)

    return wrapper


def print_json(obj: Any) -> None:
    typer.echo(json.dumps(obj, indent=2, sort_keys=True, default=_json_default))


def _json_default(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def progress(items: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
    """Wrap an iterable in a rich progress bar on stderr, only when stderr is a terminal."""
    if not sys.stderr.isatty():
        yield from items
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=total)
        for item in items:
            yield item
            bar.advance(task)
