"""Times given on the command line: seconds since the start of the recording, or ``@SECONDS``.

``5`` and ``5.0`` mean five seconds after the recording's first message (``ros2 bag play --start-offset``
counts the same way); ``@1325376005.25`` is an absolute stamp in seconds since the Unix epoch (the
form GNU ``date -d @SECONDS`` reads). Messages give times back in seconds since the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tofnav_cli.errors import InputError

ABSOLUTE_PREFIX = "@"


@dataclass(frozen=True)
class TimeArg:
    """One time flag as given: ``seconds`` after the start, or since the epoch when ``absolute``."""

    flag: str
    seconds: float
    absolute: bool

    def stamp_ns(self, start_ns: int) -> int:
        """The stamp in nanoseconds, for a recording whose first message is at ``start_ns``."""
        if self.absolute:
            return round(self.seconds * 1e9)
        return start_ns + round(self.seconds * 1e9)

    def describe(self, start_ns: int) -> str:
        """``--at 5.000 s`` in the time since the start, whatever form was given."""
        return f"{self.flag} {since_start(self.stamp_ns(start_ns), start_ns)}"


def parse_time(text: str, flag: str) -> TimeArg:
    """A time flag's value; bad text, a negative or a non-finite time is an InputError."""
    value = text.strip()
    absolute = value.startswith(ABSOLUTE_PREFIX)
    number = value[len(ABSOLUTE_PREFIX) :] if absolute else value
    try:
        seconds = float(number)
    except ValueError:
        seconds = math.nan
    if not math.isfinite(seconds) or seconds < 0:
        raise InputError(
            f"{flag} {text!r}: expected seconds since the start of the recording (e.g. 5.5), "
            f"or {ABSOLUTE_PREFIX}SECONDS since the epoch (e.g. {ABSOLUTE_PREFIX}1700000000.5)"
        )
    return TimeArg(flag, seconds, absolute)


def since_start(stamp_ns: int, start_ns: int) -> str:
    """A stamp as seconds since the start of the recording, for messages."""
    return f"{(stamp_ns - start_ns) / 1e9:.3f} s"
