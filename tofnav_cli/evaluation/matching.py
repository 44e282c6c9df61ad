"""Which truth belongs to which run: the recording's digest, kept by both, or else its name.

A run's MCAP keeps the digest of its input in its ``tofnav`` metadata record (``input_digest``, with
``input`` its path); a synthetic recording's truth keeps the digest of the recording it was written
with (``recording_digest`` in truth.json, with ``recording`` its file name). Scoring a run against the
truth of another recording gives a table of zeros that looks like a result, so it is refused unless
the caller forces it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from tofnav_cli.errors import InputError
from tofnav_cli.io.run_metadata import tofnav_metadata
from tofnav_cli.io.truth_layout import TRUTH_SUFFIX


@dataclass(frozen=True)
class RunIdentity:
    """What a run says about its input."""

    path: Path
    input: str | None
    digest: str | None

    @property
    def input_name(self) -> str | None:
        return Path(self.input).name if self.input else None


@dataclass(frozen=True)
class TruthIdentity:
    """What a truth directory says about its recording."""

    path: Path
    recording: str | None
    digest: str | None

    @property
    def name(self) -> str:
        """The recording's file name: truth.json's ``recording``, or the directory's name without ``.truth``."""
        return self.recording or self.path.name.removesuffix(TRUTH_SUFFIX)


def run_identity(run: Path) -> RunIdentity:
    meta = tofnav_metadata(run) or {}
    return RunIdentity(run, meta.get("input"), meta.get("input_digest"))


def truth_identity(truth_dir: Path) -> TruthIdentity:
    try:
        meta = json.loads((truth_dir / "truth.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        meta = {}
    recording, digest = meta.get("recording"), meta.get("recording_digest")
    return TruthIdentity(
        truth_dir, str(recording) if recording else None, str(digest) if isinstance(digest, str) else None
    )


def check_same_recording(run: RunIdentity, truth: TruthIdentity) -> None:
    """Refuse (InputError) a truth written for another recording than the run's input.

    Digests decide when both are known; otherwise the recording's file name, when both are known.
    """
    if run.digest and truth.digest:
        if run.digest != truth.digest:
            raise InputError(
                f"{run.path}: its input {run.input} ({_short(run.digest)}) is not the recording of "
                f"{truth.path} ({truth.name}, {_short(truth.digest)}); --force scores it anyway"
            )
        return
    if run.input_name and truth.recording and run.input_name != truth.recording:
        raise InputError(
            f"{run.path}: its input {run.input} is not the recording of {truth.path} ({truth.recording}); "
            "--force scores it anyway"
        )


def _short(digest: str) -> str:
    return digest[: len("sha256:") + 12]


def find_truths(truth_dir: Path) -> list[TruthIdentity]:
    """Every truth directory (a folder holding truth.json) in or under ``truth_dir``, in name order."""
    if not truth_dir.is_dir():
        raise InputError(f"{truth_dir}: not a directory (expected a folder of truth directories, NAME.truth/)")
    found = sorted({p.parent for p in truth_dir.rglob("truth.json")})
    if not found:
        raise InputError(f"{truth_dir}: holds no truth directory (no truth.json in it or below)")
    return [truth_identity(path) for path in found]


def match_truth(run: RunIdentity, truths: list[TruthIdentity]) -> tuple[TruthIdentity | None, str]:
    """The truth of the run's recording and how it was found (``digest`` or ``name``), or (None, "")."""
    if run.digest:
        for truth in truths:
            if truth.digest == run.digest:
                return truth, "digest"
    names = {run.input_name, run.path.name}
    stem = recording_stem(run.path.name)
    for truth in truths:
        if truth.name in names or recording_stem(truth.name) == stem:
            return truth, "name"
    return None, ""


def recording_stem(name: str) -> str:
    """A recording's name without its suffix, as a batch names its outputs (``DIR/<stem>.mcap``)."""
    return name.removesuffix(".bag").removesuffix(".mcap").removesuffix(".db3") or name
