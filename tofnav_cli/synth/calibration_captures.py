"""Synthetic calibration captures with their truth: checkerboard views, a board cut by the laser, a flat wall.

The geometry is a handful of analytic primitives (a textured rectangle, an infinite plane) intersected
with every sub-pixel ray of the camera; the CamCube model of :mod:`tofnav_cli.synth.sensor` turns the
true ranges and reflectances into what the camera reports. Three kinds:

- ``board``: a checkerboard (inner corners COLSxROWS, white margin) at well-spread poses, written as a
  folder of 16-bit amplitude PNGs, the true intrinsics and board poses in ``OUT.truth/truth.json``;
- ``board-laser``: a plain board at many poses cut by the scan plane of the front laser, seen by the
  ToF camera and the laser together, as a ROS recording (depth, amplitude, camera_info, scan,
  tf_static with the thesis chain); the true laser -> camera transform (perturbed from the thesis one)
  is in the truth only;
- ``wall``: a wall square to the optical axis at known distances 0.5 .. 7 m, as a CamCube capture with
  the true distance of every frame in the truth;
- ``wall-laser``: a vertical wall 0.5 .. 7 m ahead of the camera, turned a little at every stop, seen by
  the ToF camera (tilted down as on Teo) and the front laser together, as a ROS recording (depth,
  amplitude, camera_info, scan, tf_static with the thesis chain); the true wall plane of every frame
  is in the truth.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from tofnav_cli.config import CameraConfig, Config
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import LaserScan
from tofnav_cli.core.transforms import quaternion_from_matrix, rpy_from_matrix, static_chain
from tofnav_cli.errors import InputError
from tofnav_cli.io.calibration_files import thesis_extrinsics, thesis_intrinsics
from tofnav_cli.io.truth_layout import truth_dir_for
from tofnav_cli.synth.laser import LaserParams
from tofnav_cli.synth.sensor import SensorParams, fixed_pattern, measure, vignetting

Array = npt.NDArray[np.float64]
KINDS = ("board", "board-laser", "wall", "wall-laser")
POSE_DESIGNS = ("spread", "random")
START_NS = 1_700_000_000_000_000_000


def calibration_sensor(camera: CameraConfig) -> SensorParams:
    """The CamCube model with the offset B kept above the signal amplitude.

    Light is never negative, so every raw sample B + M c(x) is >= 0 and B >= M (1 + h3). With the
    model's default ``offset_per_amplitude`` below 1 the samples go negative and are clipped at 0,
    which adds a systematic distance error of about 9 cm that no real camera shows.
    """
    base = SensorParams.of(camera)
    return replace(base, offset_per_amplitude=max(base.offset_per_amplitude, 1.0 + 2.0 * base.third_harmonic))


def thesis_camera(config: Config) -> CameraModel:
    return thesis_intrinsics(config)


def thesis_laser_to_camera(config: Config) -> Array:
    """Matrix mapping camera points into the front laser frame, from the configured TF chain."""
    return thesis_extrinsics(config).matrix


@dataclass(frozen=True)
class Board:
    """A checkerboard named by its inner corners (OpenCV's patternSize), with a white margin."""

    cols: int = 8
    rows: int = 6
    square_m: float = 0.05
    margin_m: float = 0.025
    black_albedo: float = 0.05
    white_albedo: float = 0.6
    checkered: bool = True

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """x0, x1, y0, y1 of the whole board in its own frame (origin at the first inner corner)."""
        edge = self.square_m + self.margin_m
        return (
            -edge,
            self.cols * self.square_m + self.margin_m,
            -edge,
            self.rows * self.square_m + self.margin_m,
        )

    @property
    def centre(self) -> Array:
        x0, x1, y0, y1 = self.extent
        return np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0, 0.0])

    def object_points(self) -> npt.NDArray[np.float32]:
        """Inner corners in the board frame, row by row as OpenCV orders them."""
        gx, gy = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        pts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1) * self.square_m
        return pts.astype(np.float32)

    def albedo(self, bx: Array, by: Array) -> Array:
        """Albedo at board coordinates; 0 outside the board."""
        x0, x1, y0, y1 = self.extent
        inside = (bx >= x0) & (bx <= x1) & (by >= y0) & (by <= y1)
        out = np.where(inside, self.white_albedo, 0.0)
        if self.checkered:
            sq = self.square_m
            in_checker = (bx >= -sq) & (bx < self.cols * sq) & (by >= -sq) & (by < self.rows * sq)
            dark = ((np.floor(bx / sq) + np.floor(by / sq)) % 2 == 0) & in_checker
            out = np.where(dark & inside, self.black_albedo, out)
        return out


