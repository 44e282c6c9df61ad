"""Frames per second of tofnav's reader against a bare rosbags read-and-deserialize loop, same file, same run.

Builds two 204x204 recordings in a temporary directory with tofnav's writer (MCAP, zstd):
``cloud``, an organized PointCloud2 (x y z amplitude intensity float32) per frame, and ``depth``, a 32FC1
depth Image + a 32FC1 amplitude Image per frame with one CameraInfo. Then times, on each file,
``Recording.frames()`` (decoded ToFFrames, points projected for the depth images) and the bare loop
(rosbags AnyReader.messages + deserialize of the same topics, nothing else), alternately, best of
``--repeat`` runs each.

    python benchmarks/read_throughput.py [--frames 1000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.io.reader import open_recording
from tofnav_cli.io.writer import RecordingWriter

SIZE = 204
CAMERA = CameraModel(
    SIZE, SIZE, 280.359, 282.251, 94.8891, 115.451, (-0.428663, 0.221012, -0.000661, 0.000732, 0.0)
)
T0 = 1_700_000_000_000_000_000
PERIOD = 50_000_000  # 20 Hz


def scene(i: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A tilted floor 1..3 m away with noise, and its amplitude falling with distance."""
    rows = np.linspace(1.0, 3.0, SIZE, dtype=np.float32)[:, None]
    depth = np.repeat(rows, SIZE, axis=1) + 0.01 * i + rng.normal(0, 0.01, (SIZE, SIZE)).astype(np.float32)
    depth[rng.random((SIZE, SIZE)) < 0.02] = np.nan
    amplitude = (2000.0 / depth**2).astype(np.float32)
    return depth.astype(np.float32), amplitude


def build_cloud(path: Path, frames: int) -> None:
    rng = np.random.default_rng(0)
    rays = CAMERA.pixel_rays()
    with RecordingWriter(path) as out:
        for i in range(frames):
            depth, amplitude = scene(i, rng)
            pts = (rays / rays[..., 2:3] * depth[..., None]).astype(np.float32)
            fields = {
                "x": pts[..., 0],
                "y": pts[..., 1],
                "z": pts[..., 2],
                "amplitude": amplitude,
                "intensity": amplitude * 0.5,
            }
            t = T0 + i * PERIOD
            out.write(
                "/tof/points",
                "sensor_msgs/msg/PointCloud2",
                out.msgs.pointcloud2(t, "camera", fields, SIZE, SIZE),
                t,
            )


def build_depth(path: Path, frames: int) -> None:
    rng = np.random.default_rng(0)
    with RecordingWriter(path) as out:
        out.write(
            "/camcube/camera_info",
            "sensor_msgs/msg/CameraInfo",
            out.msgs.camera_info(T0, "camera", CAMERA),
            T0,
        )
        for i in range(frames):
            depth, amplitude = scene(i, rng)
            t = T0 + i * PERIOD
            out.write(
                "/camcube/depth", "sensor_msgs/msg/Image", out.msgs.image(t, "camera", depth, "32FC1"), t
            )
            out.write(
                "/camcube/amplitude",
                "sensor_msgs/msg/Image",
                out.msgs.image(t, "camera", amplitude, "32FC1"),
                t,
            )


def bare_read(path: Path, topics: tuple[str, ...]) -> int:
    count = 0
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, _, raw in reader.messages(connections=conns):
            reader.deserialize(raw, conn.msgtype)
            count += 1
    return count


def timed(func: Callable[[], int]) -> tuple[float, int]:
    start = time.perf_counter()
    n = func()
    return time.perf_counter() - start, n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=3, help="runs of each reader; the best time counts")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for kind, build, topics in (
            ("cloud", build_cloud, ("/tof/points",)),
            ("depth", build_depth, ("/camcube/depth", "/camcube/amplitude")),
        ):
            path = Path(tmp) / f"{kind}.mcap"
            build(path, args.frames)
            size_mb = path.stat().st_size / 1e6
            bare_s, tof_s = float("inf"), float("inf")
            for _ in range(args.repeat):  # alternate the two readers; keep the best time of each
                seconds, messages = timed(lambda path=path, topics=topics: bare_read(path, topics))
                bare_s = min(bare_s, seconds)
                seconds, frames = timed(lambda path=path: count_frames(path))
                tof_s = min(tof_s, seconds)
                if frames != args.frames or messages != args.frames * len(topics):
                    raise SystemExit(f"{kind}: read {frames} frames and {messages} messages of {args.frames}")
            rows.append((kind, size_mb, args.frames / bare_s, args.frames / tof_s, tof_s / bare_s))
            path.unlink()
    print(
        f"{'recording':<10} {'MB':>7} {'bare rosbags fps':>17} {'tofnav fps':>11} {'tofnav / bare time':>19}"
    )
    for kind, size_mb, bare_fps, tof_fps, ratio in rows:
        print(f"{kind:<10} {size_mb:>7.1f} {bare_fps:>17.1f} {tof_fps:>11.1f} {ratio:>19.2f}")


def count_frames(path: Path) -> int:
    count = 0
    with open_recording(path) as recording:
        for frame in recording.frames():
            count += frame.points.shape[0] == SIZE
    return count


if __name__ == "__main__":
    main()
