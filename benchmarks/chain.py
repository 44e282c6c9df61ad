"""Frames per second of ``tofnav process bag`` end to end against the thesis stages called naively through
Open3D, on the same 204x204 frames in the same run; and peak memory of a short against a long run.

1. Synthesizes the ``courtyard`` scene (``tofnav datasets synth``) into a temporary MCAP.
2. tofnav: ``process_recording`` over it (read, every chain stage, rolling costmap, MCAP write), timed
   from the first frame read to the closed output, best of ``--repeat``.
3. Naive: the frames decoded beforehand (not timed), then per frame: amplitude filter and the 5 m
   pass-through (numpy masks),
   ``voxel_down_sample(0.08)``, ``remove_statistical_outlier(20, 1.0)``,
   ``estimate_normals(KDTreeSearchParamKNN(100))`` and the camera-frame normal limit n_y <= -0.2 (normals
   oriented to the camera), best of ``--repeat``. No average filter, no holes, no costmap, no writing:
   the naive figure is the stages alone. Two more naive rows add the rest of the thesis chain's stages:
   its average filter (static camera: a pixel valid in all of the last 10 frames, their mean) before
   them (the naive chain as the thesis runs it), and then also its hole branch
   (``voxel_down_sample(0.02)``, the three zones' point counts) after them.
4. Naive script end to end: what one would script with rosbags and Open3D for the whole job: read the
   depth and amplitude images with rosbags' AnyReader, points from the camera_info rays, the thesis
   average filter as a static camera would have it (a pixel valid in all of the last 10 frames, their
   mean; no motion), the stages of 3., and the obstacle points written to an MCAP through rosbags'
   rosbag2 writer; timed like tofnav, from the first frame read to the closed output, and its frames
   per second counted over the frames read, as tofnav's. Naive on purpose: pinhole rays without the
   distortion, 32FC1 images assumed, and on the driven courtyard the static average keeps only pixels
   valid in all 10 frames and averages different surfaces, so its later stages see other points than
   tofnav's: the same job, not the same work.
5. The PCL peer (``benchmarks/peers/pcl_stages.cpp``, C++17, built with CMake into ``--peer-build`` or a
   temporary directory; skipped with one line when PCL's development files are missing): the frames
   of 3. dumped to a file (not timed), then per frame the thesis stages written directly against PCL:
   amplitude threshold, PassThrough on z, VoxelGrid, StatisticalOutlierRemoval, NormalEstimation with
   k nearest neighbours and the n_y limit, and the hole branch (a finer VoxelGrid, three CropBox zones).
   Its stages alone, no reading, no writing, one thread; tofnav end to end is printed as a ratio to it.
6. Memory: ``tofnav process bag --max-frames K`` in a fresh process for each K of ``--memory-frames``,
   peak resident set (ru_maxrss of the child).

    python benchmarks/chain.py [--frames 60] [--repeat 2] [--memory-frames 50,250] [--recording REC.mcap]
        [--no-speed] [--no-peer] [--peer-build DIR]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import open3d as o3d
import pcl_peer

from tofnav_cli.app.process import process_recording
from tofnav_cli.config import Config
from tofnav_cli.io.reader import open_recording

PASS_THROUGH_M = Config().pass_through.max_m


def synthesize(path: Path, frames: int) -> None:
    cmd = [sys.executable, "-m", "tofnav_cli", "datasets", "synth", "courtyard", "-o", str(path)]
    subprocess.run([*cmd, "--frames", str(frames)], check=True, stdout=subprocess.DEVNULL)


def tofnav_run(path: Path, out: Path, frames: int) -> tuple[float, float]:
    """Wall and CPU seconds (all threads of the process) of one ``process_recording``."""
    start, cpu = time.perf_counter(), time.process_time()
    with open_recording(path) as rec:
        summary = process_recording(rec, out, Config(), max_frames=frames)
    assert summary.frames == frames
    return time.perf_counter() - start, time.process_time() - cpu


def naive_stages(clouds: list[np.ndarray], amplitudes: list[np.ndarray], threshold: float) -> float:
    start = time.perf_counter()
    for pts, amp in zip(clouds, amplitudes, strict=True):
        with np.errstate(invalid="ignore"):
            keep = (amp >= threshold) & (np.linalg.norm(pts, axis=-1) <= PASS_THROUGH_M)  # NaN compares False
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[keep].astype(np.float64)))
        pcd = pcd.voxel_down_sample(0.08)
        pcd, _ = pcd.remove_statistical_outlier(nb_neighbors=20, std_ratio=1.0)
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(100))
        pcd.orient_normals_towards_camera_location(np.zeros(3))
        normals = np.asarray(pcd.normals)
        _obstacle = ~(normals[:, 1] <= -0.2)
    return time.perf_counter() - start


def naive_chain_stages(
    clouds: list[np.ndarray],
    amplitudes: list[np.ndarray],
    threshold: float,
    holes: bool,
    buffer_frames: int = 10,
) -> float:
    """The thesis chain naively (no reading, no writing): the stages of :func:`naive_stages` after the
    thesis's average filter as a static camera has it (a pixel valid in all of the last 10 frames, their
    mean); with ``holes`` also the thesis hole branch (``voxel_down_sample(0.02)``, points of the three
    zones 0.8 - 1.0 m ahead in camera depth, fewer than 50 is a hole)."""
    from collections import deque

    cfg = Config()
    half = cfg.holes.zone_width_m / 2.0
    z_lo, z_hi = cfg.holes.zone_z_m
    bands = ((-3 * half, -half), (-half, half), (half, 3 * half))
    history: deque[np.ndarray] = deque(maxlen=buffer_frames)
    start = time.perf_counter()
    for pts, amp in zip(clouds, amplitudes, strict=True):
        with np.errstate(invalid="ignore"):
            kept = (amp >= threshold) & (np.linalg.norm(pts, axis=-1) <= PASS_THROUGH_M)
        history.append(np.where(kept[..., None], pts, np.nan))
        stack = np.stack(history)
        keep = np.isfinite(stack).all(axis=(0, 3))
        mean = stack[:, keep].mean(axis=0).astype(np.float64)
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(mean))
        pcd = cloud.voxel_down_sample(0.08)
        pcd, _ = pcd.remove_statistical_outlier(nb_neighbors=20, std_ratio=1.0)
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(100))
        pcd.orient_normals_towards_camera_location(np.zeros(3))
        _obstacle = ~(np.asarray(pcd.normals)[:, 1] <= -0.2)
        if not holes:
            continue
        fine = np.asarray(cloud.voxel_down_sample(0.02).points)
        ahead = fine[(fine[:, 2] >= z_lo) & (fine[:, 2] < z_hi)]
        _holes = [int(((ahead[:, 0] >= a) & (ahead[:, 0] < b)).sum()) < cfg.holes.min_points for a, b in bands]
    return time.perf_counter() - start


def naive_script(path: Path, out: Path, frames: int, threshold: float, buffer_frames: int = 10) -> float:
    from collections import deque

    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    point_field = store.types["sensor_msgs/msg/PointField"]
    cloud_type = store.types["sensor_msgs/msg/PointCloud2"]
    fields = [point_field(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
    start = time.perf_counter()
    history: deque[np.ndarray] = deque(maxlen=buffer_frames)
    done = 0
    with AnyReader([path]) as reader, Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn_out = writer.add_connection("/naive/obstacles", "sensor_msgs/msg/PointCloud2", typestore=store)
        wanted = [
            c for c in reader.connections if c.topic in ("/camcube/depth", "/camcube/amplitude", "/camcube/camera_info")
        ]
        rays = None
        depth: dict[int, np.ndarray] = {}
        amp: dict[int, np.ndarray] = {}
        for conn, stamp, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/camcube/camera_info":
                if rays is None:
                    k = np.asarray(msg.k, np.float64).reshape(3, 3)
                    v, u = np.mgrid[0 : msg.height, 0 : msg.width]
                    rays = np.dstack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones(u.shape)])
                continue
            image = np.frombuffer(msg.data, np.float32).reshape(msg.height, msg.width)
            key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            (depth if conn.topic == "/camcube/depth" else amp)[key] = image
            if key not in depth or key not in amp or rays is None:
                continue
            z, a = depth.pop(key), amp.pop(key)
            pts = rays * z[..., None]
            with np.errstate(invalid="ignore"):
                kept = (a >= threshold) & (np.linalg.norm(pts, axis=-1) <= PASS_THROUGH_M)
            history.append(np.where(kept[..., None], pts, np.nan))
            done += 1  # frames read, as tofnav counts them
            if len(history) == buffer_frames:  # the first 9 frames only fill the average
                stack = np.stack(history)
                keep = np.isfinite(stack).all(axis=(0, 3))
                mean = stack[:, keep].mean(axis=0)
                pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(mean))
                pcd = pcd.voxel_down_sample(0.08)
                pcd, _ = pcd.remove_statistical_outlier(nb_neighbors=20, std_ratio=1.0)
                pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(100))
                pcd.orient_normals_towards_camera_location(np.zeros(3))
                obstacle = np.asarray(pcd.points)[~(np.asarray(pcd.normals)[:, 1] <= -0.2)].astype(np.float32)
                cloud = cloud_type(
                    header=msg.header,
                    height=1,
                    width=obstacle.shape[0],
                    fields=fields,
                    is_bigendian=False,
                    point_step=12,
                    row_step=12 * obstacle.shape[0],
                    data=obstacle.reshape(-1).view(np.uint8),
                    is_dense=True,
                )
                writer.write(conn_out, stamp, store.serialize_cdr(cloud, "sensor_msgs/msg/PointCloud2"))
            if done >= frames:
                break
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
    parser.add_argument("--no-peer", action="store_true", help="leave out the PCL peer")
    parser.add_argument("--peer-build", type=Path, help="build directory of the PCL peer (default: temporary)")
    args = parser.parse_args()
    memory_frames = [int(v) for v in args.memory_frames.split(",") if v]
    total = max([args.frames, *memory_frames])
    with tempfile.TemporaryDirectory() as tmp:
        rec = args.recording or Path(tmp) / "courtyard.mcap"
        if args.recording is None:
            synthesize(rec, total)
        if not args.no_speed:
            peer = None if args.no_peer else peer_binary(args.peer_build or Path(tmp) / "peer-build")
            speed(rec, Path(tmp), args.frames, args.repeat, peer)
        print()
        print("| frames | peak MB |")
        print("|---|---|")
        for k in memory_frames:
            print(f"| {k} | {peak_memory_mb(rec, Path(tmp) / f'mem{k}.mcap', k):.0f} |")


def peer_binary(build_dir: Path) -> Path | None:
    """The PCL peer built in ``build_dir``, or None (and one line saying why) when it cannot be built here."""
    why = pcl_peer.missing()
    if why is not None:
        print(f"PCL peer skipped: {why}")
        return None
    return pcl_peer.build(build_dir)


def speed(rec: Path, tmp: Path, frame_count: int, repeat: int, peer: Path | None) -> None:
    """Every case on the same frames, alternating, best of ``repeat`` (and the slowest, for the spread)."""
    with open_recording(rec) as r:
        frames = list(r.frames(max_frames=frame_count))
    clouds = [f.points for f in frames]
    amps = [f.amplitude for f in frames]
    n = len(frames)
    frames_file = tmp / "frames.bin"
    if peer is not None:
        pcl_peer.dump(frames, frames_file)
    tofnav_run(rec, tmp / "warm.mcap", 3)  # compiled kernels loaded before timing
    naive_stages(clouds[:3], amps[:3], 200.0)
    naive_chain_stages(clouds[:3], amps[:3], 200.0, holes=True)
    tofnav_s, tofnav_cpu, naive_s, avg_s, chain_s, script_s = [], [], [], [], [], []
    peer_runs: list[dict[str, float]] = []
    for i in range(repeat):
        wall, cpu = tofnav_run(rec, tmp / "run.mcap", n)
        tofnav_s.append(wall)
        tofnav_cpu.append(cpu)
        if peer is not None:
            peer_runs.append(pcl_peer.run(peer, frames_file, Config()))
        naive_s.append(naive_stages(clouds, amps, 200.0))
        avg_s.append(naive_chain_stages(clouds, amps, 200.0, holes=False))
        chain_s.append(naive_chain_stages(clouds, amps, 200.0, holes=True))
        script_s.append(naive_script(rec, tmp / f"naive{i}", n, 200.0))
    t, b, a, c, e = min(tofnav_s), min(naive_s), min(avg_s), min(chain_s), min(script_s)
    print(f"load average (1 min) at the end: {os.getloadavg()[0]:.2f}")
    print(f"{n} frames of 204x204, best (slowest) of {repeat} alternating runs")
    print("| case | seconds | frames/s |")
    print("|---|---|---|")
    print(
        "| naive Open3D stages alone (voxel, outliers, normals KNN 100, n_y limit) "
        f"| {b:.2f} ({max(naive_s):.2f}) | {n / b:.1f} ({n / max(naive_s):.1f}) |"
    )
    print(
        "| naive Open3D chain alone (static 10-frame average, then the stages above) "
        f"| {a:.2f} ({max(avg_s):.2f}) | {n / a:.1f} ({n / max(avg_s):.1f}) |"
    )
    print(
        "| naive Open3D, every thesis stage alone (static 10-frame average, the stages above, hole branch) "
        f"| {c:.2f} ({max(chain_s):.2f}) | {n / c:.1f} ({n / max(chain_s):.1f}) |"
    )
    print(
        "| tofnav process (read, whole chain, costmap, MCAP write) "
        f"| {t:.2f} ({max(tofnav_s):.2f}) | {n / t:.1f} ({n / max(tofnav_s):.1f}) |"
    )
    print(
        "| naive script end to end (rosbags read, static average, the same stages, rosbags MCAP write) "
        f"| {e:.2f} ({max(script_s):.2f}) | {n / e:.1f} ({n / max(script_s):.1f}) |"
    )
    print(f"tofnav / naive stages frames per second: {b / t:.2f}x")
    print(f"tofnav / naive chain with the average filter frames per second: {a / t:.2f}x")
    print(f"tofnav / naive every thesis stage frames per second: {c / t:.2f}x")
    print(f"tofnav / naive script end to end frames per second: {e / t:.2f}x")
    print(f"tofnav CPU time, all threads: {1000 * min(tofnav_cpu) / n:.1f} ms per frame (best of {repeat})")
    if peer_runs:
        print_peer(peer_runs, n / t)


def print_peer(runs: list[dict[str, float]], tofnav_fps: float) -> None:
    """The PCL peer's stages (the run with the best total) and tofnav end to end as a ratio to them."""
    best = min(runs, key=lambda r: r["total"])
    print()
    print(f"PCL peer, thesis stages alone (one thread), ms per frame, best (slowest) total of {len(runs)}")
    print("| stage | ms per frame |")
    print("|---|---|")
    for name, value in best.items():
        if name != "total" and not name.startswith("count:"):
            print(f"| {name} | {value:.3f} |")
    slowest = max(r["total"] for r in runs)
    print(f"| total | {best['total']:.3f} ({slowest:.3f}) |")
    counts = ", ".join(f"{k[6:]} {v:g}" for k, v in best.items() if k.startswith("count:"))
    print(f"PCL peer counts: {counts}")
    peer_fps = 1000.0 / best["total"]
    print(f"PCL peer stages: {peer_fps:.1f} frames/s")
    print(f"tofnav end to end / PCL peer stages frames per second: {tofnav_fps / peer_fps:.3f}x")


if __name__ == "__main__":
    main()
