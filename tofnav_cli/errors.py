"""The two kinds of failure a user sees: bad input (exit 2) and work that failed (exit 1)."""

from __future__ import annotations


class TofnavError(Exception):
    """Base of the errors tofnav reports as one line."""

    exit_code = 1


class InputError(TofnavError):
    """The input or the usage is wrong: names the file, topic or frame and what was expected."""

    exit_code = 2


class WorkFailed(TofnavError):
    """The input was fine but the work could not be done (no path, a quality gate failed)."""

    exit_code = 1
