"""Frames per second of tofnav's reader against a bare rosbags read-and-deserialize loop, same file, same run.

Builds two 204x204 recordings in a temporary directory with tofnav's writer (MCAP, zstd):
``cloud``, an organized PointCloud2 (x y z amplitude intensity float32) per frame, and ``depth``, a 32FC1
depth Image + a 32FC1 amplitude Image per frame with one CameraInfo. Then times, on each file,
``Recording.frames()`` (decoded ToFFrames, points projected for the depth images) and the bare loop
(rosbags AnyReader.messages + deserialize of the same topics, nothing else), alternately, ``--repeat``
rounds of one run each. Both wall time and the process's CPU time are taken: on a machine shared with
other jobs the CPU time is the steadier of the two. The table gives the best of the rounds for each
reader and the spread of the per-round ratios.

    python benchmarks/read_throughput.py [--frames 1000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.io.reader import open_recording
from tofnav_cli.io.writer import RecordingWriter

SIZE = 204
CAMERA = CameraModel(SIZE, SIZE, 280.359, 282.251, 94.8891, 115.451, (-0.428663, 0.221012, -0.000661, 0.000732, 0.0))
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
            out.write("/camcube/depth", "sensor_msgs/msg/Image", out.msgs.image(t, "camera", depth, "32FC1"), t)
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


def warm_up(path: Path) -> None:
    """Imports and the Humble type store, built before the first timed round of either reader."""
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)):
        pass
    open_recording(path).close()


@dataclass
class Timing:
    wall_s: list[float] = field(default_factory=list)
    cpu_s: list[float] = field(default_factory=list)

    def run(self, func: Callable[[], int]) -> int:
        wall, cpu = time.perf_counter(), time.process_time()
        n = func()
        self.wall_s.append(time.perf_counter() - wall)
        self.cpu_s.append(time.process_time() - cpu)
        return n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=5, help="rounds of both readers; the best time counts")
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
            warm_up(path)
            bare, tof = Timing(), Timing()
            for _ in range(args.repeat):  # alternate the two readers
                messages = bare.run(lambda path=path, topics=topics: bare_read(path, topics))
                frames = tof.run(lambda path=path: count_frames(path))
                if frames != args.frames or messages != args.frames * len(topics):
                    raise SystemExit(f"{kind}: read {frames} frames and {messages} messages of {args.frames}")
            rounds = [t / b for t, b in zip(tof.wall_s, bare.wall_s, strict=True)]
            rows.append(
                (
                    kind,
                    size_mb,
                    args.frames / min(bare.wall_s),
                    args.frames / min(tof.wall_s),
                    min(tof.wall_s) / min(bare.wall_s),
                    min(tof.cpu_s) / min(bare.cpu_s),
                    f"{min(rounds):.2f}-{max(rounds):.2f}",
                )
            )
            path.unlink()
    print(
        f"{'recording':<10} {'MB':>7} {'bare fps':>9} {'tofnav fps':>11} {'time ratio':>11} "
        f"{'cpu ratio':>10} {'per-round ratios':>17}"
    )
    for kind, size_mb, bare_fps, tof_fps, ratio, cpu_ratio, spread in rows:
        print(
            f"{kind:<10} {size_mb:>7.1f} {bare_fps:>9.1f} {tof_fps:>11.1f} {ratio:>11.2f} "
            f"{cpu_ratio:>10.2f} {spread:>17}"
        )


def count_frames(path: Path) -> int:
    count = 0
    with open_recording(path) as recording:
        for frame in recording.frames():
            count += frame.points.shape[0] == SIZE
    return count


if __name__ == "__main__":
    main()
