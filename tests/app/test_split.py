"""--split: one recording in time windows, stitched into one run as complete as the serial one."""

from __future__ import annotations

import csv
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from tests.app.test_batch import messages, rows, tasks_for
from tests.chain.recordings import write_recording
from tests.cli.test_process_evaluate import SCENE
from tofnav_cli.app.batch import run_batch, up_to_date
from tofnav_cli.app.split import plan_windows

# docs/batch.md: per-frame outputs identical; costmaps differ in at most this share of their cells
COSTMAP_CELLS_BOUND = 0.05
FRAMES = 20


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, object]]:
    """A 2 s recording run serially and in windows of 1 s with the shortest warm-up (the filter's buffer)."""
    folder = tmp_path_factory.mktemp("split")
    recording = folder / "long.mcap"
    write_recording(recording, SCENE, FRAMES, step_m=0.05)
    serial, split = folder / "serial", folder / "split"
    serial.mkdir()
    split.mkdir()
    assert "error" not in run_batch(tasks_for([recording], serial), jobs=1)[0]
    task = replace(tasks_for([recording], split)[0], split_s=1.0, split_warmup_s=0.0)
    summary = run_batch([task], jobs=1)[0]
    assert "error" not in summary, summary
    return serial / "long.mcap", split / "long.mcap", summary


def test_windows_cover_every_frame_once() -> None:
    times = [(1000 + 100 * i, 10 * i) for i in range(25)]  # log time, stamp
    windows = plan_windows(times, 1e-6, 3)  # a window every 1000 ns of log time
    kept = [[i for i in w.indices.values() if i >= w.keep_from] for w in windows]
    assert [k for part in kept for k in part] == list(range(25))
    assert [w.keep_from for w in windows] == [0, 10, 20]
    assert windows[1].start_ns == times[6][0] + 1 and min(windows[1].indices.values()) == 7
    assert windows[0].keep_ns is None and windows[1].keep_ns == times[10][0] and windows[-1].last


def test_the_stitched_run_holds_every_frame_once_in_time_order(runs: tuple[Path, Path, dict[str, object]]) -> None:
    serial, split, summary = runs
    assert summary["frames"] == FRAMES and summary["split"] == {"windows": 2, "frames": [10, 10]}
    ours, theirs = messages(split), messages(serial)
    assert [(topic, t) for topic, t, _ in ours] == [(topic, t) for topic, t, _ in theirs]
    filtered = [t for topic, t, _ in ours if topic == "/tofnav/filtered"]
    assert len(filtered) == FRAMES and filtered == sorted(set(filtered))
    with split.with_suffix(".csv").open() as handle:
        table = list(csv.DictReader(handle))
    assert [int(row["frame"]) for row in table] == list(range(FRAMES))
    assert [int(row["stamp_ns"]) for row in table] == sorted(int(row["stamp_ns"]) for row in table)
    assert rows(split.with_suffix(".csv")) == rows(serial.with_suffix(".csv"))
    assert sorted(p.name for p in split.parent.iterdir()) == ["long.csv", "long.mcap", "long.summary.csv"]


def test_only_costmaps_differ_and_within_the_bound(runs: tuple[Path, Path, dict[str, object]]) -> None:
    serial, split, _ = runs
    differing = Counter(
        topic for (topic, _, a), (_, _, b) in zip(messages(serial), messages(split), strict=True) if a != b
    )
    assert set(differing) <= {"/tofnav/costmap"}
    cells = differ = 0
    for a, b in zip(_costmaps(serial), _costmaps(split), strict=True):
        cells += a.size
        differ += int((a != b).sum())
    assert differ <= COSTMAP_CELLS_BOUND * cells, (differ, cells)


def test_a_split_run_is_not_the_serial_one_for_resume(runs: tuple[Path, Path, dict[str, object]]) -> None:
    _, split, _ = runs
    task = tasks_for([split.parent.parent / "long.mcap"], split.parent)[0]
    assert not up_to_date(task)
    assert up_to_date(replace(task, split_s=1.0))


def _costmaps(path: Path) -> list[np.ndarray]:
    with path.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        return [
            np.asarray(msg.data, np.int8) for _, _, _, msg in reader.iter_decoded_messages(topics=["/tofnav/costmap"])
        ]
