"""Where the ground truth of a synthetic recording or capture lives: ``OUT.truth/`` beside ``OUT``."""

from __future__ import annotations

from pathlib import Path

TRUTH_SUFFIX = ".truth"


def truth_dir_for(recording_path: Path | str) -> Path:
    """``OUT`` (trailing slash dropped) plus ``.truth``."""
    return Path(str(recording_path).rstrip("/") + TRUTH_SUFFIX)