@functools.lru_cache(maxsize=4)
def subpixel_rays(camera: CameraModel, supersample: int) -> Array:
    """H x W x S x 3 unit rays through a supersample x supersample grid inside every pixel."""
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    ou, ov = np.meshgrid(offsets, offsets)
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
    uu = u[..., np.newaxis] + ou.ravel()
    vv = v[..., np.newaxis] + ov.ravel()
    x, y = camera.undistort_normalized((uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy)
    rays = np.stack([x, y, np.ones_like(x)], axis=-1)
    out: Array = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    out.flags.writeable = False
    return out


def intersect_plane(origin: Array, rays: Array, normal: Array, offset: float) -> Array:
    """Ray parameter s (range for unit rays) where n . (o + s d) = offset; inf where parallel or behind."""
    denom = rays @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (offset - float(origin @ normal)) / denom
    out: Array = np.where(np.isfinite(s) & (s > 0), s, np.inf)
    return out


def render_board(origin: Array, rays: Array, board: Board, board_pose: Array) -> tuple[Array, Array]:
    """Range and albedo * cos(incidence) of the rays on a board posed by ``board_pose`` (board -> frame)."""
    rot, t = board_pose[:3, :3], board_pose[:3, 3]
    normal = rot[:, 2]
    s = intersect_plane(origin, rays, normal, float(normal @ t))
    hit_pts = origin + rays * np.where(np.isfinite(s), s, 0.0)[..., np.newaxis]
    local = (hit_pts - t) @ rot
    albedo = np.where(np.isfinite(s), board.albedo(local[..., 0], local[..., 1]), 0.0)
    reflect = albedo * np.abs(rays @ normal)
    rng_out = np.where(albedo > 0, s, np.inf)
    return rng_out, reflect


def nearest(*layers: tuple[Array, Array]) -> tuple[Array, Array]:
    """Per ray, the closest of several (range, reflectance) layers."""
    ranges = np.stack([layer[0] for layer in layers])
    refl = np.stack([layer[1] for layer in layers])
    idx = np.argmin(ranges, axis=0)
    r = np.take_along_axis(ranges, idx[np.newaxis], 0)[0]
    a = np.take_along_axis(refl, idx[np.newaxis], 0)[0]
    return r, np.where(np.isfinite(r), a, 0.0)


def look_at_pose(rng: np.random.Generator, board: Board, camera: CameraModel, distance: tuple[float, float]) -> Array:
    """A random well-spread board pose (board -> camera) whose whole board projects inside the image."""
    x0, x1, y0, y1 = board.extent
    outline = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=np.float64)
    for _ in range(2000):
        tilt = rng.uniform(-50.0, 50.0, 2)
        roll = rng.uniform(-25.0, 25.0)
        rot = Rotation.from_euler("xyz", [tilt[0], tilt[1], roll], degrees=True).as_matrix()
        z = rng.uniform(*distance)
        u = rng.uniform(0.1, 0.9) * camera.width
        v = rng.uniform(0.1, 0.9) * camera.height
        x, y = camera.undistort_normalized(
            np.array([(u - camera.cx) / camera.fx]), np.array([(v - camera.cy) / camera.fy])
        )
        centre_cam = np.array([x[0], y[0], 1.0]) * z
        pose = np.eye(4)
        pose[:3, :3] = rot
        pose[:3, 3] = centre_cam - rot @ board.centre
        corners = outline @ rot.T + pose[:3, 3]
        if (corners[:, 2] < 0.2).any():
            continue
        pu, pv = camera.project(corners)
        if (pu.min() > 2) and (pv.min() > 2) and (pu.max() < camera.width - 3) and (pv.max() < camera.height - 3):
            return pose
    raise InputError("board: no pose keeps the whole board inside the image (board too large for the camera)")


