"""What tofnav wrote: its recordings carry a metadata record ``tofnav`` (writer.provenance).

A processed run holds the chain's outputs under ``/tofnav/`` beside its copy of the input frames
(``/tof/points``); a plan holds ``/tofnav/plan``. Recognising them lets ``info`` say what a file is and
lets ``process`` refuse to run the chain over its own output by mistake.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tofnav_cli.io.output_guard import MARKER

OUTPUT_PREFIX = "/tofnav/"
RUN_TOPIC = "/tofnav/filtered"
PLAN_TOPIC = "/tofnav/plan"


@dataclass(frozen=True)
class TofnavOutput:
    """A recording tofnav wrote: ``kind`` run, plan or recording (ingest, datasets synth, calibrate synth)."""

    kind: str
    version: str
    input: str | None

    def describe(self) -> str:
        made = {"run": "a processed run written by tofnav", "plan": "a plan written by tofnav"}
        text = made.get(self.kind, "a recording written by tofnav")
        return f"{text} {self.version}" + (f" from {self.input}" if self.input else "")


def _mcap_files(path: Path) -> list[Path]:
    if path.is_file() and path.suffix == ".mcap":
        return [path]
    if path.is_dir():
        return sorted(path.glob("*.mcap"))
    return []


def tofnav_output(path: Path) -> TofnavOutput | None:
    """What tofnav wrote at ``path`` (an MCAP file or a rosbag2 directory of MCAP), None for other files."""
    from mcap.reader import make_reader

    for file in _mcap_files(path):
        try:
            with file.open("rb") as handle:
                reader = make_reader(handle)
                meta = next((dict(r.metadata) for r in reader.iter_metadata() if r.name == MARKER), None)
                if meta is None:
                    return None
                summary = reader.get_summary()
                topics = {c.topic for c in summary.channels.values()} if summary is not None else set()
        except Exception:
            return None
        kind = "run" if RUN_TOPIC in topics else "plan" if PLAN_TOPIC in topics else "recording"
        return TofnavOutput(kind, meta.get("tofnav_version", "?"), meta.get("input"))
    return None
