"""What every command shares: error reporting, JSON output, progress on a terminal, command registration."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

import typer

from tofnav_cli.errors import TofnavError
from tofnav_cli.text import printable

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
)


def register_all(app: typer.Typer) -> None:
    """Attach every command module to the app (each module defines ``register(app)``)."""
    import importlib

    for name in COMMAND_MODULES:
        importlib.import_module(f"tofnav_cli.cli.{name}").register(app)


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


def interrupted(exc: BaseException) -> bool:
    """Ctrl-C, also when it surfaced as another exception (a compiled kernel returns a SystemError)."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return True
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return False


def guarded(func: Any) -> Any:
    """Decorator for command bodies: a TofnavError becomes one line on stderr and its exit code."""
    import functools

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except TofnavError as error:
            if interrupted(error):
                raise  # a reader that wrapped the interrupt: the root command reports it
            raise fail(error) from None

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