def board_amplitude_views(
    board: Board,
    camera: CameraModel,
    poses: int,
    seed: int,
    *,
    sensor: SensorParams,
    supersample: int = 4,
    distance: tuple[float, float] = (0.5, 1.2),
    camera_seed: int = 0,
) -> Iterator[tuple[npt.NDArray[np.float32], Array]]:
    """ToF amplitude images of the board at ``poses`` random poses; yields (amplitude, board -> camera)."""
    rng = np.random.default_rng([seed, 11])
    rays = subpixel_rays(camera, supersample)
    vig = vignetting(camera.pixel_rays(), sensor)
    pattern = fixed_pattern(camera.height, camera.width, sensor, camera_seed)
    origin = np.zeros(3)
    background = (intersect_plane(origin, rays, np.array([0.0, 0.0, 1.0]), 3.0), 0.3 * rays[..., 2])
    for _ in range(poses):
        pose = look_at_pose(rng, board, camera, distance)
        r, refl = nearest(render_board(origin, rays, board, pose), background)
        meas = measure(r, refl, vig, sensor, rng, pattern)
        yield meas.amplitude, pose


def render_pinhole_board(
    board: Board,
    camera: CameraModel,
    pose: Array,
    rng: np.random.Generator,
    *,
    supersample: int = 3,
    noise: float = 2.0,
) -> npt.NDArray[np.uint8]:
    """An ordinary 8-bit camera image of the board (uniform light, Gaussian noise), antialiased."""
    rays = subpixel_rays(camera, supersample)
    _, refl = nearest(
        render_board(np.zeros(3), rays, board, pose),
        (np.full(rays.shape[:-1], 5.0), np.full(rays.shape[:-1], 0.35)),
    )
    level = 30.0 + 300.0 * refl.mean(axis=-1)
    image = level + rng.normal(0.0, noise, level.shape)
    out: npt.NDArray[np.uint8] = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    return out


def write_json(path: Path, obj: dict[str, Any]) -> None:
    from tofnav_cli.io.writer import AtomicFile

    with AtomicFile(path) as handle:
        json.dump(obj, handle, indent=2, sort_keys=True)
        handle.write("\n")


def transform_truth(parent: str, child: str, m: Array) -> dict[str, Any]:
    return {
        "parent": parent,
        "child": child,
        "translation": [float(v) for v in m[:3, 3]],
        "rpy": [float(v) for v in rpy_from_matrix(m)],
        "quaternion": [float(v) for v in quaternion_from_matrix(m)],
    }


