"""Groups of flags that many commands share, declared once (like argparse's parent parsers).

A decorator adds a group's options to a command's signature and hands the command one object that
holds their values, so each command declares only the flags that are its own::

    @with_shared("config", "json", "force")
    def command(path: InputPath, *, shared: Shared) -> None: ...
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


def with_options(name: str, options: Mapping[str, tuple[Any, Any]], build: Callable[..., Any]) -> Callable[[F], F]:
    """Add ``options`` (parameter -> (annotated type, default)) to a command; it receives
    ``build(**their values)`` as its parameter ``name``."""

    def decorate(func: F) -> F:
        signature = inspect.signature(func)
        kept = [_resolved(p, func) for p in signature.parameters.values() if p.name != name]
        added = [
            inspect.Parameter(option, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=annotation)
            for option, (annotation, default) in options.items()
        ]

        @functools.wraps(func)
        def command(*args: Any, **kwargs: Any) -> Any:
            given = {option: kwargs.pop(option, default) for option, (_, default) in options.items()}
            return func(*args, **{name: build(**given)}, **kwargs)

        command.__signature__ = signature.replace(parameters=[*kept, *added])  # type: ignore[attr-defined]
        command.__annotations__ = {p.name: p.annotation for p in [*kept, *added]}
        return command  # type: ignore[return-value]

    return decorate


def _resolved(parameter: inspect.Parameter, func: Callable[..., Any]) -> inspect.Parameter:
    """The parameter with its annotation evaluated, as typer needs it; a name known to the type checker
    only (another group's type, which an outer decorator takes out) stays a string."""
    annotation = parameter.annotation
    if not isinstance(annotation, str):
        return parameter
    namespace = getattr(inspect.unwrap(func), "__globals__", {})
    try:
        return parameter.replace(annotation=eval(annotation, namespace))
    except NameError:
        return parameter


@dataclass(frozen=True)
class Shared:
    """The shared flags a command was given (those it does not take keep their defaults)."""

    config: Path | None = None
    report: Path | None = None
    json_out: bool = False
    force: bool = False
    strict: bool = False


def with_shared(*names: str) -> Callable[[F], F]:
    """Give a command the shared flags ``names`` (config, report, json, force, strict) as ``shared``."""
    from tofnav_cli.cli.common import ConfigOption, ReportDir
    from tofnav_cli.cli.topic_options import ForceFlag, JsonFlag, StrictFlag

    table: dict[str, tuple[str, Any, Any]] = {
        "config": ("config", ConfigOption, None),
        "report": ("report", ReportDir, None),
        "json": ("json_out", JsonFlag, False),
        "force": ("force", ForceFlag, False),
        "strict": ("strict", StrictFlag, False),
    }
    options = {table[n][0]: table[n][1:] for n in names}
    return with_options("shared", options, Shared)
