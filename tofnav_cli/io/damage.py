"""Damaged and cut recordings: the strict policy, warning lines, what a reader found, and bounded
decompression (docs/formats.md, "Damaged and cut recordings").

A reader that meets damage it can read past (a cut, a missing index, a damaged frame) records a
:class:`Damage` and prints one warning line, or raises an InputError when reading is strict
(``--strict``). The shared ``--strict`` option sets the policy for the run of a command.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path

from tofnav_cli.errors import InputError

_STRICT: ContextVar[bool] = ContextVar("tofnav_strict_reading", default=False)

# a chunk may expand this many times over its compressed size before its claimed size is doubted
MAX_EXPANSION = 1000
# below this, any expansion is accepted: memory stays within it whatever the ratio
UNCHECKED_BYTES = 256 * 1024 * 1024


def strict() -> bool:
    """True when damage is to be refused instead of read past."""
    return _STRICT.get()


@contextmanager
def strict_reading(value: bool) -> Iterator[None]:
    token = _STRICT.set(bool(value))
    try:
        yield
    finally:
        _STRICT.reset(token)


def warn(message: str) -> None:
    """One warning line on stderr."""
    text = " ".join(message.split())
    sys.stderr.write(f"tofnav: warning: {text}\n")
    sys.stderr.flush()


@dataclass
class Damage:
    """What a reader found wrong with a recording it could still read."""

    path: Path
    kind: str  # "cut" (the file ends inside a record or without its index) or "damaged frames"
    detail: str
    offset: int | None = None  # byte offset of the end of the last complete record
    size: int | None = None  # the file's size in bytes
    messages: int = 0  # complete messages read
    last_ns: int | None = None  # log time of the last complete message
    skipped: list[str] = field(default_factory=list)  # frames or messages left out, named

    def summary(self) -> dict[str, object]:
        return {
            "kind": self.kind,
            "detail": self.detail,
            "offset": self.offset,
            "size": self.size,
            "messages": self.messages,
            "last_ns": self.last_ns,
            "skipped": list(self.skipped),
        }

    def where(self) -> str:
        if self.offset is not None:
            return f"cut at byte {self.offset} of {self.size}"
        return self.kind

    def line(self, frames: int | None = None) -> str:
        """The warning or refusal: file, where the cut is, and what was read."""
        read = f"{frames} complete frames" if frames is not None else f"{self.messages} complete messages"
        if frames is not None and self.messages:
            read += f" ({self.messages} messages)"
        when = f", last message at {self.last_ns / 1e9:.3f} s" if self.last_ns is not None else ""
        skipped = f"; skipped {', '.join(self.skipped)}" if self.skipped else ""
        return f"{self.path}: {self.where()} ({self.detail}); read {read}{when}{skipped}"


def refuse_or_warn(damage: Damage, frames: int | None = None) -> None:
    """The strict policy applied to damage found: InputError when strict, else one warning line."""
    if strict():
        raise InputError(damage.line(frames) + " (refused: --strict)")
    warn(damage.line(frames))


def check_expansion(compressed: int, claimed: int, where: str) -> None:
    """Refuse a chunk whose claimed size is out of all proportion to its compressed size."""
    if claimed > UNCHECKED_BYTES and claimed > MAX_EXPANSION * max(compressed, 1):
        raise InputError(
            f"{where}: a chunk of {compressed} compressed bytes claims {claimed} bytes decompressed "
            f"(more than {MAX_EXPANSION} times its size): refused before decompressing"
        )


def decompress_bounded(data: bytes | memoryview, compression: str, size: int | None, where: str) -> bytes:
    """A chunk decompressed to at most ``size`` bytes (its claim), or to the bound of
    :func:`check_expansion` when the format claims no size; InputError when it holds more."""
    limit = size if size is not None else max(UNCHECKED_BYTES, MAX_EXPANSION * len(data))
    check_expansion(len(data), limit, where)
    if compression in ("", "none"):
        return bytes(data)
    if compression == "zstd":
        from backports.zstd import ZstdDecompressor

        zstd = ZstdDecompressor()
        out = zstd.decompress(data, max_length=limit)
        overflow = not zstd.eof and not zstd.needs_input
    elif compression == "lz4":
        import lz4.frame

        lz4d = lz4.frame.LZ4FrameDecompressor()
        out = lz4d.decompress(data, max_length=limit)
        overflow = not lz4d.eof and not lz4d.needs_input
    elif compression == "bz2":
        import bz2

        bz2d = bz2.BZ2Decompressor()
        out = bz2d.decompress(data, max_length=limit)
        overflow = not bz2d.eof and not bz2d.needs_input
    else:
        raise InputError(f"{where}: chunk compression '{compression}', expected zstd, lz4, bz2 or none")
    if overflow:
        raise InputError(f"{where}: a chunk decompresses to more than the {limit} bytes it claims")
    return bytes(out)


# 16.7 million pixels (4096 x 4096): far beyond any ToF camera, and a frame of it still fits in memory
MAX_FRAME_PIXELS = 1 << 24


def check_frame_size(width: int, height: int, where: str) -> None:
    """Refuse a claimed image size before anything of that size is allocated."""
    if width < 0 or height < 0 or width * height > MAX_FRAME_PIXELS:
        raise InputError(
            f"{where}: claims {width} x {height} pixels, more than the {MAX_FRAME_PIXELS} a frame may hold"
        )
