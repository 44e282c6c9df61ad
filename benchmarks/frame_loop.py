"""CPU time of the frame loop's pieces changed in docs/benchmarks.md ("The frame loop"), before and after.

The pieces alone, in one process, alternating, best of 3, each result asserted equal to the old one:
the statistical outliers (scipy's k-d tree as before, the grid search now) on the voxel clouds of the
recording's first frames, the costmap's column projection and its inflation (scipy's EDT and a cost
per cell as before) on the rolling grids of those frames; the writer with one hand-off per message
against batches; the first frame of the warm-up's chain with its own geometry against the run's;
the input's sha256.

    python benchmarks/frame_loop.py RECORDING.mcap [--frames 80]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit
from scipy import ndimage
from scipy.spatial import cKDTree

from tofnav_cli.chain import outliers, stages
from tofnav_cli.chain.pipeline import Chain, frame_transforms
from tofnav_cli.config import Config
from tofnav_cli.io import writer as w
from tofnav_cli.io.reader import open_recording
from tofnav_cli.io.writer import input_digest
from tofnav_cli.mapping import costmap as cm
from tofnav_cli.mapping import inflation
from tofnav_cli.mapping.inflation import FREE, INSCRIBED, LETHAL, UNKNOWN


def old_outliers(points: Any, neighbours: int, std_multiplier: float) -> Any:
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    n = pts.shape[0]
    if n <= 2:
        return np.ones(n, dtype=np.bool_)
    k = min(int(neighbours), n - 1)
    dist, _ = cKDTree(pts).query(pts, k=k + 1)
    mean_dist = np.asarray(dist, np.float64)[:, 1:].mean(axis=1)
    return mean_dist <= float(mean_dist.mean()) + std_multiplier * float(mean_dist.std(ddof=1))


@njit(cache=False, nogil=True)
def old_project(voxels: Any) -> Any:
    rows, cols, levels = voxels.shape
    costs = np.full((rows, cols), UNKNOWN, np.uint8)
    obstacle = np.zeros((rows, cols), np.bool_)
    hole = np.zeros((rows, cols), np.bool_)
    for r in range(rows):
        for c in range(cols):
            seen_obstacle = seen_hole = seen_free = False
            for k in range(levels):
                v = voxels[r, c, k]
                if v == cm.V_OBSTACLE:
                    seen_obstacle = True
                elif v == cm.V_HOLE:
                    seen_hole = True
                elif v == cm.V_FREE:
                    seen_free = True
            obstacle[r, c] = seen_obstacle
            hole[r, c] = seen_hole and not seen_obstacle
            if seen_obstacle or seen_hole:
                costs[r, c] = LETHAL
            elif seen_free:
                costs[r, c] = FREE
    return costs, obstacle, hole


def old_inflate(costs: Any, resolution: float, inscribed: float, radius: float, scaling: float) -> Any:
    lethal = costs == LETHAL
    out = costs.copy()
    if not lethal.any():
        return out
    distance = ndimage.distance_transform_edt(~lethal) * resolution
    inflated = inflation.inflation_cost(distance, inscribed, scaling)
    inflated[distance > radius] = FREE
    unknown = costs == UNKNOWN
    known = ~unknown
    out[known] = np.maximum(costs[known], inflated[known])
    claim = unknown & (inflated >= INSCRIBED)
    out[claim] = inflated[claim]
    return out


def best_ms(fn: Callable[[Any], object], items: list[Any]) -> float:
    t = time.process_time()
    for x in items:
        fn(x)
    return (time.process_time() - t) * 1e3 / len(items)


def pieces(recording: Path, frames: int) -> None:
    clouds: list[Any] = []
    grids: list[Any] = []
    real = outliers.statistical_outliers

    def spy(points: Any, n: int, s: float) -> Any:
        clouds.append(np.array(points))
        return real(points, n, s)

    stages.outliers.statistical_outliers = spy  # type: ignore[assignment]
    config = Config()
    rec = open_recording(recording)
    tf = rec.transforms()
    chain = Chain(config, rec.camera)
    for frame in rec.frames(max_frames=frames):
        chain.process(frame, *frame_transforms(tf, frame, config))
        grids.append(chain.state.costmap.voxels.copy())
    stages.outliers.statistical_outliers = real  # type: ignore[assignment]
    o = config.outliers
    r = chain.state.costmap
    args = (r.resolution, r.inscribed, r.inflation_radius, r.cost_scaling_factor)
    projected = [cm._project(g)[0] for g in grids]
    for c in clouds:
        assert np.array_equal(old_outliers(c, o.neighbours, o.std_multiplier), real(c, o.neighbours, o.std_multiplier))
    for g, p in zip(grids, projected, strict=True):
        assert all(np.array_equal(a, b) for a, b in zip(old_project(g), cm._project(g), strict=True))
        assert np.array_equal(old_inflate(p, *args), inflation.inflate(p, *args))
    print(f"{len(clouds)} voxel clouds, {np.mean([len(c) for c in clouds]):.0f} voxels on average")
    cases: list[tuple[str, Callable[[Any], object], list[Any]]] = [
        ("outliers before (k-d tree)", lambda c: old_outliers(c, o.neighbours, o.std_multiplier), clouds),
        ("outliers after (grid search)", lambda c: real(c, o.neighbours, o.std_multiplier), clouds),
        ("projection before", old_project, grids),
        ("projection after", cm._project, grids),
        ("inflation before", lambda p: old_inflate(p, *args), projected),
        ("inflation after", lambda p: inflation.inflate(p, *args), projected),
    ]
    best: dict[str, float] = {}
    for _ in range(3):
        for name, fn, items in cases:
            best[name] = min(best.get(name, np.inf), best_ms(fn, items))
    for name, ms in best.items():
        print(f"{name}: {ms:.3f} ms CPU per call")


def write_frames(directory: str, batch: int) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(204, 204, 3)).astype(np.float32)
    labels = rng.integers(0, 4, (204, 204)).astype(np.uint8)
    small = rng.normal(size=(400, 3))
    w.BATCH_MESSAGES, w.BATCH_BYTES = (batch, 1 << 20) if batch > 1 else (1, 1)
    t0, c0 = time.perf_counter(), time.process_time()
    with w.RecordingWriter(Path(directory) / f"batch{batch}.mcap") as out:
        for i in range(300):
            filtered = out.msgs.pointcloud2(i, "c", {("x", "y", "z"): pts, "label": labels}, 204, 204)
            out.write("/f", "sensor_msgs/msg/PointCloud2", filtered, i)
            for topic in ("/o", "/t"):
                cloud = out.msgs.pointcloud2(i, "b", {("x", "y", "z"): small}, 1, 400, dense=True)
                out.write(topic, "sensor_msgs/msg/PointCloud2", cloud, i)
            for topic in ("/a", "/b", "/c", "/d"):
                grid = out.msgs.occupancy_grid(i, "o", np.zeros((4, 4), np.int8), 0.1, (0.0, 0.0))
                out.write(topic, "nav_msgs/msg/OccupancyGrid", grid, i)
    return time.perf_counter() - t0, time.process_time() - c0


def writer() -> None:
    batch = w.BATCH_MESSAGES
    with tempfile.TemporaryDirectory() as d:
        write_frames(d, batch)
        best: dict[str, tuple[float, float]] = {}
        for _ in range(3):
            for b, name in ((1, "writer, one hand-off per message"), (batch, "writer, batches")):
                best[name] = min(best.get(name, (np.inf, np.inf)), write_frames(d, b))
    w.BATCH_MESSAGES = batch
    for name, (wall, cpu) in best.items():
        print(f"{name}: {wall * 1e3 / 300:.2f} ms wall, {cpu * 1e3 / 300:.2f} ms CPU per frame of 7 messages")


def start_up(recording: Path) -> None:
    config = Config()
    rec = open_recording(recording)
    tf = rec.transforms()
    frame = next(iter(rec.frames(max_frames=1)))
    base_from_camera, odom_from_base = frame_transforms(tf, frame, config)
    run = Chain(config, rec.camera)
    run.process(frame, base_from_camera, odom_from_base)  # the kernels loaded, the run's geometry filled
    for label, shared in (("its own geometry (before)", None), ("the run's geometry (after)", run)):
        c0 = time.process_time()
        Chain(config, rec.camera, shares_geometry=shared).process(frame, base_from_camera, odom_from_base)
        print(f"first frame of the warm-up's chain, {label}: {(time.process_time() - c0) * 1e3:.0f} ms CPU")
    c0 = time.process_time()
    input_digest(recording)
    print(f"the input's sha256: {(time.process_time() - c0) * 1e3:.0f} ms CPU")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path)
    parser.add_argument("--frames", type=int, default=80)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}")
    pieces(args.recording, args.frames)
    writer()
    start_up(args.recording)
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
