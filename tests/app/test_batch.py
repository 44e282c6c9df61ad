"""Batches on dask.distributed: the same outputs serially, on a LocalCluster and on a real scheduler."""

from __future__ import annotations

import csv
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.chain.recordings import write_recording
from tests.cli.test_process_evaluate import SCENE
from tofnav_cli.app.batch import Task, check_visible, run_batch, up_to_date, worker_threads
from tofnav_cli.config import load_config
from tofnav_cli.errors import InputError

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp("inputs")
    write_recording(folder / "a.mcap", SCENE, 3)
    write_recording(folder / "b.mcap", SCENE, 3, step_m=0.05)
    return [folder / "a.mcap", folder / "b.mcap"]


def tasks_for(paths: list[Path], outdir: Path) -> list[Task]:
    config = load_config(None)
    return [
        Task(p, outdir / f"{p.stem}.mcap", "bag", None, outdir / f"{p.stem}.csv", None, config, None, None)
        for p in paths
    ]


def messages(path: Path) -> list[tuple[str, int, bytes]]:
    with path.open("rb") as handle:
        reader = make_reader(handle)
        return [(channel.topic, m.log_time, bytes(m.data)) for _, channel, m in reader.iter_messages()]


def rows(path: Path) -> list[dict[str, str]]:
    with path.open() as handle:
        return [{k: v for k, v in row.items() if not k.startswith("ms_")} for row in csv.DictReader(handle)]