def write_board_images(
    output: Path, config: Config, seed: int = 0, poses: int = 40, board: Board | None = None, camera_seed: int = 0
) -> Path:
    """Folder of 16-bit amplitude PNGs of a checkerboard (or, for OUT.mcap / OUT.bag, a recording with
    /camcube/amplitude and /camcube/camera_info), and its truth beside it."""
    import shutil

    import cv2

    from tofnav_cli.io.writer import commit_path, discard_path, temporary_path

    board = board or Board()
    camera = thesis_camera(config)
    views = board_amplitude_views(
        board, camera, poses, seed, sensor=calibration_sensor(config.camera), camera_seed=camera_seed
    )
    final = Path(str(output).rstrip("/"))
    if final.suffix in (".mcap", ".bag"):
        truth_poses = _write_board_recording(final, camera, views)
    else:
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = temporary_path(final)
        discard_path(tmp)
        tmp.mkdir()
        truth_poses = []
        try:
            for i, (amplitude, pose) in enumerate(views):
                image = np.clip(np.rint(amplitude), 0, 65535).astype(np.uint16)
                if not cv2.imwrite(str(tmp / f"view_{i:03d}.png"), image):
                    raise OSError(f"{tmp}: cannot write PNG")
                truth_poses.append({"view": f"view_{i:03d}.png", **transform_truth("camera", "board", pose)})
            commit_path(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    write_json(
        truth_dir_for(final) / "truth.json",
        {
            "kind": "board",
            "seed": seed,
            "camera": camera.to_dict(),
            "board": {
                "cols": board.cols,
                "rows": board.rows,
                "square_m": board.square_m,
                "margin_m": board.margin_m,
            },
            "board_poses": truth_poses,
        },
    )
    return final


def _write_board_recording(
    path: Path, camera: CameraModel, views: Iterator[tuple[npt.NDArray[np.float32], Array]]
) -> list[dict[str, Any]]:
    from tofnav_cli.io.writer import RecordingWriter, provenance

    truth_poses = []
    with RecordingWriter(path, metadata=provenance(None, None, capture="board")) as out:
        for i, (amplitude, pose) in enumerate(views):
            stamp = START_NS + (i + 1) * 500_000_000
            msg = out.msgs.image(stamp, "camera", amplitude, "32FC1")
            out.write("/camcube/amplitude", "sensor_msgs/msg/Image", msg, stamp)
            info = out.msgs.camera_info(stamp, "camera", camera)
            out.write("/camcube/camera_info", "sensor_msgs/msg/CameraInfo", info, stamp)
            truth_poses.append({"stamp_ns": stamp, **transform_truth("camera", "board", pose)})
    return truth_poses


def perturbed_extrinsic(base: Array, seed: int) -> Array:
    """The thesis laser -> camera transform moved by a few cm and a few degrees (the 'true' mounting)."""
    rng = np.random.default_rng([seed, 23])
    delta = np.eye(4)
    delta[:3, :3] = Rotation.from_euler("xyz", rng.uniform(-2.0, 2.0, 3), degrees=True).as_matrix()
    delta[:3, 3] = rng.uniform(-0.03, 0.03, 3)
    out: Array = base @ delta
    return out


def write_tof_frame(
    out: Any,
    stamp_ns: int,
    depth: npt.NDArray[Any],
    amplitude: npt.NDArray[Any],
    camera: CameraModel,
    frame_id: str = "camera",
) -> None:
    """One ToF frame of a calibration recording: z-depth and amplitude images (32FC1) and the camera_info."""
    msgs = out.msgs
    for topic, image in (("/camcube/depth", depth), ("/camcube/amplitude", amplitude)):
        out.write(topic, "sensor_msgs/msg/Image", msgs.image(stamp_ns, frame_id, image, "32FC1"), stamp_ns)
    info = msgs.camera_info(stamp_ns, frame_id, camera)
    out.write("/camcube/camera_info", "sensor_msgs/msg/CameraInfo", info, stamp_ns)


def noisy_scan(
    true_range: Array, laser: LaserParams, rng: np.random.Generator, stamp_ns: int, frame_id: str
) -> LaserScan:
    """A scan of the true ranges with the laser's noise; beams without a hit within range report +inf."""
    noisy = true_range + rng.normal(0.0, laser.noise_std_m, laser.count)
    ranges = np.where(np.isfinite(true_range) & (true_range <= laser.range_max_m), noisy, np.inf)
    return LaserScan(
        stamp_ns,
        frame_id,
        laser.angle_min,
        laser.angle_increment,
        laser.range_min_m,
        laser.range_max_m,
        ranges.astype(np.float32),
    )


BOARD_FACING = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
"""Board axes in the laser frame before turning: z (normal) away from the sensors (+x), x right (-y), y down (-z)."""


def board_pose(
    distance_m: float,
    bearing_deg: float,
    yaw_deg: float,
    pitch_deg: float,
    roll_deg: float,
    height_m: float,
    *,
    roll_in_plane: bool = False,
) -> Array:
    """Board -> laser pose of the board centre: ``distance_m`` ahead at ``bearing_deg``, turned (yaw, pitch, roll).

    By default the three turns are about the laser's fixed z, y, x axes in that order (the roll then
    tilts the board sideways too); with ``roll_in_plane`` the board is turned about its own normal
    first, then pitched and yawed, so that yaw and pitch are exactly the azimuth and tilt of its normal.
    """
    order = "ZYX" if roll_in_plane else "zyx"
    rot = Rotation.from_euler(order, [yaw_deg, pitch_deg, roll_deg], degrees=True).as_matrix() @ BOARD_FACING
    bearing = np.deg2rad(bearing_deg)
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = [distance_m * np.cos(bearing), distance_m * np.sin(bearing), height_m]
    return pose


def laser_board_poses(rng: np.random.Generator, count: int) -> list[Array]:
    """Random board -> laser poses: 1.0 .. 2.6 m ahead, bearing +-12, yaw +-40, pitch +-30, roll +-20 deg."""
    return [
        board_pose(
            rng.uniform(1.0, 2.6),
            rng.uniform(-12.0, 12.0),
            rng.uniform(-40.0, 40.0),
            rng.uniform(-30.0, 30.0),
            rng.uniform(-20.0, 20.0),
            rng.uniform(-0.4, -0.25),
        )
        for _ in range(count)
    ]


@dataclass(frozen=True)
class PoseDesign:
    """Ranges of a well-spread board pose design (degrees and metres, laser frame)."""

    distance_m: tuple[float, float] = (1.0, 2.6)
    bearing_deg: tuple[float, float] = (-15.0, 15.0)  # the camera sees +-20 deg
    yaw_deg: tuple[float, float] = (-40.0, 40.0)
    pitch_abs_deg: tuple[float, float] = (20.0, 30.0)
    roll_deg: tuple[float, float] = (-20.0, 20.0)
    height_m: tuple[float, float] = (-0.4, -0.25)


@dataclass(frozen=True)
class PoseSlot:
    """One pose of a design: a cell (index of ``count``) per stratified quantity, and the sign of the pitch."""

    count: int
    distance: int
    bearing: int
    yaw: int
    pitch: int
    roll: int
    pitch_sign: float


def spread_board_slots(rng: np.random.Generator, count: int) -> list[PoseSlot]:
    """A stratified design of ``count`` board poses (Latin hypercube over distance, bearing, yaw, pitch, roll).

    Every quantity takes each of ``count`` equal cells of its range once; yaw and pitch are the
    azimuth and tilt of the board's normal, roll turns the board in its plane. The pitch is never near
    level (20 .. 30 deg) and its sign alternates along the bearing, so both signs are on both sides:
    a rotation of the laser about its forward axis moves a point at lateral offset y by y * angle,
    which only a pitched board sees, and only against a spread of y; near-level boards drawn at
    random leave that rotation (and the laser's height and pitch) weakly determined.
    """
    if count < 1:
        raise InputError(f"board-laser: {count} poses requested, at least 1 needed")
    signs = np.where(np.arange(count) % 2 == 0, 1.0, -1.0) * rng.choice([-1.0, 1.0])
    cells = [rng.permutation(count) for _ in range(4)]
    distance, yaw, pitch, roll = (c.tolist() for c in cells)
    slots = [PoseSlot(count, distance[i], i, yaw[i], pitch[i], roll[i], float(signs[i])) for i in range(count)]
    order = rng.permutation(count)
    return [slots[i] for i in order]


def slot_pose(slot: PoseSlot, rng: np.random.Generator, design: PoseDesign | None = None) -> Array:
    """A board -> laser pose drawn uniformly inside the cells of ``slot`` (drawn again when rejected)."""
    d = design or PoseDesign()

    def cell(span: tuple[float, float], index: int) -> float:
        return span[0] + (span[1] - span[0]) * (index + rng.uniform()) / slot.count

    return board_pose(
        cell(d.distance_m, slot.distance),
        cell(d.bearing_deg, slot.bearing),
        cell(d.yaw_deg, slot.yaw),
        slot.pitch_sign * cell(d.pitch_abs_deg, slot.pitch),
        cell(d.roll_deg, slot.roll),
        rng.uniform(*d.height_m),
        roll_in_plane=True,
    )


def write_board_laser_recording(
    output: Path,
    config: Config,
    seed: int = 0,
    poses: int = 30,
    fmt: str | None = None,
    camera_seed: int = 0,
    laser_noise_m: float | None = None,
    design: str = "spread",
) -> Path:
    """A recording of a plain board cut by the laser plane at many poses, and its truth beside it.

    ``laser_noise_m``: the laser's range noise (std), default the synthetic laser's. ``design``:
    ``spread`` (stratified, :func:`spread_board_slots`; a rejected pose is drawn again in its cells)
    or ``random`` (independent uniform poses, :func:`laser_board_poses`).
    """
    if design not in POSE_DESIGNS:
        raise InputError(f"board-laser: pose design {design!r}, expected one of {', '.join(POSE_DESIGNS)}")
    from tofnav_cli.io.writer import RecordingWriter, provenance

    camera = thesis_camera(config)
    laser = LaserParams() if laser_noise_m is None else LaserParams(noise_std_m=laser_noise_m)
    sensor = calibration_sensor(config.camera)
    thesis = thesis_laser_to_camera(config)
    true_lc = perturbed_extrinsic(thesis, seed)
    size = (1.0, 1.2)
    half = np.array([size[0] / 2.0, size[1] / 2.0, 0.0])
    rng = np.random.default_rng([seed, 31])
    rays_cam = subpixel_rays(camera, 3)
    rays_l = rays_cam @ true_lc[:3, :3].T
    origin_l = true_lc[:3, 3]
    vig = vignetting(camera.pixel_rays(), sensor)
    pattern = fixed_pattern(camera.height, camera.width, sensor, camera_seed)
    centre_rays = camera.pixel_rays()
    beam_dirs = np.stack([np.cos(laser.angles()), np.sin(laser.angles()), np.zeros(laser.count)], axis=1)
    wall_normal, wall_offset = np.array([1.0, 0.0, 0.0]), 6.0
    chain = static_chain(config.frames.tf_chain, 0)
    truth_poses = []
    accepted = 0
    slots = spread_board_slots(rng, poses) if design == "spread" else []
    tries = 0
    with RecordingWriter(output, fmt=fmt, metadata=provenance(None, None, capture="board-laser")) as out:  # type: ignore[arg-type]
        msgs = out.msgs
        out.write("/tf_static", "tf2_msgs/msg/TFMessage", msgs.tf_message(chain), START_NS)
        while accepted < poses:
            tries += 1
            if tries > 200 * poses:
                raise InputError(f"board-laser: no acceptable board pose after {tries - 1} tries")
            pose = slot_pose(slots[accepted], rng) if slots else laser_board_poses(rng, 1)[0]
            centre_shift = pose[:3, :3] @ half
            board_pose = pose.copy()
            board_pose[:3, 3] = pose[:3, 3] - centre_shift  # board origin at its top-left corner
            tof = _render_rect(origin_l, rays_l, board_pose, rect_size=size, albedo=0.7)
            wall = (
                intersect_plane(origin_l, rays_l, wall_normal, wall_offset),
                0.4 * np.abs(rays_l @ wall_normal),
            )
            r, refl = nearest(tof, wall)
            on_board = np.isfinite(tof[0]).all(axis=-1)
            laser_hits = _render_rect(np.zeros(3), beam_dirs, board_pose, rect_size=size, albedo=0.7)[0]
            if on_board.sum() < 800 or np.isfinite(laser_hits).sum() < 40:
                continue
            meas = measure(r, refl, vig, sensor, rng, pattern)
            stamp = START_NS + (accepted + 1) * 500_000_000
            depth = (meas.distance * centre_rays[..., 2]).astype(np.float32)
            write_tof_frame(out, stamp, depth, meas.amplitude, camera, config.camera.frame_id)
            wall_l = intersect_plane(np.zeros(3), beam_dirs, wall_normal, wall_offset)
            true_range = np.minimum(laser_hits, wall_l)
            scan = noisy_scan(true_range, laser, rng, stamp, config.frames.laser_frame)
            out.write("/scan", "sensor_msgs/msg/LaserScan", msgs.laser_scan(scan), stamp)
            normal_l = board_pose[:3, 2]
            truth_poses.append(
                {
                    "stamp_ns": stamp,
                    "board_to_laser": transform_truth(config.frames.laser_frame, "board", board_pose),
                    "plane_laser": {
                        "normal": [float(v) for v in normal_l],
                        "offset": float(normal_l @ board_pose[:3, 3]),
                    },
                    "laser_points_on_board": int(np.isfinite(laser_hits).sum()),
                    "board_centre_laser": [float(v) for v in pose[:3, 3]],
                }
            )
            accepted += 1
    write_json(
        truth_dir_for(Path(output)) / "truth.json",
        {
            "kind": "board-laser",
            "seed": seed,
            "camera_seed": camera_seed,
            "camera": camera.to_dict(),
            "board": {"width_m": size[0], "height_m": size[1], "albedo": 0.7},
            "extrinsic_true": transform_truth(config.frames.laser_frame, config.camera.frame_id, true_lc),
            "extrinsic_recorded": transform_truth(config.frames.laser_frame, config.camera.frame_id, thesis),
            "laser": {"noise_m": laser.noise_std_m, "beams": laser.count},
            "pose_design": design,
            "board_poses": truth_poses,
            "note": "/tf_static holds the thesis chain; extrinsic_true is the true front_laser -> camera",
        },
    )
    return Path(output)


def _render_rect(
    origin: Array, rays: Array, pose: Array, rect_size: tuple[float, float], albedo: float
) -> tuple[Array, Array]:
    """A uniform rectangle [0, w] x [0, h] in its own frame (pose: rectangle -> frame)."""
    rot, t = pose[:3, :3], pose[:3, 3]
    normal = rot[:, 2]
    s = intersect_plane(origin, rays, normal, float(normal @ t))
    pts = origin + rays * np.where(np.isfinite(s), s, 0.0)[..., np.newaxis]
    local = (pts - t) @ rot
    inside = np.isfinite(s) & (local[..., 0] >= 0) & (local[..., 0] <= rect_size[0])
    inside &= (local[..., 1] >= 0) & (local[..., 1] <= rect_size[1])
    return np.where(inside, s, np.inf), np.where(inside, albedo * np.abs(rays @ normal), 0.0)


def wall_distances(start: float = 0.5, stop: float = 7.0, step: float = 0.1) -> Array:
    out: Array = np.round(np.arange(start, stop + step / 2, step), 6)
    return out


def write_wall_capture(
    output: Path,
    config: Config,
    seed: int = 0,
    *,
    frames_per_distance: int = 2,
    step_m: float = 0.1,
    noise_free: bool = False,
    camera_seed: int = 0,
    albedos: tuple[float, ...] = (0.2, 0.07),
) -> Path:
    """A CamCube capture of a wall square to the optical axis at 0.5 .. 7 m, and its truth beside it.

    The wall is captured in two albedos at every distance, so that an amplitude-dependent error can be
    told apart from a distance-dependent one.
    """
    from tofnav_cli.io.camcube import CamCubeWriter, CaptureInfo

    camera = thesis_camera(config)
    sensor = calibration_sensor(config.camera)
    if noise_free:
        sensor = replace(sensor, shot_gain=0.0, read_noise=0.0)
    rng = np.random.default_rng([seed, 41])
    rays = camera.pixel_rays()
    vig = vignetting(rays, sensor)
    pattern = fixed_pattern(camera.height, camera.width, sensor, camera_seed)
    distances = wall_distances(step=step_m)
    info = CaptureInfo(
        camera.width,
        camera.height,
        sensor.modulation_frequency_hz,
        sensor.integration_time_us,
        "distance",
        camera,
        extra={"scene": "calibration wall"},
    )
    per_frame: list[float] = []
    stamps: list[int] = []
    with CamCubeWriter(output, info) as out:
        for dist in distances:
            ranges = dist / rays[..., 2]
            for albedo, _ in ((a, i) for a in albedos for i in range(frames_per_distance)):
                refl = albedo * rays[..., 2]
                meas = measure(ranges, refl, vig, sensor, rng, pattern)
                stamp = START_NS + len(stamps) * 100_000_000
                out.write_distance(stamp, meas.distance, meas.amplitude, meas.intensity)
                per_frame.append(float(dist))
                stamps.append(stamp)
    write_json(
        truth_dir_for(Path(output)) / "truth.json",
        {
            "kind": "wall",
            "seed": seed,
            "camera_seed": camera_seed,
            "camera": camera.to_dict(),
            "wall": {"albedos": list(albedos), "normal_camera": [0.0, 0.0, 1.0], "noise_free": noise_free},
            "wall_distance_m": per_frame,
            "stamps_ns": stamps,
            "wiggling_amplitude_m": sensor.wiggling_amplitude_m,
            "fixed_pattern_std_m": sensor.fixed_pattern_std_m,
            "fixed_pattern_tilt_m": sensor.fixed_pattern_tilt_m,
        },
    )
    return Path(output)


def wall_plane_in_camera(normal_laser: Array, offset_laser: float, laser_from_camera: Array) -> tuple[Array, float]:
    """A plane n . p = c of the laser frame as the same plane in the camera frame."""
    rot, t = laser_from_camera[:3, :3], laser_from_camera[:3, 3]
    return rot.T @ normal_laser, float(offset_laser - normal_laser @ t)


def write_wall_laser_recording(
    output: Path,
    config: Config,
    seed: int = 0,
    *,
    frames_per_distance: int = 2,
    step_m: float = 0.1,
    noise_free: bool = False,
    camera_seed: int = 0,
    albedos: tuple[float, ...] = (0.2, 0.07),
    max_turn_deg: float = 12.0,
    fmt: str | None = None,
) -> Path:
    """A recording of a vertical wall at 0.5 .. 7 m from the camera, seen by the ToF camera and the laser.

    At every stop the wall stands at a distance (camera origin to wall plane) from ``wall_distances``,
    turned by up to ``max_turn_deg`` about the vertical; the camera looks down at it with the thesis
    mounting, so its rays meet the wall at 10 .. 50 degrees. Every stop is captured in every albedo.
    """
    from tofnav_cli.io.writer import RecordingWriter, provenance

    camera = thesis_camera(config)
    laser = LaserParams()
    sensor = calibration_sensor(config.camera)
    if noise_free:
        sensor = replace(sensor, shot_gain=0.0, read_noise=0.0)
    laser_from_camera = thesis_laser_to_camera(config)
    rng = np.random.default_rng([seed, 43])
    rays = camera.pixel_rays()
    vig = vignetting(rays, sensor)
    pattern = fixed_pattern(camera.height, camera.width, sensor, camera_seed)
    beam_dirs = np.stack([np.cos(laser.angles()), np.sin(laser.angles()), np.zeros(laser.count)], axis=1)
    chain = static_chain(config.frames.tf_chain, 0)
    truth_frames: list[dict[str, Any]] = []
    with RecordingWriter(output, fmt=fmt, metadata=provenance(None, None, capture="wall-laser")) as out:  # type: ignore[arg-type]
        msgs = out.msgs
        out.write("/tf_static", "tf2_msgs/msg/TFMessage", msgs.tf_message(chain), START_NS)
        for stop, dist in enumerate(wall_distances(step=step_m)):
            turn = np.deg2rad(rng.uniform(-max_turn_deg, max_turn_deg))
            normal_l = np.array([np.cos(turn), np.sin(turn), 0.0])
            offset_l = float(normal_l @ laser_from_camera[:3, 3] + dist)
            normal_c, offset_c = wall_plane_in_camera(normal_l, offset_l, laser_from_camera)
            ranges = intersect_plane(np.zeros(3), rays, normal_c, offset_c)
            cos_inc = np.abs(rays @ normal_c)
            wall_l = intersect_plane(np.zeros(3), beam_dirs, normal_l, offset_l)
            for albedo in albedos:
                for _ in range(frames_per_distance):
                    meas = measure(ranges, albedo * cos_inc, vig, sensor, rng, pattern)
                    stamp = START_NS + (len(truth_frames) + 1) * 100_000_000
                    depth = (meas.distance * rays[..., 2]).astype(np.float32)
                    write_tof_frame(out, stamp, depth, meas.amplitude, camera)
                    scan = noisy_scan(wall_l, laser, rng, stamp, config.frames.laser_frame)
                    out.write("/scan", "sensor_msgs/msg/LaserScan", msgs.laser_scan(scan), stamp)
                    truth_frames.append(
                        {
                            "stamp_ns": stamp,
                            "stop": stop,
                            "albedo": albedo,
                            "wall_distance_m": float(dist),
                            "turn_rad": float(turn),
                            "plane_camera": {"normal": [float(v) for v in normal_c], "offset": offset_c},
                            "plane_laser": {"normal": [float(v) for v in normal_l], "offset": offset_l},
                        }
                    )
    write_json(
        truth_dir_for(Path(output)) / "truth.json",
        {
            "kind": "wall-laser",
            "seed": seed,
            "camera_seed": camera_seed,
            "camera": camera.to_dict(),
            "extrinsic_true": transform_truth(config.frames.laser_frame, config.camera.frame_id, laser_from_camera),
            "wall": {"albedos": list(albedos), "noise_free": noise_free, "max_turn_deg": max_turn_deg},
            "laser": {"noise_m": laser.noise_std_m, "beams": laser.count},
            "frames": truth_frames,
            "wiggling_amplitude_m": sensor.wiggling_amplitude_m,
            "fixed_pattern_std_m": sensor.fixed_pattern_std_m,
            "fixed_pattern_tilt_m": sensor.fixed_pattern_tilt_m,
            "note": "/tf_static holds the thesis chain, which is the true mounting here",
        },
    )
    return Path(output)
