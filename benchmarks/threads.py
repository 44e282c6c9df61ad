"""``process_recording`` under numba's threading settings, alternating, each in a fresh process.

Each setting runs ``--frames`` frames of one recording (after a warm-up run of 3 frames in the same
process, so that no compilation or cache load is timed) and reports wall and CPU seconds (all threads):

- ``passive``: tofnav's default (OpenMP threads sleep at once between parallel regions);
- ``spin``: libgomp's own default, as tofnav ran before (``GOMP_SPINCOUNT=300000``: each waiting thread
  spins that long before it sleeps);
- ``one-thread``: ``NUMBA_NUM_THREADS=1``;
- ``workqueue``: numba's own thread pool instead of OpenMP.

    python benchmarks/threads.py REC.mcap [--frames 60] [--rounds 2] [--settings passive,spin]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SETTINGS = {
    "passive": {},
    "spin": {"OMP_WAIT_POLICY": "ACTIVE", "GOMP_SPINCOUNT": "300000"},
    "one-thread": {"NUMBA_NUM_THREADS": "1"},
    "workqueue": {"NUMBA_THREADING_LAYER": "workqueue"},
}

RUN = """
import sys, time
from pathlib import Path
from tofnav_cli.app.process import process_recording
from tofnav_cli.config import Config
from tofnav_cli.io.reader import open_recording
rec, out, frames = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
with open_recording(rec) as r:
    process_recording(r, out.with_suffix(".warm.mcap"), Config(), max_frames=3)
wall, cpu = time.perf_counter(), time.process_time()
with open_recording(rec) as r:
    process_recording(r, out, Config(), max_frames=frames)
print(time.perf_counter() - wall, time.process_time() - cpu)
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--settings", default=",".join(SETTINGS))
    args = parser.parse_args()
    chosen = args.settings.split(",")
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in chosen}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for name in chosen:
                env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
                env.update(SETTINGS[name])
                out = Path(tmp) / f"{name}{r}.mcap"
                cmd = [sys.executable, "-c", RUN, str(args.recording), str(out), str(args.frames)]
                done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
                wall, cpu = (float(v) for v in done.stdout.split()[-2:])
                times[name].append((wall, cpu))
                print(f"{name}: wall {wall:.2f} s, cpu {cpu:.2f} s, load {os.getloadavg()[0]:.1f}", flush=True)
    print(f"| setting | best wall s ({args.frames} frames) | frames/s | lowest CPU s |")
    print("|---|---|---|---|")
    for name, runs in times.items():
        wall = min(w for w, _ in runs)
        print(f"| {name} | {wall:.2f} | {args.frames / wall:.1f} | {min(c for _, c in runs):.2f} |")


if __name__ == "__main__":
    main()
