"""Small recordings on disk from the hand-made scenes: the synthetic topics plus a truth directory.

Topics as the synthetic recordings: /camcube/depth (32FC1 z-depth, NaN no return), /camcube/amplitude,
/camcube/intensity, /camcube/camera_info, /scan, /odom, /tf (odom -> base_footprint), /tf_static (the
Teo chain). The truth directory ``OUT.truth/`` holds truth.json, labels.npy, range.npy and grid.npz.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tests.chain.scenes import Scene, make_frame, pose, thesis_camera, truth_cells
from tofnav_cli.config import Config
from tofnav_cli.core.frames import LaserScan, Odometry, StampedTransform
from tofnav_cli.core.transforms import matrix_from_rpy, quaternion_from_matrix, quaternion_from_yaw
from tofnav_cli.io import normalized
from tofnav_cli.io.writer import RecordingWriter, input_digest

GRID_ORIGIN = (-2.0, -3.0)
GRID_SHAPE = (120, 140)
RES = 0.05


def write_recording(
    out: Path,
    scene: Scene,
    frames: int,
    *,
    step_m: float = 0.03,
    with_tf_static: bool = True,
    with_odom: bool = True,
    period_ns: int = 100_000_000,
) -> Path:
    """Drive straight along x through ``scene``; write the recording at ``out`` and its truth beside it."""
    cfg = Config()
    camera = thesis_camera()
    labels, ranges, hits, stamps, poses = [], [], [], [], []
    with RecordingWriter(out) as w:
        m = w.msgs
        if with_tf_static:
            static = [
                StampedTransform(
                    0,
                    t.parent,
                    t.child,
                    np.asarray(t.translation, float),
                    quaternion_from_matrix(matrix_from_rpy(t.translation, t.rpy)),
                    True,
                )
                for t in cfg.frames.tf_chain
            ]
            normalized.write_transforms(w, static, stamp_ns=period_ns)
        for i in range(frames):
            stamp = (i + 1) * period_ns
            x = step_m * i
            p = pose(x, 0.0, 0.0)
            frame, label, hit = make_frame(scene, p, stamp_ns=stamp, index=i, noise_seed=i)
            depth = np.where(frame.valid, frame.points[..., 2], np.nan).astype(np.float32)
            w.write("/camcube/depth", "sensor_msgs/msg/Image", m.image(stamp, "camera", depth, "32FC1"), stamp)
            w.write(
                "/camcube/amplitude",
                "sensor_msgs/msg/Image",
                m.image(stamp, "camera", frame.amplitude.astype(np.float32), "32FC1"),
                stamp,
            )
            w.write(
                "/camcube/intensity",
                "sensor_msgs/msg/Image",
                m.image(stamp, "camera", frame.intensity.astype(np.float32), "32FC1"),
                stamp,
            )
            w.write(
                "/camcube/camera_info",
                "sensor_msgs/msg/CameraInfo",
                m.camera_info(stamp, "camera", camera),
                stamp,
            )
            scan = LaserScan(stamp, "front_laser", -2.356, 0.0043633, 0.1, 30.0, np.full(1081, 4.0, np.float32))
            normalized.write_scan(w, scan, log_ns=stamp)
            q = quaternion_from_yaw(0.0)
            if with_odom:
                normalized.write_odometry(
                    w,
                    Odometry(stamp, "odom", "base_footprint", np.array([x, 0.0, 0.0]), q, np.zeros(3), np.zeros(3)),
                    log_ns=stamp,
                )
                normalized.write_transforms(
                    w, [StampedTransform(stamp, "odom", "base_footprint", np.array([x, 0.0, 0.0]), q)]
                )
            labels.append(label)
            ranges.append(np.linalg.norm(frame.points, axis=-1).astype(np.float32))
            hits.append((label, hit))
            stamps.append(stamp)
            poses.append([x, 0.0, 0.0])
    obstacles, holes, seen = truth_cells(scene, hits, RES, GRID_ORIGIN, GRID_SHAPE)
    truth = Path(str(out).rstrip("/") + ".truth")
    truth.mkdir(parents=True, exist_ok=True)
    meta = {
        "scene": "hand-made",
        "seed": 0,
        "frames": frames,
        "stamps_ns": stamps,
        "label_codes": {"none": 0, "ground": 1, "obstacle": 2, "hole": 3},
        "camera": {
            "width": 204,
            "height": 204,
            "fx": camera.fx,
            "fy": camera.fy,
            "cx": camera.cx,
            "cy": camera.cy,
            "distortion": list(camera.distortion),
        },
        "static_transforms": [
            {"parent": t.parent, "child": t.child, "translation": t.translation, "rpy": t.rpy}
            for t in cfg.frames.tf_chain
        ],
        "poses": poses,
        "grid": {"frame": "odom", "resolution": RES, "origin": list(GRID_ORIGIN), "shape": list(GRID_SHAPE)},
        "max_step_m": cfg.traversability.max_step_m,
        "view_range_m": cfg.pass_through.max_m,
        "recording": out.name,
        "recording_digest": input_digest(out),
    }
    (truth / "truth.json").write_text(json.dumps(meta), encoding="utf-8")
    np.save(truth / "labels.npy", np.stack(labels).astype(np.uint8))
    np.save(truth / "range.npy", np.stack(ranges))
    np.savez(truth / "grid.npz", obstacles=obstacles, holes=holes, seen=seen)
    return truth