def results(outdir: Path, names: list[str]) -> dict[str, object]:
    return {name: (messages(outdir / f"{name}.mcap"), rows(outdir / f"{name}.csv")) for name in names}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def dask_cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """A real ``dask scheduler`` and two ``dask worker`` processes on localhost, stopped after the test."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    log = (tmp_path / "dask.log").open("wb")
    scheduler = subprocess.Popen(
        [*dask, "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", ":0"],
        env=env,
        stdout=log,
        stderr=log,
    )
    worker_cmd = [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny"]
    workers = [subprocess.Popen(worker_cmd, env=env, stdout=log, stderr=log, cwd=tmp_path) for _ in range(2)]
    try:
        from distributed import Client

        deadline = time.monotonic() + 120
        with Client(address, timeout=120) as client:
            while len(client.scheduler_info()["workers"]) < 2:
                assert time.monotonic() < deadline, (tmp_path / "dask.log").read_text()
                time.sleep(0.2)
        yield address, workers
    finally:
        for process in [*workers, scheduler]:
            process.terminate()
        for process in [*workers, scheduler]:
            try:
                process.wait(20)
            except subprocess.TimeoutExpired:
                process.kill()
        log.close()


def test_serial_local_cluster_and_scheduler_give_the_same_outputs(
    inputs: list[Path], tmp_path: Path, dask_cluster: tuple[str, list[subprocess.Popen[bytes]]]
) -> None:
    names = [p.stem for p in inputs]
    serial, local, remote = tmp_path / "serial", tmp_path / "local", tmp_path / "remote"
    for outdir in (serial, local, remote):
        outdir.mkdir()
    assert all("error" not in s for s in run_batch(tasks_for(inputs, serial), jobs=1))
    assert all("error" not in s for s in run_batch(tasks_for(inputs, local), jobs=2, processes=False))
    address, _ = dask_cluster
    done = run_batch(tasks_for(inputs, remote), scheduler=address)
    assert [s["frames"] for s in done] == [3, 3]
    reference = results(serial, names)
    assert results(local, names) == reference
    assert results(remote, names) == reference
    assert len(reference["a"][0]) > 10  # type: ignore[index]
    assert sorted(p.name for p in remote.iterdir()) == sorted(p.name for p in serial.iterdir())


def test_a_bad_input_fails_alone(inputs: list[Path], tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(inputs[0].read_bytes()[:3000])
    outdir = tmp_path / "out"
    outdir.mkdir()
    done = run_batch(tasks_for([inputs[0], bad], outdir), jobs=2, processes=False)
    assert "error" not in done[0] and (outdir / "a.mcap").is_file()
    assert done[1]["exit_code"] == 2 and str(bad) in done[1]["error"] and "\n" not in done[1]["error"]
    assert sorted(p.name for p in outdir.iterdir()) == ["a.csv", "a.mcap", "a.summary.csv"]


def test_an_input_a_worker_cannot_see_is_named(inputs: list[Path], tmp_path: Path) -> None:
    from distributed import Client, LocalCluster

    gone = tasks_for([tmp_path / "elsewhere.mcap"], tmp_path)
    with LocalCluster(n_workers=1, processes=False, dashboard_address=":0") as cluster, Client(cluster) as client:
        with pytest.raises(InputError, match=r"elsewhere.mcap: not visible on worker (tcp|inproc)://"):
            check_visible(client, gone)
        check_visible(client, tasks_for(inputs, tmp_path))


def test_resume_knows_an_output_of_the_same_input_and_configuration(inputs: list[Path], tmp_path: Path) -> None:
    tasks = tasks_for(inputs[:1], tmp_path)
    assert not up_to_date(tasks[0])
    run_batch(tasks, jobs=1)
    assert up_to_date(tasks[0])
    base = load_config(None)
    changed = replace(base, costmap=replace(base.costmap, publish_every_frames=base.costmap.publish_every_frames + 1))
    other = Task(**{**tasks[0].__dict__, "config": changed})
    assert not up_to_date(other)
    copy = tmp_path / "copy.mcap"
    shutil.copyfile(inputs[1], copy)
    assert not up_to_date(Task(**{**tasks[0].__dict__, "path": copy}))


def test_resume_reruns_a_batch_given_another_max_frames(inputs: list[Path], tmp_path: Path) -> None:
    import json

    from typer.testing import CliRunner

    from tofnav_cli.cli.app import app

    outdir = tmp_path / "runs"

    def batch(*flags: str) -> dict[str, object]:
        args = ["process", "bag", str(inputs[0]), "-o", f"{outdir}/", "--jobs", "1", "--json", *flags]
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 0, result.output
        out: dict[str, object] = json.loads(result.stdout)
        return out

    batch("--max-frames", "2")
    assert batch("--resume", "--max-frames", "2")["skipped"] == [str(inputs[0])]
    again = batch("--resume", "--max-frames", "3")
    assert again["skipped"] == [] and [run["frames"] for run in again["runs"]] == [3]  # type: ignore[attr-defined]
    assert batch("--resume")["skipped"] == []  # no --max-frames: every frame, another output
    assert batch("--resume")["skipped"] == [str(inputs[0])]


def test_a_worker_killed_during_a_run_costs_a_retry(inputs: list[Path], tmp_path: Path) -> None:
    """kill -9 of the worker writing an output: the run is retried elsewhere, the output as the serial one."""
    import signal

    outdir, serial = tmp_path / "runs", tmp_path / "serial"
    outdir.mkdir()
    serial.mkdir()
    process = subprocess.Popen(
        [sys.executable, "-m", "tofnav_cli", "process", "bag", *map(str, inputs), "-o", f"{outdir}/", "--jobs", "2"],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 600
    while not (partial := sorted(outdir.glob(".a.mcap.partial-*"))) and process.poll() is None:
        assert time.monotonic() < deadline, "the output was never started"
        time.sleep(0.02)
    assert partial, process.communicate()
    os.kill(int(partial[0].name.rpartition("-")[2]), signal.SIGKILL)
    _, err = process.communicate(timeout=600)
    assert process.returncode == 0, err
    run_batch(tasks_for(inputs, serial), jobs=1)
    names = [p.stem for p in inputs]
    assert results(outdir, names) == results(serial, names)
    assert not [p.name for p in outdir.iterdir() if ".partial-" in p.name]


def test_a_manifest_gives_each_recording_its_configuration(inputs: list[Path], tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from tofnav_cli.cli.app import app

    manifest = inputs[0].parent / "runs.csv"
    manifest.write_text(f"path,set,depth_topic\n{inputs[0].name},,\n{inputs[1]},amplitude_filter.threshold=300,\n")
    outdir = tmp_path / "runs"
    r = CliRunner().invoke(app, ["process", "manifest", str(manifest), "-o", f"{outdir}/", "--jobs", "1", "--json"])
    assert r.exit_code == 0, r.output
    assert (outdir / "a.mcap").is_file() and (outdir / "b.mcap").is_file() and (outdir / "index.html").is_file()
    assert up_to_date(tasks_for(inputs[:1], outdir)[0]) and not up_to_date(tasks_for(inputs[1:], outdir)[0])
    again = CliRunner().invoke(app, ["process", "manifest", str(manifest), "-o", f"{outdir}/", "--resume", "--json"])
    assert again.exit_code == 0, again.output
    assert '"skipped": [' in again.stdout and str(inputs[0]) in again.stdout
    with (outdir / "summary.csv").open() as handle:
        assert [row["frames"] for row in csv.DictReader(handle)] == ["3", "3"]  # the skipped runs keep their rows
    bad = inputs[0].parent / "bad.csv"
    bad.write_text("recording\na.mcap\n")
    refused = CliRunner().invoke(app, ["process", "manifest", str(bad), "-o", f"{tmp_path / 'x'}/"])
    assert refused.exit_code == 2 and "unknown columns recording" in refused.stderr


def test_local_workers_share_the_cores_out(monkeypatch: pytest.MonkeyPatch) -> None:
    """Each worker's kernels get cores / jobs threads (the kill -9 test above shows their outputs equal
    the serial run's, whose kernels use every core); a user's own thread setting is left alone."""
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert worker_threads(2, cores=2) == {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    assert worker_threads(2, cores=8)["NUMBA_NUM_THREADS"] == "4"
    assert worker_threads(4, cores=2)["NUMBA_NUM_THREADS"] == "1"
    monkeypatch.setenv("NUMBA_NUM_THREADS", "2")
    assert worker_threads(2, cores=2) == {}


def test_the_largest_inputs_run_first(tmp_path: Path) -> None:
    """A single worker takes the runs largest input first, whatever the order they were given in."""
    from distributed import LocalCluster

    small, large = tmp_path / "small.mcap", tmp_path / "large.mcap"
    write_recording(small, SCENE, 2)
    write_recording(large, SCENE, 5)
    assert small.stat().st_size < large.stat().st_size
    outdir = tmp_path / "runs"
    outdir.mkdir()
    finished: list[str] = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster:
        done = run_batch(
            tasks_for([small, large], outdir),
            scheduler=cluster.scheduler_address,
            on_done=lambda summary: finished.append(Path(summary["input"]).stem),
        )
    assert [s["frames"] for s in done] == [2, 5]  # in the order given
    assert finished == ["large", "small"]
