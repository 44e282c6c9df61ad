"""Compilation says so once on stderr, a cache hit says nothing, and no reported timing holds a compilation."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from tests.chain.recordings import write_recording
from tests.chain.scenes import Box, Scene
from tofnav_cli.core.compiled import COMPILING_NOTICE

ROOT = Path(__file__).resolve().parents[2]
KERNELS = """
from numba import njit

import tofnav_cli.core.compiled


@njit(cache=True)
def twice(x):
    return 2 * x


@njit(cache=True)
def plus_one(x):
    return x + 1.0
"""


def _python(code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": f"{cwd}{os.pathsep}{ROOT}"}
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, check=True)


def test_the_notice_is_said_once_on_stderr_and_not_at_a_cache_hit(tmp_path: Path) -> None:
    (tmp_path / "kernels_under_test.py").write_text(KERNELS)
    code = "import kernels_under_test as k; print(k.twice(3), k.plus_one(1.5), k.twice(2.5))"
    first = _python(code, tmp_path)
    assert first.stdout.split() == ["6", "2.5", "5.0"]
    assert first.stderr.count(COMPILING_NOTICE) == 1  # three compilations, one line
    assert COMPILING_NOTICE not in first.stdout
    again = _python(code, tmp_path)  # every signature from the cache
    assert again.stdout == first.stdout and COMPILING_NOTICE not in again.stderr


def test_frame_zero_is_timed_like_the_others(tmp_path: Path) -> None:
    recording = tmp_path / "scene.mcap"
    write_recording(recording, Scene(boxes=[Box((1.2, -0.5, 0.0), (1.5, -0.2, 0.3))]), 6)
    out, table = tmp_path / "run.mcap", tmp_path / "run.csv"
    command = ["process", "bag", str(recording), "-o", str(out), "--csv", str(table), "--json"]
    done = subprocess.run(
        [sys.executable, "-m", "tofnav_cli", *command],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        check=True,
    )
    summary = json.loads(done.stdout)
    with table.open() as handle:
        rows = list(csv.DictReader(handle))
    # a fresh process: without the warm-up, frame 0 of the compiled stages holds their kernels' loads from
    # the cache (30 times the other frames here) or their compilation (a minute). The classification and
    # the holes compute the run's ground model and slope limit at frame 0: work, not compilation.
    for stage in ("ms_average", "ms_normals", "ms_jump_edge", "ms_voxel"):
        ms = np.array([float(row[stage]) for row in rows])
        assert ms[0] < 3.0 * np.median(ms[1:]) + 30.0, (stage, ms)
    assert summary["frames"] == 6 and summary["frames_per_s"] > 0
