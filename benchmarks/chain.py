"""Frames per second of ``tofnav process bag`` end to end against the thesis stages called naively through
Open3D, on the same 204x204 frames in the same run; and peak memory of a short against a long run.

1. Synthesizes the ``courtyard`` scene (``tofnav datasets synth``) into a temporary MCAP.
2. tofnav: ``process_recording`` over it (read, every chain stage, rolling costmap, MCAP write), timed
   from the first frame read to the closed output, best of ``--repeat``.
3. Naive: the frames decoded beforehand (not timed), then per frame: amplitude filter (numpy mask),
   ``voxel_down_sample(0.08)``, ``remove_statistical_outlier(20, 1.0)``,
   ``estimate_normals(KDTreeSearchParamKNN(100))`` and the camera-frame normal limit n_y <= -0.2 (normals
   oriented to the camera), best of ``--repeat``. No average filter, no holes, no costmap, no writing:
   the naive figure is the stages alone.
4. Memory: ``tofnav process bag --max-frames K`` in a fresh process for each K of ``--memory-frames``,
   peak resident set (ru_maxrss of the child).

    python benchmarks/chain.py [--frames 60] [--repeat 2] [--memory-frames 50,250] [--recording REC.mcap]
        [--no-speed]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import open3d as o3d

from tofnav_cli.chain.run import process_recording
from tofnav_cli.config import Config
from tofnav_cli.io.reader import open_recording


def synthesize(path: Path, frames: int) -> None:
    cmd = [sys.executable, "-m", "tofnav_cli", "datasets", "synth", "courtyard", "-o", str(path)]
    subprocess.run([*cmd, "--frames", str(frames)], check=True, stdout=subprocess.DEVNULL)


def tofnav_run(path: Path, out: Path, frames: int) -> float:
    start = time.perf_counter()
    with open_recording(path) as rec:
        summary = process_recording(rec, out, Config(), max_frames=frames)
    assert summary["frames"] == frames
    return time.perf_counter() - start


def naive_stages(clouds: list[np.ndarray], amplitudes: list[np.ndarray], threshold: float) -> float:
    start = time.perf_counter()
    for pts, amp in zip(clouds, amplitudes, strict=True):
        keep = np.isfinite(pts).all(axis=-1) & (amp >= threshold)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[keep].astype(np.float64)))
        pcd = pcd.voxel_down_sample(0.08)
        pcd, _ = pcd.remove_statistical_outlier(nb_neighbors=20, std_ratio=1.0)
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(100))
        pcd.orient_normals_towards_camera_location(np.zeros(3))
        normals = np.asarray(pcd.normals)
        _obstacle = ~(normals[:, 1] <= -0.2)
    return time.perf_counter() - start


def peak_memory_mb(path: Path, out: Path, frames: int) -> float:
    code = (
        "import resource, subprocess, sys; "
        f"subprocess.run([sys.executable, '-m', 'tofnav_cli', 'process', 'bag', {str(path)!r}, '-o', {str(out)!r}, "
        f"'--max-frames', '{frames}'], check=True, stdout=subprocess.DEVNULL); "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
    )
    kb = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    return int(kb.strip()) / 1024.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--memory-frames", default="50,250")
    parser.add_argument("--recording", type=Path, help="an existing courtyard recording (default: synthesize)")
    parser.add_argument("--no-speed", action="store_true", help="only the memory runs")
    args = parser.parse_args()
    memory_frames = [int(v) for v in args.memory_frames.split(",") if v]
    total = max([args.frames, *memory_frames])
    with tempfile.TemporaryDirectory() as tmp:
        rec = args.recording or Path(tmp) / "courtyard.mcap"
        if args.recording is None:
            synthesize(rec, total)
        if not args.no_speed:
            speed(rec, Path(tmp), args.frames, args.repeat)
        print()
        print("| frames | peak MB |")
        print("|---|---|")
        for k in memory_frames:
            print(f"| {k} | {peak_memory_mb(rec, Path(tmp) / f'mem{k}.mcap', k):.0f} |")


def speed(rec: Path, tmp: Path, frame_count: int, repeat: int) -> None:
    """Both chains on the same frames, alternating, best of ``repeat`` (and the slowest, for the spread)."""
    with open_recording(rec) as r:
        frames = list(r.frames(max_frames=frame_count))
    clouds = [f.points for f in frames]
    amps = [f.amplitude for f in frames]
    n = len(frames)
    tofnav_run(rec, tmp / "warm.mcap", 3)  # compiled kernels loaded before timing
    naive_stages(clouds[:3], amps[:3], 200.0)
    tofnav_s, naive_s = [], []
    for _ in range(repeat):
        tofnav_s.append(tofnav_run(rec, tmp / "run.mcap", n))
        naive_s.append(naive_stages(clouds, amps, 200.0))
    t, b = min(tofnav_s), min(naive_s)
    print(f"{n} frames of 204x204, best (slowest) of {repeat} alternating runs")
    print("| case | seconds | frames/s |")
    print("|---|---|---|")
    print(
        "| naive Open3D stages alone (voxel, outliers, normals KNN 100, n_y limit) "
        f"| {b:.2f} ({max(naive_s):.2f}) | {n / b:.1f} ({n / max(naive_s):.1f}) |"
    )
    print(
        "| tofnav process (read, whole chain, costmap, MCAP write) "
        f"| {t:.2f} ({max(tofnav_s):.2f}) | {n / t:.1f} ({n / max(tofnav_s):.1f}) |"
    )
    print(f"tofnav / naive frames per second: {b / t:.2f}x")


if __name__ == "__main__":
    main()
