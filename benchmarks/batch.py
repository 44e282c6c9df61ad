"""A batch serially (``--jobs 1``, the reference) against 2 Dask workers, with identical outputs.

Synthesizes N courtyard recordings (seeds 0 .. N-1) in a temporary directory (or reuses them from
``--recordings-dir``), then runs ``tofnav process bag ... -o DIR/`` once per mode as a fresh process,
timing its wall clock and its CPU seconds (user + system, the worker processes included) and sampling
the resident memory of the process and of each worker process every 0.1 s. It reports:

- the wall clock of each mode, the cores each used on average (CPU seconds / wall clock) and the
  speed-up (serial / 2 workers);
- the ceiling of that speed-up on this machine: the serial wall clock over the 2-worker run's CPU
  seconds spread evenly over the cores, ``wall_1 / (cpu_2 / cores)``; a serial run that already keeps
  more than one core busy leaves less to gain. On a shared machine the load stretches ``wall_1``, so
  the same ceiling is also given with the CPU seconds of the serial run's main thread in its place
  (the chain's own thread, which works through the kernels' parallel parts too: about the serial
  wall clock of an idle machine, a little less), which the load does not change;
- the batch's overhead per recording: the worker-slot seconds not spent in a run's own timed work
  (its ``seconds``: frames read, processed and written), ``(jobs * wall - sum(seconds)) / N``, for
  each mode; the 2-worker figure beyond the serial one is what the cluster adds per recording
  (start-up, imports and kernel loads in each worker, the scheduler, the close). The same in CPU
  seconds, ``(cpu_2 - cpu_1) / N``, is the extra work of the distributed run and does not depend on
  the machine's load. A worker's kernels running on fewer threads than a serial run's make its
  ``seconds`` longer; that is the cores' sharing, not overhead, and these figures leave it out;
- the scheduler's own cost: the round trip of a trivial task through the same ``Client.submit`` path
  on a 2-worker ``LocalCluster`` (one after the other) and the cluster's start-up;
- per worker, the peak resident memory in the second and in the last quarter of its life (the later
  part of its first and of its second recording of four; flat when they agree);
- whether every output is identical between the modes (MCAP messages: topic, log time, bytes; CSV
  rows without the timing columns ``ms_*``), checked here: exit 1 when not.

    python benchmarks/batch.py [--recordings 4] [--frames 300] [--recordings-dir DIR] [--threads N]
    python benchmarks/batch.py --idle-cost

``--threads N`` gives each worker N kernel threads (``NUMBA_NUM_THREADS``) instead of the cores
shared out; ``--recordings-dir`` keeps the synthesized recordings for the next run. ``--idle-cost``
measures only the CPU an idle 2-worker cluster takes per second (dask's sampling: profiler, event-loop
checks, system and memory monitors), with the batch's settings and with dask's defaults.

Run it from the repository root (it imports ``tests.app.test_batch`` for the output comparison).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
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
    main_thread_cpu_s: float = 0.0  # the main process's main thread, user + system, at the last sample


def _sample(pid: int, out: Sampled, done: threading.Event) -> None:
    try:
        main = psutil.Process(pid)
    except psutil.NoSuchProcess:
        return
    while not done.is_set():
        try:
            out.main_mb.append(main.memory_info().rss / 2**20)
            for thread in main.threads():
                if thread.id == pid:
                    out.main_thread_cpu_s = thread.user_time + thread.system_time
            for child in main.children(recursive=True):
                if "spawn_main" in " ".join(child.cmdline()):  # a worker, not the resource tracker
                    out.workers.setdefault(child.pid, []).append((time.monotonic(), child.memory_info().rss / 2**20))
        except psutil.Error:
            pass
        done.wait(0.1)


@dataclass
class Mode:
    """One batch run: its wall clock, CPU seconds (the worker processes included), summary and memory."""

    jobs: int
    wall_s: float
    cpu_s: float
    summary: dict[str, object]
    sampled: Sampled

    @property
    def run_seconds(self) -> list[float]:
        return [float(run["seconds"]) for run in self.summary["runs"]]  # type: ignore[attr-defined]

    def outside_runs_s(self) -> float:
        """Per recording, the worker-slot seconds not spent in a run's own timed work."""
        return (self.jobs * self.wall_s - sum(self.run_seconds)) / len(self.run_seconds)


