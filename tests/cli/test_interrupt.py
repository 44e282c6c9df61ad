"""Ctrl-C ends any command promptly with one line and exit code 130, and leaves no temporaries."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from tests.chain.recordings import write_recording
from tests.cli.test_process_evaluate import SCENE
from tofnav_cli.cli.app import app
from tofnav_cli.errors import InputError
from tofnav_cli.io.output_guard import PARTIAL

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("raised", ["plain", "kernel", "wrapped"])
def test_interrupt_inside_a_command(monkeypatch: pytest.MonkeyPatch, raised: str) -> None:
    def interrupted(*args: object, **kwargs: object) -> None:
        if raised == "plain":
            raise KeyboardInterrupt
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            if raised == "wrapped":
                raise InputError("x.bag: cannot read") from exc
            # what a compiled kernel that was running when the signal came returns
            raise SystemError("<numba kernel> returned a result with an exception set") from exc

    monkeypatch.setattr("tofnav_cli.config.load_config", interrupted)
    result = runner.invoke(app, ["config", "show"])
    assert result.exit_code == 130
    assert result.stderr == "tofnav: interrupted\n" and result.stdout == ""


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp("inputs")
    first, second = folder / "a.mcap", folder / "b.mcap"
    write_recording(first, SCENE, 8)
    shutil.copyfile(first, second)
    return [first, second]


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rpartition(")")[2].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def _being_written(outdir: Path) -> list[Path]:
    return [p for p in outdir.iterdir() if PARTIAL in p.name]


def _wait_for_outputs(process: subprocess.Popen[str], outdir: Path, count: int, group: bool = False) -> None:
    """Wait until ``count`` MCAPs are being written in ``outdir`` (or tofnav ended); on a timeout, stop it
    and fail with what it printed, so that a slow machine's failure says where the run was."""
    deadline = time.monotonic() + 300
    while len([p for p in _being_written(outdir) if ".mcap" in p.name]) < count and process.poll() is None:
        if time.monotonic() > deadline:
            if group:
                os.killpg(process.pid, signal.SIGKILL)
            else:
                process.kill()
            out, err = process.communicate(timeout=30)
            pytest.fail(f"the outputs were never started: {sorted(p.name for p in outdir.iterdir())}\n{out}\n{err}")
        time.sleep(0.05)


def _interrupt_once_writing(
    args: list[str], outdir: Path, writers: int
) -> tuple[subprocess.CompletedProcess[str], float, list[int]]:
    """Start tofnav, send SIGINT once ``writers`` MCAPs are being written; the result, the wait, the children."""
    process = subprocess.Popen(
        [sys.executable, "-m", "tofnav_cli", *args],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a test run in the background inherits an ignored SIGINT; tofnav must see the default
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # noqa: PLW1509 (no threads of ours)
    )
    _wait_for_outputs(process, outdir, writers)
    children = _children(process.pid)
    process.send_signal(signal.SIGINT)
    start = time.monotonic()
    out, err = process.communicate(timeout=60)
    waited = time.monotonic() - start
    return subprocess.CompletedProcess(process.args, process.returncode, out, err), waited, children


def test_ctrl_c_during_a_run(tmp_path: Path, recordings: list[Path]) -> None:
    outdir = tmp_path / "out"
    outdir.mkdir()
    args = ["process", "bag", str(recordings[0]), "-o", str(outdir / "run.mcap"), "--csv", str(outdir / "run.csv")]
    result, waited, _ = _interrupt_once_writing(args, outdir, 1)
    assert result.returncode == 130, result.stderr
    assert result.stderr == "tofnav: interrupted\n"
    assert waited < 15
    assert list(outdir.iterdir()) == []


def test_ctrl_c_reaches_the_workers_of_a_batch(tmp_path: Path, recordings: list[Path]) -> None:
    outdir = tmp_path / "runs"
    outdir.mkdir()
    args = ["process", "bag", *map(str, recordings), "-o", f"{outdir}/", "--jobs", "2"]
    result, waited, workers = _interrupt_once_writing(args, outdir, 1)
    assert result.returncode == 130, result.stderr
    assert result.stderr == "tofnav: interrupted\n"
    assert waited < 15
    assert list(outdir.iterdir()) == []
    deadline = time.monotonic() + 5
    while (alive := [pid for pid in workers if _running(pid)]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert len(workers) >= 2 and not alive, [_command_line(pid) for pid in alive]


def _descendants(pid: int) -> list[int]:
    found, todo = [], [pid]
    while todo:
        children = _children(todo.pop())
        found += children
        todo += children
    return found


def test_ctrl_c_to_the_process_group_during_a_local_cluster_batch(tmp_path: Path, recordings: list[Path]) -> None:
    """SIGINT to the whole process group, as a terminal sends it: every worker process ends, nothing is left."""
    outdir, scratch = tmp_path / "runs", tmp_path / "tmp"
    outdir.mkdir()
    scratch.mkdir()
    inputs_before = sorted(p.name for p in recordings[0].parent.iterdir())
    args = ["process", "bag", *map(str, recordings), "-o", f"{outdir}/", "--jobs", "2"]
    process = subprocess.Popen(
        [sys.executable, "-m", "tofnav_cli", *args],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(scratch)},  # the workers' scratch space too
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a shell gives a foreground job
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # noqa: PLW1509 (no threads of ours)
    )
    # one run being written: on a slow machine the other may have finished or not yet begun
    _wait_for_outputs(process, outdir, 1, group=True)
    family = _descendants(process.pid)
    os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert err.splitlines()[-1] == "tofnav: interrupted", err
    deadline = time.monotonic() + 10
    while (alive := [pid for pid in family if _running(pid)]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert len(family) >= 2 and not alive, [_command_line(pid) for pid in alive]
    # nothing half-written is left; a run that finished before the interrupt keeps its whole output
    assert _being_written(outdir) == []
    finished = {p.name.partition(".")[0] for p in outdir.iterdir()}
    assert finished <= {"b", "a"}
    for run in finished:
        with (outdir / f"{run}.mcap").open("rb") as handle:
            summary = make_reader(handle).get_summary()  # None for an MCAP cut short
        assert summary is not None and summary.statistics is not None and summary.statistics.message_count > 0
    assert [p for p in scratch.rglob("*") if p.is_file()] == []
    assert sorted(p.name for p in recordings[0].parent.iterdir()) == inputs_before


def _running(pid: int) -> bool:
    try:
        return (Path(f"/proc/{pid}") / "stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except OSError:
        return False


def _command_line(pid: int) -> str:
    try:
        return (Path(f"/proc/{pid}") / "cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""
