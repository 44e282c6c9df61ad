"""Milliseconds per frame of tofnav's image-grid stages against the same work scripted with Open3D / scipy
on the same full-resolution 204x204 courtyard frames, in the same process.

Per frame (after the amplitude filter and the 5 m pass-through; the first ``--warm`` frames fill the
average filter's buffer and are not timed):

- average filter, following the motion: tofnav's ``TemporalAverage.apply`` (each pixel projected into
  the 9 buffered frames) against the generic 3-D way: every buffered cloud in the odometry frame with
  its scipy cKDTree (built once, when the frame arrives, and timed then), the current cloud queried
  for its nearest neighbour in each, a point kept when all 9 neighbours lie within 3 cm, their mean;
- normals on the full-resolution cloud: tofnav's ``grid_normals`` (image window up to 9 x 9 within
  0.06 m) against Open3D's ``estimate_normals(KDTreeSearchParamHybrid(radius=0.06, max_nn=81))`` with
  ``orient_normals_towards_camera_location``: the same neighbourhood in 3-D, found by a k-d tree;
- voxel grid 0.08 m of the full cloud: tofnav's ``voxel_downsample`` against Open3D's
  ``voxel_down_sample``;
- statistical outliers (20 neighbours, 1 sigma) on the voxel cloud: tofnav's ``statistical_outliers``
  against Open3D's ``remove_statistical_outlier``.

Each pair runs alternately, frame by frame; the table gives the mean over the timed frames.

    python benchmarks/stages.py [--frames 60] [--warm 10] [--recording REC.mcap]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from tofnav_cli.chain import filters, normals, outliers, voxel
from tofnav_cli.chain.pipeline import frame_transforms
from tofnav_cli.chain.stages import temporal_average
from tofnav_cli.config import Config
from tofnav_cli.io.reader import open_recording


def timed(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[Any, float]:
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, (time.perf_counter() - start) * 1e3


def o3d_normals(points: np.ndarray, radius: float) -> np.ndarray:
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=81))
    pcd.orient_normals_towards_camera_location(np.zeros(3))
    return np.asarray(pcd.normals)


def o3d_voxels(points: np.ndarray, leaf: float) -> Any:
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)).voxel_down_sample(leaf)


def o3d_outliers(points: np.ndarray, neighbours: int, std_ratio: float) -> Any:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return cloud.remove_statistical_outlier(nb_neighbors=neighbours, std_ratio=std_ratio)


class KdTreeAverage:
    """The motion-following average done with 3-D nearest neighbours (the generic way)."""

    def __init__(self, buffer_frames: int, tolerance_m: float) -> None:
        self.buffer: deque[tuple[Any, np.ndarray]] = deque(maxlen=buffer_frames - 1)
        self.tolerance = tolerance_m

    def apply(self, points_odom: np.ndarray) -> np.ndarray:
        keep = np.ones(points_odom.shape[0], bool)
        total = points_odom.copy()
        for tree, cloud in self.buffer:
            dist, idx = tree.query(points_odom, k=1)
            keep &= dist <= self.tolerance
            total += cloud[idx]
        used = len(self.buffer) + 1
        self.buffer.append((cKDTree(points_odom), points_odom))  # the tree of the new frame, timed here
        mean: np.ndarray = total[keep] / used
        return mean


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--warm", type=int, default=10)
    parser.add_argument("--recording", type=Path)
    args = parser.parse_args()
    cfg = Config()
    with tempfile.TemporaryDirectory() as tmp:
        rec_path = args.recording or Path(tmp) / "courtyard.mcap"
        if args.recording is None:
            cmd = [sys.executable, "-m", "tofnav_cli", "datasets", "synth", "courtyard", "-o", str(rec_path)]
            subprocess.run([*cmd, "--frames", str(args.frames + args.warm)], check=True, stdout=subprocess.DEVNULL)
        run(rec_path, cfg, args.frames, args.warm)


def run(path: Path, cfg: Config, frame_count: int, warm: int) -> None:
    a, n = cfg.average_filter, cfg.normals
    ours_avg = temporal_average(a)
    tree_avg = KdTreeAverage(a.buffer_frames, a.max_disagreement_m)
    ms: dict[str, list[float]] = {
        k: [] for k in ("avg", "avg_kd", "nrm", "nrm_o3d", "vox", "vox_o3d", "sor", "sor_o3d")
    }
    with open_recording(path) as rec:
        tf = rec.transforms()
        camera = rec.camera
        assert camera is not None
        for i, frame in enumerate(rec.frames(max_frames=frame_count + warm)):
            base_from_cam, odom_from_base = frame_transforms(tf, frame, cfg)
            odom_from_cam = odom_from_base @ base_from_cam
            valid = frame.valid & np.isfinite(frame.points).all(axis=-1)
            valid = filters.amplitude_filter(valid, frame.amplitude, cfg.amplitude_filter.threshold)
            pts = frame.points.astype(np.float32)
            cloud_odom = pts[valid].astype(np.float64) @ odom_from_cam[:3, :3].T + odom_from_cam[:3, 3]
            (avg_pts, avg_valid), t_ours = timed(ours_avg.apply, pts, valid, odom_from_cam, camera, frame.amplitude)
            _, t_kd = timed(tree_avg.apply, cloud_odom)
            keep, cam_pts, base = filters.pass_through_to_base(
                avg_valid, avg_pts, cfg.pass_through.min_m, cfg.pass_through.max_m, base_from_cam
            )
            heights = np.where(keep, base[..., 2], 0.0).astype(np.float32)
            focal = 0.5 * (camera.fx + camera.fy)
            grid_args = (cam_pts, keep, heights, focal, n.radius_m, n.max_half_window_px, n.min_neighbours)
            _, t_nrm = timed(normals.grid_normals, *grid_args)
            flat = cam_pts[keep].astype(np.float64)
            _, t_nrm_o3d = timed(o3d_normals, flat, n.radius_m)
            leaf = cfg.voxel.obstacle_leaf_m
            (cents, _, _), t_vox = timed(voxel.voxel_downsample, flat, leaf)
            _, t_vox_o3d = timed(o3d_voxels, flat, leaf)
            o = cfg.outliers
            _, t_sor = timed(outliers.statistical_outliers, cents, o.neighbours, o.std_multiplier)
            _, t_sor_o3d = timed(o3d_outliers, cents, o.neighbours, o.std_multiplier)
            if i < warm:
                continue
            times = (t_ours, t_kd, t_nrm, t_nrm_o3d, t_vox, t_vox_o3d, t_sor, t_sor_o3d)
            for key, value in zip(ms, times, strict=True):
                ms[key].append(value)
    count = len(ms["avg"])
    print(f"{count} courtyard frames of 204x204 after {warm} to fill the buffer; mean ms per frame")
    print("| stage | tofnav ms | Open3D / scipy ms | speed-up |")
    print("|---|---|---|---|")
    rows = (
        ("average filter following the motion (vs. cKDTree per buffered frame)", "avg", "avg_kd"),
        ("normals, full resolution (vs. Open3D hybrid radius 0.06 m, 81 neighbours)", "nrm", "nrm_o3d"),
        ("voxel grid 0.08 m (vs. Open3D voxel_down_sample)", "vox", "vox_o3d"),
        ("statistical outliers 20 / 1.0 (vs. Open3D remove_statistical_outlier)", "sor", "sor_o3d"),
    )
    for label, ours, theirs in rows:
        m_ours, m_theirs = float(np.mean(ms[ours])), float(np.mean(ms[theirs]))
        print(f"| {label} | {m_ours:.2f} | {m_theirs:.2f} | {m_theirs / m_ours:.1f}x |")


if __name__ == "__main__":
    main()
