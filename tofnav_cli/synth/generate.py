"""Synthesize a scene: camera frames through the CamCube model, laser scans, odometry, TF and the truth.

Frames are produced one at a time (:func:`render_frames`) and streamed to the writer; the truth's
per-frame arrays go straight to disk. Stamps start at a fixed instant (:data:`SYNTH_EPOCH_NS`) so
that the same scene, options and seed give byte-identical outputs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli import __version__
from tofnav_cli.config import Config
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import LaserScan, Odometry, StampedTransform
from tofnav_cli.core.transforms import matrix_from_rpy, quaternion_from_yaw
from tofnav_cli.errors import InputError
from tofnav_cli.io.camcube import CamCubeWriter, CaptureInfo
from tofnav_cli.io.truth_layout import truth_dir_for
from tofnav_cli.io.writer import (
    RecordingWriter,
    commit_path,
    discard_path,
    input_digest,
    output_format_for,
    temporary_path,
)
from tofnav_cli.synth.artifacts import ArtifactModel, apply_mounting, artifact_params
from tofnav_cli.synth.laser import LaserParams, simulate_scan
from tofnav_cli.synth.layouts import RANDOM_SCENE, random_scene
from tofnav_cli.synth.motion import odometry_poses, pose_matrix, true_poses
from tofnav_cli.synth.raycast import LABEL_NONE, SceneGeometry
from tofnav_cli.synth.render import ToFRig
from tofnav_cli.synth.scenes import Scene, load_scene, scene_geometry
from tofnav_cli.synth.sensor import Measurement
from tofnav_cli.synth.truth import (
    FrameArrayWriter,
    GroundTruth,
    footprint_grids,
    grid_for,
)

SYNTH_EPOCH_NS = 1_325_376_000 * 1_000_000_000  # 2012-01-01T00:00:00Z, the first stamp of every recording
FORMATS = ("ros1", "ros2", "mcap", "camcube")
KINDS = ("depth", "cloud")  # what carries the camera in ROS formats: depth + amplitude images, or a cloud
TOPICS = {
    "depth": "/camcube/depth",
    "amplitude": "/camcube/amplitude",
    "intensity": "/camcube/intensity",
    "camera_info": "/camcube/camera_info",
    "cloud": "/camcube/points",
    "scan": "/scan",
    "odom": "/odom",
    "tf": "/tf",
    "tf_static": "/tf_static",
}
GRID_MARGIN_M = 6.0  # the truth grid reaches this far beyond objects and path (the 5 m camera view fits)


def camera_model(config: Config) -> CameraModel:
    """The camera of the configuration (thesis intrinsics and distortion by default)."""
    i = config.intrinsics
    return CameraModel(config.camera.width, config.camera.height, i.fx, i.fy, i.cx, i.cy, tuple(i.distortion))


def chain_matrices(scene: Scene) -> list[tuple[str, str, npt.NDArray[np.float64]]]:
    return [(tf.parent, tf.child, matrix_from_rpy(tf.translation, tf.rpy)) for tf in scene.tf_chain]


def base_from(frame: str, chain: list[tuple[str, str, npt.NDArray[np.float64]]], base: str) -> npt.NDArray[np.float64]:
    """Matrix mapping points of ``frame`` into ``base`` through the static chain."""
    parents = {child: (parent, m) for parent, child, m in chain}
    m = np.eye(4)
    current = frame
    while current != base:
        if current not in parents:
            raise InputError(f"TF chain: no static path from '{frame}' to '{base}'")
        parent, edge = parents[current]
        m = edge @ m
        current = parent
    return m


@dataclass
class SynthFrame:
    index: int
    stamp_ns: int
    pose: npt.NDArray[np.float64]  # true x, y, yaw of base_footprint in odom
    odom_pose: npt.NDArray[np.float64]
    twist: tuple[float, float]  # odometry linear, angular velocity
    measurement: Measurement
    depth: npt.NDArray[np.float32]  # z-depth (REP 118)
    labels: npt.NDArray[np.uint8]
    range: npt.NDArray[np.float32]
    seen_xy: npt.NDArray[np.float64]  # world x y of true camera hits within the view range
    scan: LaserScan


class Synthesizer:
    """Everything fixed over a recording: geometry, rays, vignetting, fixed pattern, poses."""

    def __init__(
        self,
        scene: Scene,
        config: Config,
        frames: int,
        rate_hz: float,
        seed: int,
        *,
        subpixels: int = 2,
        laser: LaserParams | None = None,
        supersample_all: bool = False,
    ) -> None:
        if frames < 1:
            raise InputError(f"--frames {frames}: expected at least 1")
        if not rate_hz > 0:
            raise InputError(f"--rate {rate_hz}: expected a rate > 0 Hz")
        self.scene, self.config, self.frames, self.rate_hz, self.seed = scene, config, frames, rate_hz, seed
        self.geometry: SceneGeometry = scene_geometry(scene, config)
        self.camera = camera_model(config)
        self.params = scene.artifacts.sensor_params(scene.sensor)
        self.laser = laser or LaserParams()
        self.chain = chain_matrices(scene)
        base = config.frames.base_frame
        self.base_from_camera = base_from(config.camera.frame_id, self.chain, base)
        self.base_from_laser = base_from(config.frames.laser_frame, self.chain, base)
        self.rig = ToFRig(self.camera, self.params, seed, subpixels=subpixels, supersample_all=supersample_all)
        period = round(1e9 / rate_hz)
        self.stamps = [SYNTH_EPOCH_NS + k * period for k in range(frames)]
        self.poses = true_poses(scene, np.arange(frames) * (period / 1e9))
        self.odom = odometry_poses(self.poses, scene.odometry, np.random.default_rng([seed, 3]))
        self.view_range = config.pass_through.max_m
        self.truth_range = self.params.unambiguous_range_m
        self.artifacts: ArtifactModel | None = None
        if scene.artifacts.active:
            rays = self.rig.centre_rays.reshape(self.camera.height, self.camera.width, 3)
            self.artifacts = ArtifactModel(scene.artifacts, self.params, self.geometry, rays, seed)

    def static_transforms(self) -> list[dict[str, Any]]:
        return [
            {"parent": tf.parent, "child": tf.child, "translation": list(tf.translation), "rpy": list(tf.rpy)}
            for tf in self.scene.tf_chain
        ]

    def frames_iter(self) -> Iterator[SynthFrame]:
        cam_rng = np.random.default_rng([self.seed, 1])
        laser_rng = np.random.default_rng([self.seed, 2])
        h, w = self.camera.height, self.camera.width
        period_s = 1.0 / self.rate_hz
        for k, stamp in enumerate(self.stamps):
            world_base = pose_matrix(self.poses[k])
            frame = self.rig.render(self.geometry, world_base @ self.base_from_camera, cam_rng)
            true_range = frame.true_range(h, w)
            labels = frame.centre.label.reshape(h, w).copy()
            far = ~(true_range <= self.truth_range)
            labels[far] = LABEL_NONE
            truth_range = np.where(far, np.nan, true_range).astype(np.float32)
            hits = frame.origin + frame.centre_dirs * frame.centre.range[:, np.newaxis]
            near = frame.centre.range <= self.view_range
            seen = hits[near]
            measurement, depth = frame.measurement, frame.depth
            if self.artifacts is not None:
                hit_xy = np.where(frame.centre.hit[:, np.newaxis], hits[:, :2], np.nan).reshape(h, w, 2)
                measurement, depth = self.artifacts.apply(measurement, truth_range, labels, hit_xy)
            scan = simulate_scan(
                self.geometry,
                world_base @ self.base_from_laser,
                self.laser,
                laser_rng,
                stamp,
                frame_id=self.config.frames.laser_frame,
            )
            if k == 0:
                twist = (0.0, 0.0)
            else:
                d = self.odom[k] - self.odom[k - 1]
                twist = (math.hypot(d[0], d[1]) / period_s, d[2] / period_s)
            yield SynthFrame(
                k,
                stamp,
                self.poses[k],
                self.odom[k],
                twist,
                measurement,
                depth,
                labels,
                truth_range,
                seen[:, :2],
                scan,
            )


@dataclass
class SynthResult:
    path: Path
    truth_dir: Path
    format: str
    scene: str
    frames: int
    rate_hz: float
    seed: int
    raw_phase: bool
    topics: dict[str, int]
    kind: str = "depth"

    def to_json(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "truth": str(self.truth_dir),
            "format": self.format,
            "scene": self.scene,
            "frames": self.frames,
            "rate_hz": self.rate_hz,
            "seed": self.seed,
            "raw_phase": self.raw_phase,
            "kind": self.kind,
            "topics": self.topics,
        }


def _metadata(scene: Scene, config: Config, options: dict[str, Any]) -> dict[str, str]:
    import json

    digest = "sha256:" + hashlib.sha256(scene.source).hexdigest()
    flags = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in options.items())
    meta = {
        "tofnav_version": __version__,
        "command_line": f"tofnav datasets synth {scene.name} {flags}",
        "configuration": json.dumps(config.to_dict(), sort_keys=True),
        "input": scene.path.name,
        "input_digest": digest,
        "scene": scene.name,
        "synthetic": "true",
    }
    if scene.artifacts.active:
        meta["artifacts"] = json.dumps(scene.artifacts.to_dict(), sort_keys=True)
    return meta


class _TruthSink:
    """The per-frame truth, straight to disk: labels and ranges, and the cells the camera saw."""

    def __init__(self, directory: Path, synth: Synthesizer) -> None:
        h, w = synth.camera.height, synth.camera.width
        self.grid = grid_for(synth.geometry, synth.poses, synth.config.costmap.resolution_m, GRID_MARGIN_M)
        self.seen = np.zeros(self.grid.shape, bool)
        self.labels = FrameArrayWriter(directory / "labels.npy", synth.frames, h, w, np.uint8)
        self.range = FrameArrayWriter(directory / "range.npy", synth.frames, h, w, np.float32)

    def record(self, frame: SynthFrame) -> None:
        self.labels.write(frame.index, frame.labels)
        self.range.write(frame.index, frame.range)
        rows, cols = self.grid.cells(frame.seen_xy)
        self.seen[rows, cols] = True

    def close(self) -> None:
        self.labels.close()
        self.range.close()


def synthesize(
    scene: Scene | str | Path,
    out: Path | str,
    *,
    fmt: str | None = None,
    frames: int | None = None,
    rate_hz: float | None = None,
    seed: int = 0,
    raw_phase: bool = False,
    config: Config,
    progress: Callable[[Iterable[SynthFrame], int], Iterable[SynthFrame]] | None = None,
    artifacts: dict[str, Any] | None = None,
    mounting: str | None = None,
    speed_mps: float | None = None,
    kind: str = "depth",
) -> SynthResult:
    """Write the recording at ``out`` and its truth at ``truth_dir_for(out)``; both atomic.

    Args:
        scene: a Scene, a scene name from datasets/ or a scene file.
        out: recording path (format from the name as the writer layer, or ``fmt``).
        fmt: ros1, ros2, mcap or camcube.
        frames: frame count (default: the scene's).
        rate_hz: frame rate (default: the scene's).
        seed: seed of every random draw.
        raw_phase: write the four phase samples m0..m3 (camcube only).
        config: the resolved configuration (the scene, sensor and truth take their parameters from it).
        progress: wraps the frame iterator (a progress bar).
        artifacts: artifact levels over the scene's ``[artifacts]`` (ArtifactParams fields).
        mounting: a camera mounting of ``artifacts.MOUNTINGS`` instead of the scene's.
        speed_mps: robot speed instead of the scene's.
        kind: ``depth`` (depth + amplitude + intensity images) or ``cloud`` (an organized
            PointCloud2 with amplitude and intensity) in ROS formats.
    """
    if not isinstance(scene, Scene):
        scene = random_scene(seed, config) if str(scene) == RANDOM_SCENE else load_scene(scene, config)
    scene = vary_scene(scene, artifacts, mounting, speed_mps)
    if fmt is not None and fmt not in FORMATS:
        raise InputError(f"--format {fmt}: expected one of {', '.join(FORMATS)}")
    if kind not in KINDS:
        raise InputError(f"--kind {kind}: expected one of {', '.join(KINDS)}")
    camera_kind = kind
    kind = fmt or output_format_for(out)
    if raw_phase and kind != "camcube":
        raise InputError("--raw-phase: the four phase samples are written only with --format camcube")
    if camera_kind == "cloud" and kind == "camcube":
        raise InputError("--kind cloud: a raw capture holds images; use a ROS format")
    rate = float(rate_hz if rate_hz is not None else scene.rate_hz)
    count = int(frames if frames is not None else scene.default_frames(rate))
    synth = Synthesizer(scene, config, count, rate, seed)
    out_path = Path(str(out).rstrip("/")) if kind in ("ros2", "camcube") else Path(out)
    truth_final = truth_dir_for(out_path)
    truth_tmp = temporary_path(truth_final)
    discard_path(truth_tmp)
    truth_tmp.mkdir(parents=True)
    options: dict[str, Any] = {"format": kind, "frames": count, "rate": rate, "seed": seed}
    if raw_phase:
        options["raw_phase"] = "true"
    if camera_kind != "depth":
        options["kind"] = camera_kind
    if mounting is not None:
        options["mounting"] = mounting
    if speed_mps is not None:
        options["speed"] = speed_mps
    if artifacts:
        options["artifact"] = " --artifact ".join(f"{k}={v}" for k, v in sorted(artifacts.items()))
    sink: _TruthSink | None = None
    try:
        sink = _TruthSink(truth_tmp, synth)
        frames_iter: Iterable[SynthFrame] = synth.frames_iter()
        if progress is not None:
            frames_iter = progress(frames_iter, count)
        if kind == "camcube":
            topics = _write_capture(synth, out_path, raw_phase, frames_iter, sink)
        else:
            topics = _write_ros(
                synth,
                out_path,
                kind,
                _metadata(scene, config, options),
                frames_iter,
                sink=sink,
                cloud=camera_kind == "cloud",
            )
        sink.close()
        truth = _truth(synth, sink, out_path.name, kind)
        # evaluate compares it with the digest a run keeps of its input: the truth names its recording
        truth.extra["recording_digest"] = input_digest(out_path)
        truth.save(truth_tmp)
        if scene.text is not None:
            (truth_tmp / "scene.toml").write_text(scene.text, encoding="utf-8")
        commit_path(truth_tmp, truth_final)
    except BaseException:
        if sink is not None:
            sink.close()
        discard_path(truth_tmp)
        raise
    return SynthResult(out_path, truth_final, kind, scene.name, count, rate, seed, raw_phase, topics, camera_kind)


def vary_scene(
    scene: Scene,
    artifacts: dict[str, Any] | None = None,
    mounting: str | None = None,
    speed_mps: float | None = None,
) -> Scene:
    """The scene with artifact levels over its own, another camera mounting and another speed."""
    if artifacts:
        scene = dataclasses.replace(scene, artifacts=artifact_params(artifacts, "--artifact ", scene.artifacts))
    if mounting is not None:
        scene = dataclasses.replace(scene, tf_chain=apply_mounting(scene.tf_chain, mounting))
    if speed_mps is not None:
        if not speed_mps > 0:
            raise InputError(f"--speed {speed_mps}: expected a speed > 0 m/s")
        scene = dataclasses.replace(scene, speed_mps=float(speed_mps))
    return scene


def _truth(synth: Synthesizer, sink: _TruthSink, recording: str, kind: str) -> GroundTruth:
    obstacles, holes = footprint_grids(synth.geometry, sink.grid)
    cam = synth.camera
    camera = {
        "width": cam.width,
        "height": cam.height,
        "fx": cam.fx,
        "fy": cam.fy,
        "cx": cam.cx,
        "cy": cam.cy,
        "distortion": list(cam.distortion),
        "distortion_model": cam.distortion_model,
        "frame_id": synth.config.camera.frame_id,
    }
    return GroundTruth(
        scene=synth.scene.name,
        seed=synth.seed,
        stamps_ns=synth.stamps,
        camera=camera,
        static_transforms=synth.static_transforms(),
        poses=synth.poses,
        grid=sink.grid,
        max_step_m=synth.config.traversability.max_step_m,
        obstacles=obstacles,
        holes=holes,
        seen=sink.seen,
        extra={
            "rate_hz": synth.rate_hz,
            "recording": recording,
            "format": kind,
            "truth_range_m": synth.truth_range,
            "view_range_m": synth.view_range,
            "artifacts": synth.scene.artifacts.to_dict(),
            "speed_mps": synth.scene.speed_mps if synth.scene.driven else 0.0,
            "odometry_poses": [[round(float(v), 9) for v in p] for p in synth.odom],
        },
    )


def _write_capture(
    synth: Synthesizer, out: Path, raw_phase: bool, frames: Iterable[SynthFrame], sink: _TruthSink
) -> dict[str, int]:
    info = CaptureInfo(
        synth.camera.width,
        synth.camera.height,
        synth.params.modulation_frequency_hz,
        synth.params.integration_time_us,
        "phase" if raw_phase else "distance",
        synth.camera,
        frame_id=synth.config.camera.frame_id,
        extra={"synthetic_scene": synth.scene.name, "seed": synth.seed},
    )
    with CamCubeWriter(out, info) as writer:
        for frame in frames:
            m = frame.measurement
            if raw_phase:
                writer.write_phase(frame.stamp_ns, m.samples[0], m.samples[1], m.samples[2], m.samples[3])
            else:
                writer.write_distance(frame.stamp_ns, m.distance, m.amplitude, m.intensity)
            sink.record(frame)
    return {"frames": synth.frames}


def _write_ros(
    synth: Synthesizer,
    out: Path,
    kind: str,
    metadata: dict[str, str],
    frames: Iterable[SynthFrame],
    *,
    sink: _TruthSink,
    cloud: bool = False,
) -> dict[str, int]:
    cfg = synth.config
    cam_frame, odom_frame, base_frame = cfg.camera.frame_id, cfg.frames.odom_frame, cfg.frames.base_frame
    with RecordingWriter(out, kind, metadata) as writer:  # type: ignore[arg-type]
        msgs = writer.msgs
        tf_type = "tf2_msgs/msg/TFMessage"
        statics = [
            StampedTransform(synth.stamps[0], parent, child, m[:3, 3].copy(), _quat(m), static=True)
            for parent, child, m in synth.chain
        ]
        writer.write(TOPICS["tf_static"], tf_type, msgs.tf_message(statics), synth.stamps[0])
        info_msg = "sensor_msgs/msg/CameraInfo"
        rays = synth.rig.centre_rays.reshape(synth.camera.height, synth.camera.width, 3)
        for frame in frames:
            stamp = frame.stamp_ns
            x, y, yaw = (float(v) for v in frame.odom_pose)
            q = quaternion_from_yaw(yaw)
            tf = StampedTransform(stamp, odom_frame, base_frame, np.array([x, y, 0.0]), q)
            writer.write(TOPICS["tf"], tf_type, msgs.tf_message([tf]), stamp)
            linear = np.array([frame.twist[0], 0.0, 0.0])
            angular = np.array([0.0, 0.0, frame.twist[1]])
            odom = Odometry(stamp, odom_frame, base_frame, np.array([x, y, 0.0]), q, linear, angular)
            writer.write(TOPICS["odom"], "nav_msgs/msg/Odometry", msgs.odometry(odom), stamp)
            writer.write(TOPICS["scan"], "sensor_msgs/msg/LaserScan", msgs.laser_scan(frame.scan), stamp)
            writer.write(TOPICS["camera_info"], info_msg, msgs.camera_info(stamp, cam_frame, synth.camera), stamp)
            m = frame.measurement
            if cloud:
                xyz = m.distance[..., np.newaxis] * rays
                fields = {"x": xyz[..., 0], "y": xyz[..., 1], "z": xyz[..., 2]}
                fields.update(amplitude=m.amplitude, intensity=m.intensity)
                msg = msgs.pointcloud2(stamp, cam_frame, fields, synth.camera.height, synth.camera.width)
                writer.write(TOPICS["cloud"], "sensor_msgs/msg/PointCloud2", msg, stamp)
            else:
                for key, image in (
                    ("depth", frame.depth),
                    ("amplitude", m.amplitude),
                    ("intensity", m.intensity),
                ):
                    msg = msgs.image(stamp, cam_frame, image, "32FC1")
                    writer.write(TOPICS[key], "sensor_msgs/msg/Image", msg, stamp)
            sink.record(frame)
        return writer.counts


def _quat(m: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    from tofnav_cli.core.transforms import quaternion_from_matrix

    return quaternion_from_matrix(m)


def synthesize_courtyard(out: Path | str, *, config: Config, frames: int | None = None, seed: int = 0) -> Path:
    """Synthesize the ``courtyard`` scene to ``out`` (format by name) and return its truth directory."""
    return synthesize("courtyard", out, frames=frames, seed=seed, config=config).truth_dir
