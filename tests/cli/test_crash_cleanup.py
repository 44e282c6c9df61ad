"""A run killed mid-way: kill -9 leaves temporaries the next run removes; SIGTERM removes its own."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from tofnav_cli.cli.app import app

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "small.mcap"
    result = runner.invoke(app, ["datasets", "synth", "courtyard", "-o", str(out), "--frames", "12"])
    assert result.exit_code == 0, result.stderr
    return out


def process_args(recording: Path, out: Path) -> list[str]:
    return ["process", "bag", str(recording), "-o", str(out / "run.mcap"), "--csv", str(out / "run.csv")]


def partials(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".partial-" in p.name)


def start_and_wait_for_partials(recording: Path, out: Path) -> subprocess.Popen[bytes]:
    """Start ``process bag`` in a child process; return once both its temporaries exist."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    child = subprocess.Popen(
        [sys.executable, "-m", "tofnav_cli", *process_args(recording, out)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    names = {f".run.mcap.partial-{child.pid}", f".run.csv.partial-{child.pid}"}
    deadline = time.monotonic() + 120
    while not names <= set(partials(out)):
        assert child.poll() is None, "the run ended before it could be interrupted"
        assert time.monotonic() < deadline
        time.sleep(0.002)
    return child


def messages(path: Path) -> list[tuple[str, int, bytes]]:
    with path.open("rb") as handle:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(handle).iter_messages()]


def rows(path: Path) -> list[dict[str, str]]:
    with path.open() as handle:
        return [{k: v for k, v in row.items() if not k.startswith("ms_")} for row in csv.DictReader(handle)]


def test_kill_9_leaves_temporaries_that_the_next_run_removes(recording: Path, tmp_path: Path) -> None:
    out, reference = tmp_path / "out", tmp_path / "reference"
    out.mkdir()
    child = start_and_wait_for_partials(recording, out)
    child.kill()
    child.wait()
    left = partials(out)
    assert left == sorted([f".run.csv.partial-{child.pid}", f".run.mcap.partial-{child.pid}"])
    assert not (out / "run.mcap").exists()

    rerun = runner.invoke(app, process_args(recording, out))
    assert rerun.exit_code == 0, rerun.stderr
    removed = [line for line in rerun.stderr.splitlines() if line.startswith("tofnav: removed ")]
    assert len(removed) == 2 and all(f"process {child.pid} " in line for line in removed)
    assert partials(out) == []

    first = runner.invoke(app, process_args(recording, reference))
    assert first.exit_code == 0, first.stderr
    assert messages(out / "run.mcap") == messages(reference / "run.mcap")
    assert rows(out / "run.csv") == rows(reference / "run.csv")


def test_sigterm_removes_the_temporaries(recording: Path, tmp_path: Path) -> None:
    child = start_and_wait_for_partials(recording, tmp_path)
    child.send_signal(signal.SIGTERM)
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 143
    assert stderr.decode().strip().splitlines()[-1].startswith("tofnav: error: terminated")
    assert partials(tmp_path) == [] and not (tmp_path / "run.mcap").exists()
