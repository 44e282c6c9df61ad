"""A batch serially (``--jobs 1``, the reference) against 2 Dask workers, with identical outputs.

Synthesizes N courtyard recordings (seeds 0 .. N-1) in a temporary directory, then runs
``tofnav process bag ... -o DIR/`` once per mode as a fresh process, timing its wall clock and
sampling the resident memory of the process and of each worker process every 0.1 s. It reports:

- the wall clock of each mode and the speed-up (serial / 2 workers);
- the scheduler's overhead: the round trip of a trivial task through the same ``Client.submit`` path
  on a 2-worker ``LocalCluster`` (one after the other), the cluster's start-up, and per recording
  the 2-worker wall clock beyond half the serial one, ``(wall_2 - wall_1 / 2) / N``;
- per worker, the peak resident memory in the second and in the last quarter of its life (the later
  part of its first and of its second recording of four; flat when they agree);
- whether every output is identical between the modes (MCAP messages: topic, log time, bytes; CSV
  rows without the timing columns ``ms_*``), checked here: exit 1 when not.

    python benchmarks/batch.py [--recordings 4] [--frames 300]

Run it from the repository root (it imports ``tests.app.test_batch`` for the output comparison).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.app.test_batch import messages, rows  # noqa: E402 (the repository root first)


@dataclass
class Sampled:
    """The resident memory of a process tree over a run: the main process and each worker process."""

    main_mb: list[float] = field(default_factory=list)
    workers: dict[int, list[tuple[float, float]]] = field(default_factory=dict)  # pid -> (time, MB)


def _sample(pid: int, out: Sampled, done: threading.Event) -> None:
    try:
        main = psutil.Process(pid)
    except psutil.NoSuchProcess:
        return
    while not done.is_set():
        try:
            out.main_mb.append(main.memory_info().rss / 2**20)
            for child in main.children(recursive=True):
                if "spawn_main" in " ".join(child.cmdline()):  # a worker, not the resource tracker
                    out.workers.setdefault(child.pid, []).append((time.monotonic(), child.memory_info().rss / 2**20))
        except psutil.Error:
            pass
        done.wait(0.1)


def run_mode(recordings: list[Path], outdir: Path, jobs: int) -> tuple[float, dict[str, object], Sampled]:
    """One batch as its own process: wall clock, the JSON summary, the memory samples."""
    command = [sys.executable, "-m", "tofnav_cli", "process", "bag", *map(str, recordings)]
    command += ["-o", f"{outdir}/", "--jobs", str(jobs), "--json"]
    sampled, done = Sampled(), threading.Event()
    start = time.perf_counter()
    process = subprocess.Popen(
        command, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE, text=True
    )
    sampler = threading.Thread(target=_sample, args=(process.pid, sampled, done), daemon=True)
    sampler.start()
    out, _ = process.communicate()
    wall = time.perf_counter() - start
    done.set()
    sampler.join()
    if process.returncode != 0:
        raise SystemExit(f"{' '.join(command)}: exit {process.returncode}")
    summary: dict[str, object] = json.loads(out)
    return wall, summary, sampled


def trivial_task(x: int) -> int:
    return x + 1


def scheduler_overhead(tasks: int = 30) -> tuple[float, float]:
    """Start-up of a 2-worker LocalCluster (s) and the round trip of a trivial task through it (ms)."""
    from distributed import Client

    from tofnav_cli.app.batch import _local_cluster, _quiet_dask

    _quiet_dask()
    start = time.perf_counter()
    with _local_cluster(2, True) as cluster, Client(cluster) as client:
        client.submit(trivial_task, 0, pure=False).result()  # the first one imports on the worker
        started = time.perf_counter() - start
        t0 = time.perf_counter()
        for i in range(tasks):
            assert client.submit(trivial_task, i, pure=False, key=f"trivial-{i}").result() == i + 1
        round_trip_ms = (time.perf_counter() - t0) / tasks * 1000
    return started, round_trip_ms


def worker_memory(sampled: Sampled) -> list[tuple[int, float, float]]:
    """Per worker, in start order: peak MB over the second and over the last quarter of its samples:
    the later part of its first and of its second recording, when it ran two of about the same length
    (the first quarter holds the start-up and the first frames)."""
    out = []
    for pid, series in sorted(sampled.workers.items(), key=lambda item: item[1][0][0]):
        values = [mb for _, mb in series]
        if len(values) >= 8:
            quarter = len(values) // 4
            out.append((pid, max(values[quarter : 2 * quarter]), max(values[3 * quarter :])))
    return out


def compare(serial: Path, parallel: Path, names: list[str]) -> list[str]:
    """The names whose outputs differ between the two directories."""
    differing = []
    for name in names:
        if messages(serial / f"{name}.mcap") != messages(parallel / f"{name}.mcap"):
            differing.append(f"{name}.mcap")
        if rows(serial / f"{name}.csv") != rows(parallel / f"{name}.csv"):
            differing.append(f"{name}.csv")
    return differing


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recordings", type=int, default=4)
    parser.add_argument("--frames", type=int, default=300)
    args = parser.parse_args()
    from tofnav_cli.config import Config
    from tofnav_cli.synth.generate import synthesize

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="tofnav-batch-") as tmp:
        folder = Path(tmp)
        recordings = []
        t0 = time.perf_counter()
        for seed in range(args.recordings):
            path = folder / f"courtyard-{seed}.mcap"
            synthesize("courtyard", path, frames=args.frames, seed=seed, config=Config())
            recordings.append(path)
        print(f"synthesized {args.recordings} x {args.frames} frames in {time.perf_counter() - t0:.1f} s", flush=True)
        # the compiled kernels' cache filled once, so that neither mode compiles
        warm = [sys.executable, "-m", "tofnav_cli", "process", "bag", str(recordings[0])]
        warm += ["-o", str(folder / "warm.mcap"), "--max-frames", "3"]
        subprocess.run(warm, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        started, round_trip_ms = scheduler_overhead()
        wall_1, serial, sampled_1 = run_mode(recordings, folder / "serial", 1)
        print(f"serial: {wall_1:.1f} s", flush=True)
        wall_2, parallel, sampled_2 = run_mode(recordings, folder / "two", 2)
        print(f"2 workers: {wall_2:.1f} s", flush=True)
        names = [p.stem for p in recordings]
        differing = compare(folder / "serial", folder / "two", names)
        frames = sum(int(run["frames"]) for run in serial["runs"])  # type: ignore[attr-defined]
        run_seconds = [float(run["seconds"]) for run in parallel["runs"]]  # type: ignore[attr-defined]
        memory = worker_memory(sampled_2)
    load_after = os.getloadavg()
    overhead = (wall_2 - wall_1 / 2) / args.recordings
    print()
    print(
        f"load average before {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}, "
        f"after {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}; {os.cpu_count()} cores"
    )
    print(f"{args.recordings} recordings x {args.frames} frames ({frames} frames)")
    print("| mode | wall s | frames/s | peak MB (process) |")
    print("|---|---|---|---|")
    print(f"| serial (`--jobs 1`) | {wall_1:.1f} | {frames / wall_1:.1f} | {max(sampled_1.main_mb):.0f} |")
    print(f"| 2 workers (`--jobs 2`) | {wall_2:.1f} | {frames / wall_2:.1f} | {max(sampled_2.main_mb):.0f} |")
    print(f"speed-up {wall_1 / wall_2:.2f}x (target >= 1.7x)")
    print(f"2-worker LocalCluster start-up {started:.2f} s; trivial task round trip {round_trip_ms:.1f} ms")
    print(f"per recording beyond the ideal (wall_2 - wall_1 / 2) / N: {overhead:.2f} s (target <= 1 s)")
    print(f"worker-side run seconds (2 workers): {', '.join(f'{s:.1f}' for s in run_seconds)}")
    for pid, first, last in memory:
        print(f"worker {pid}: peak {first:.0f} MB in the second quarter of its life, {last:.0f} MB in the last")
    if differing:
        print(f"outputs differ between serial and 2 workers: {', '.join(differing)}")
        raise SystemExit(1)
    print("outputs identical between serial and 2 workers (MCAP topic, log time, bytes; CSV rows without ms_*)")


if __name__ == "__main__":
    main()
