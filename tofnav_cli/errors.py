"""The two kinds of failure a user sees: bad input (exit 2) and work that failed (exit 1)."""

from __future__ import annotations

from pathlib import Path


class TofnavError(Exception):
    """Base of the errors tofnav reports as one line."""

    exit_code = 1


class InputError(TofnavError):
    """The input or the usage is wrong: names the file, topic or frame and what was expected."""

    exit_code = 2


class WorkFailed(TofnavError):
    """The input was fine but the work could not be done (no path, a quality gate failed)."""

    exit_code = 1


def read_input(path: Path | str, what: str, fmt: str) -> bytes:
    """The bytes of an input file; a missing path, a directory or an unreadable file is an InputError
    naming the path and ``what`` was expected (a ``fmt`` file)."""
    try:
        return Path(path).read_bytes()
    except FileNotFoundError as exc:
        raise InputError(f"{path}: {what} not found") from exc
    except IsADirectoryError as exc:
        raise InputError(f"{path}: is a directory, expected a {what} ({fmt})") from exc
    except OSError as exc:
        raise InputError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from exc
