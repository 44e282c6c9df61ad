"""The ``tofnav`` metadata record of an MCAP that tofnav wrote: version, command line, configuration,
input and its digest, run options (io/writer.py ``provenance``)."""

from __future__ import annotations

from pathlib import Path

RECORD = "tofnav"


def tofnav_metadata(path: Path) -> dict[str, str] | None:
    """The record's entries, or None when the file is no MCAP or holds no such record."""
    from mcap.reader import make_reader

    try:
        with path.open("rb") as handle:
            for record in make_reader(handle).iter_metadata():
                if record.name == RECORD:
                    return dict(record.metadata)
    except Exception:  # the mcap library raises several unrelated types for files it cannot read
        return None
    return None
