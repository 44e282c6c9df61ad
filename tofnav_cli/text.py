"""Strings from recordings, file names and configurations shown as data, never as markup or control codes.

A topic name, frame_id or file name may hold anything: ESC sequences that drive the terminal, a
newline that forges a table row or a second error line, rich markup (``[/red]``), matplotlib mathtext
(``$\\frac{``). Every place that shows such a string passes it through one of these functions; HTML
is escaped by the report template itself.
"""

from __future__ import annotations

import re

# C0 and C1 controls, DEL, the Unicode line and paragraph separators and the bidirectional
# overrides, which reorder what a terminal shows
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\u200e\u200f\u202a-\u202e\u2066-\u2069]")
_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t", "\x1b": "\\x1b"}


def _escaped(match: re.Match[str]) -> str:
    char = match.group()
    code = ord(char)
    return _NAMED.get(char) or (f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}")


def printable(value: object) -> str:
    """``value`` as one line of inert text: control characters become Python-style escapes."""
    return _CONTROL.sub(_escaped, str(value))


def for_rich(value: object) -> str:
    """``value`` for a rich renderable that parses markup: printable, brackets escaped."""
    from rich.markup import escape

    return escape(printable(value))


def for_figure(value: object) -> str:
    """``value`` for a matplotlib text: printable, and ``$`` escaped so that mathtext never parses it."""
    return printable(value).replace("$", r"\$")
