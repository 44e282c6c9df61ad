"""True obstacle cells seen well: by at least ``WELL_SEEN_RETURNS`` returns that the run's amplitude
filter kept.

A true obstacle cell can be asked for (:mod:`tofnav_cli.evaluation.visibility`) although every return
on it was darker than the amplitude threshold: the chain never had a point there. Recall over the
cells that enough kept returns saw separates what the detectors miss from what the amplitude filter
removed. A return is a pixel of the input recording with a range whose true ray met an obstacle
surface of the cell within the view range and above the climbable step, and whose measured amplitude
reached the threshold the run applied (recorded in the run's metadata as ``amplitude_filter``; for a run
of an older version, the configuration's fixed threshold). Where the run did not apply the filter,
every return counts.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.errors import TofnavError
from tofnav_cli.io.truth_layout import TRUTH_SUFFIX

WELL_SEEN_RETURNS = 20  # the kept returns a true obstacle cell needs to count as well seen


@dataclass(frozen=True)
class AppliedThreshold:
    """The amplitude threshold a run applied (None: no filter) and where that was read."""

    threshold: float | None
    source: str


def applied_threshold(run_meta: dict[str, str]) -> AppliedThreshold | str:
    """The run's amplitude threshold, or why it cannot be told."""
    if "amplitude_filter" in run_meta:
        applied = json.loads(run_meta["amplitude_filter"])
        if not applied.get("applied"):
            return AppliedThreshold(None, "run: amplitude filter not applied")
        return AppliedThreshold(float(applied["threshold"]), f"run: mode {applied.get('mode', 'threshold')}")
    config = json.loads(run_meta.get("configuration", "{}")).get("amplitude_filter", {})
    if not config:
        return "the run records no amplitude filter"
    if not config.get("enabled", True):
        return AppliedThreshold(None, "configuration: amplitude filter off")
    if config.get("mode", "threshold") != "threshold":
        return f"the run records no derived threshold (mode {config['mode']}, written before it was kept)"
    return AppliedThreshold(float(config["threshold"]), "configuration")


def input_recording(run_meta: dict[str, str], truth_dir: Path) -> Path | str:
    """The run's input (its metadata's path, else the recording beside the truth), checked by its digest."""
    from tofnav_cli.io.writer import input_digest

    beside = truth_dir.with_name(truth_dir.name.removesuffix(TRUTH_SUFFIX))
    for candidate in (Path(run_meta["input"]) if run_meta.get("input") else None, beside):
        if candidate is None or not candidate.exists():
            continue
        if run_meta.get("input_digest") and input_digest(candidate) != run_meta["input_digest"]:
            continue
        return candidate
    return f"the run's input recording is not at {run_meta.get('input') or beside} (with its digest)"


def kept_returns(
    recording: Path,
    run_meta: dict[str, str],
    index_of: dict[int, int],
    frames: set[int],
    threshold: float | None,
    shape: tuple[int, int],
) -> dict[int, npt.NDArray[np.bool_]] | str:
    """Per truth frame of ``frames``, the pixels with a range whose amplitude reached ``threshold``."""
    from tofnav_cli.io.reader import TopicSelection, open_recording

    given = json.loads(run_meta.get("run_options", "{}")).get("topics") or {}
    topics = TopicSelection(**given) if given else None
    out: dict[int, npt.NDArray[np.bool_]] = {}
    try:
        with open_recording(recording, topics) as rec:
            for frame in rec.frames():
                k = index_of.get(frame.stamp_ns)
                if k is None or k not in frames:
                    continue
                if frame.valid.shape != shape:
                    return f"{recording}: frames of {frame.valid.shape}, the truth's of {shape}"
                keep = frame.valid.copy()
                if threshold is not None:
                    keep &= np.asarray(frame.amplitude) >= threshold
                out[k] = keep
    except TofnavError as error:
        return str(error)
    return out


def well_seen_cells(
    truth: Any, run_meta: dict[str, str], frames: list[int], min_returns: int = WELL_SEEN_RETURNS
) -> tuple[npt.NDArray[np.bool_] | None, dict[str, Any]]:
    """The true obstacle cells seen by ``min_returns`` kept returns in ``frames``, and how they were counted
    (or None and the reason)."""
    from tofnav_cli.evaluation.visibility import truth_obstacle_returns

    info: dict[str, Any] = {"min_returns": min_returns}
    if truth_obstacle_returns(truth, frames=[]) is None:
        return None, {**info, "reason": "the truth holds no per-frame labels, ranges and poses"}
    applied = applied_threshold(run_meta)
    if isinstance(applied, str):
        return None, {**info, "reason": applied}
    info.update(amplitude_threshold=applied.threshold, threshold_from=applied.source)
    recording = input_recording(run_meta, Path(truth.path))
    if isinstance(recording, str):
        return None, {**info, "reason": recording}
    index_of = {stamp: i for i, stamp in enumerate(truth.stamps_ns)}
    shape = (int(truth.labels.shape[1]), int(truth.labels.shape[2]))
    kept = kept_returns(recording, run_meta, index_of, set(frames), applied.threshold, shape)
    if isinstance(kept, str):
        return None, {**info, "reason": kept}
    counts = truth_obstacle_returns(truth, frames, kept.get)
    assert counts is not None  # checked above
    cells: npt.NDArray[np.bool_] = counts >= min_returns
    return cells, info