def _children_cpu_s() -> float:
    # the waited-for descendants: the batch's process, and through it its worker processes
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_mode(recordings: list[Path], outdir: Path, jobs: int, threads: int | None = None) -> Mode:
    """One batch as its own process: wall clock, CPU seconds, the JSON summary, the memory samples."""
    command = [sys.executable, "-m", "tofnav_cli", "process", "bag", *map(str, recordings)]
    command += ["-o", f"{outdir}/", "--jobs", str(jobs), "--json"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if threads is not None:
        env |= {"NUMBA_NUM_THREADS": str(threads), "OMP_NUM_THREADS": str(threads)}
    sampled, done = Sampled(), threading.Event()
    cpu_before = _children_cpu_s()
    start = time.perf_counter()
    process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    sampler = threading.Thread(target=_sample, args=(process.pid, sampled, done), daemon=True)
    sampler.start()
    out, _ = process.communicate()
    wall = time.perf_counter() - start
    cpu = _children_cpu_s() - cpu_before
    done.set()
    sampler.join()
    if process.returncode != 0:
        raise SystemExit(f"{' '.join(command)}: exit {process.returncode}")
    return Mode(jobs, wall, cpu, json.loads(out), sampled)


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


def _cpu_s(processes: list[psutil.Process]) -> float:
    return sum(p.cpu_times().user + p.cpu_times().system for p in processes)


def idle_cluster_cost(batch_settings: bool, seconds: float = 20.0) -> tuple[float, float]:
    """CPU ms per second of an idle 2-worker LocalCluster: the client process (scheduler and nannies)
    and each worker, with the batch's settings or with dask's defaults."""
    from distributed import Client

    from tofnav_cli.app import batch

    batch._quiet_dask()
    settings = batch.QUIET_CLUSTER
    if not batch_settings:
        batch.QUIET_CLUSTER = {}
    try:
        with batch._local_cluster(2, True) as cluster, Client(cluster) as client:
            client.submit(trivial_task, 0, pure=False).result()
            me = psutil.Process()
            workers = [p for p in me.children(recursive=True) if "spawn_main" in " ".join(p.cmdline())]
            time.sleep(2.0)
            client_0, workers_0, start = _cpu_s([me]), _cpu_s(workers), time.perf_counter()
            time.sleep(seconds)
            elapsed = time.perf_counter() - start
            client_ms = (_cpu_s([me]) - client_0) / elapsed * 1000
            worker_ms = (_cpu_s(workers) - workers_0) / elapsed / len(workers) * 1000
    finally:
        batch.QUIET_CLUSTER = settings
    return client_ms, worker_ms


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


def recordings_in(folder: Path, count: int, frames: int) -> list[Path]:
    """The courtyard recordings of seeds 0 .. count-1, synthesized into ``folder`` unless already there."""
    from tofnav_cli.config import Config
    from tofnav_cli.synth.generate import synthesize

    paths = [folder / f"courtyard-{seed}-{frames}f.mcap" for seed in range(count)]
    started = time.perf_counter()
    for seed, path in enumerate(paths):
        if not path.is_file():
            synthesize("courtyard", path, frames=frames, seed=seed, config=Config())
    print(f"{count} x {frames} frames ready in {time.perf_counter() - started:.1f} s", flush=True)
    return paths


def _load() -> str:
    return " ".join(f"{value:.2f}" for value in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recordings", type=int, default=4)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--recordings-dir", type=Path, help="keep the synthesized recordings here")
    parser.add_argument("--threads", type=int, help="kernel threads per worker (default: the cores shared out)")
    parser.add_argument(
        "--idle-cost", action="store_true", help="only the CPU an idle cluster takes, batch settings against dask's"
    )
    args = parser.parse_args()
    if args.idle_cost:
        print(f"load average {_load()}")
        for label, settings in (("dask's defaults", False), ("the batch's settings", True)):
            client_ms, worker_ms = idle_cluster_cost(settings)
            print(f"idle 2-worker LocalCluster, {label}: {client_ms:.1f} ms CPU/s in the client process, ", end="")
            print(f"{worker_ms:.1f} ms CPU/s in each worker ({client_ms + 2 * worker_ms:.1f} ms CPU/s in all)")
        print(f"load average {_load()}")
        return

    with tempfile.TemporaryDirectory(prefix="tofnav-batch-") as tmp:
        folder = Path(tmp)
        if args.recordings_dir is not None:
            args.recordings_dir.mkdir(parents=True, exist_ok=True)
        recordings = recordings_in(args.recordings_dir or folder, args.recordings, args.frames)
        # the compiled kernels' cache filled once, so that neither mode compiles
        warm = [sys.executable, "-m", "tofnav_cli", "process", "bag", str(recordings[0])]
        warm += ["-o", str(folder / "warm.mcap"), "--max-frames", "3"]
        subprocess.run(warm, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        started, round_trip_ms = scheduler_overhead()
        loads = [_load()]
        serial = run_mode(recordings, folder / "serial", 1)
        loads.append(_load())
        print(f"serial: {serial.wall_s:.1f} s (load average {loads[-1]})", flush=True)
        two = run_mode(recordings, folder / "two", 2, args.threads)
        loads.append(_load())
        print(f"2 workers: {two.wall_s:.1f} s (load average {loads[-1]})", flush=True)
        names = [p.stem for p in recordings]
        differing = compare(folder / "serial", folder / "two", names)
    report(args, serial, two, started, round_trip_ms, loads)
    if differing:
        print(f"outputs differ between serial and 2 workers: {', '.join(differing)}")
        raise SystemExit(1)
    print("outputs identical between serial and 2 workers (MCAP topic, log time, bytes; CSV rows without ms_*)")


def report(
    args: argparse.Namespace, serial: Mode, two: Mode, started: float, round_trip_ms: float, loads: list[str]
) -> None:
    cores = os.cpu_count() or 1
    frames = sum(int(run["frames"]) for run in serial.summary["runs"])  # type: ignore[attr-defined]
    threads = f"{args.threads} kernel threads each" if args.threads else "the cores shared out"
    print()
    print(f"load average (1, 5, 15 min) before / after serial / after 2 workers: {' / '.join(loads)}; {cores} cores")
    print(f"{args.recordings} recordings x {args.frames} frames ({frames} frames); 2 workers with {threads}")
    print("| mode | wall s | frames/s | CPU s | cores used | peak MB (process) |")
    print("|---|---|---|---|---|---|")
    for label, mode in (("serial (`--jobs 1`)", serial), ("2 workers (`--jobs 2`)", two)):
        print(
            f"| {label} | {mode.wall_s:.1f} | {frames / mode.wall_s:.1f} | {mode.cpu_s:.1f} "
            f"| {mode.cpu_s / mode.wall_s:.2f} | {max(mode.sampled.main_mb):.0f} |"
        )
    print(f"speed-up {serial.wall_s / two.wall_s:.2f}x (target >= 1.7x)")
    print(
        f"ceiling on {cores} cores: {serial.wall_s / (two.cpu_s / cores):.2f}x "
        f"(the 2-worker CPU seconds over {cores} cores); with the serial run's CPU seconds: "
        f"{serial.wall_s / (serial.cpu_s / cores):.2f}x"
    )
    main_thread = serial.sampled.main_thread_cpu_s
    print(
        f"serial main thread {main_thread:.1f} CPU s: ceiling without the load "
        f"{main_thread / (two.cpu_s / cores):.2f}x (main-thread CPU s / (cpu_2 / {cores}))"
    )
    print(f"run seconds, serial: {', '.join(f'{s:.1f}' for s in serial.run_seconds)}")
    print(f"run seconds, 2 workers: {', '.join(f'{s:.1f}' for s in two.run_seconds)}")
    outside_1, outside_2 = serial.outside_runs_s(), two.outside_runs_s()
    print(
        f"per recording outside its run's own work (jobs * wall - sum(seconds)) / N: serial {outside_1:.2f} s, "
        f"2 workers {outside_2:.2f} s; the cluster's overhead per recording {outside_2 - outside_1:.2f} s "
        "(target <= 1 s)"
    )
    extra_cpu = (two.cpu_s - serial.cpu_s) / args.recordings
    print(f"the cluster's extra CPU seconds per recording (cpu_2 - cpu_1) / N: {extra_cpu:.2f} s")
    print(f"2-worker LocalCluster start-up {started:.2f} s; trivial task round trip {round_trip_ms:.1f} ms")
    for pid, first, last in worker_memory(two.sampled):
        print(f"worker {pid}: peak {first:.0f} MB in the second quarter of its life, {last:.0f} MB in the last")


if __name__ == "__main__":
    main()
