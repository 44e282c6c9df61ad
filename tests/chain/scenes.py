"""Hand-made organized frames: analytic ground, boxes and pits seen from the thesis mounting."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from tofnav_cli.config import Config
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import StampedTransform, ToFFrame
from tofnav_cli.core.transforms import TransformBuffer, apply, invert, matrix_from_rpy, quaternion_from_yaw
from tofnav_cli.io.labels import Label
from tofnav_cli.synth.sensor import SensorParams, fixed_pattern, measure, vignetting


@dataclass
class Box:
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


@dataclass
class Pit:
    lo: tuple[float, float]
    hi: tuple[float, float]
    depth: float


@dataclass
class Scene:
    boxes: list[Box] = field(default_factory=list)
    pits: list[Pit] = field(default_factory=list)


def thesis_camera(scale: float = 1.0) -> CameraModel:
    c = Config().intrinsics
    cam = CameraModel(204, 204, c.fx, c.fy, c.cx, c.cy, tuple(c.distortion))
    return cam if scale == 1.0 else cam.scaled(scale)


def base_from_camera(config: Config | None = None) -> npt.NDArray[np.float64]:
    m = np.eye(4)
    for t in (config or Config()).frames.tf_chain:
        m = m @ matrix_from_rpy(t.translation, t.rpy)
    return m


def _ray_box(o: npt.NDArray[np.float64], d: npt.NDArray[np.float64], box: Box) -> npt.NDArray[np.float64]:
    lo, hi = np.asarray(box.lo), np.asarray(box.hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)


def cast(
    scene: Scene, world_from_camera: npt.NDArray[np.float64], camera: CameraModel
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8], npt.NDArray[np.float64]]:
    """Radial range, label and world hit point of every pixel (world z = 0 is the ground)."""
    rays = camera.pixel_rays()
    d = rays @ world_from_camera[:3, :3].T
    o = world_from_camera[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(d[..., 2] < 0, -o[2] / d[..., 2], np.inf)
    t = t_ground.copy()
    label = np.where(np.isfinite(t), Label.GROUND, Label.NONE).astype(np.uint8)
    hit = o + d * np.where(np.isfinite(t), t, 0.0)[..., None]
    for pit in scene.pits:
        inside = (
            (hit[..., 0] >= pit.lo[0])
            & (hit[..., 0] <= pit.hi[0])
            & (hit[..., 1] >= pit.lo[1])
            & (hit[..., 1] <= pit.hi[1])
            & np.isfinite(t)
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            t_floor = (-pit.depth - o[2]) / d[..., 2]
            tx = np.maximum((pit.lo[0] - o[0]) / d[..., 0], (pit.hi[0] - o[0]) / d[..., 0])
            ty = np.maximum((pit.lo[1] - o[1]) / d[..., 1], (pit.hi[1] - o[1]) / d[..., 1])
        t_in = np.minimum(t_floor, np.minimum(tx, ty))
        t = np.where(inside, t_in, t)
        label[inside] = Label.HOLE
    for box in scene.boxes:
        tb = _ray_box(o, d, box)
        closer = tb < t
        t = np.where(closer, tb, t)
        label[closer] = Label.OBSTACLE
    hit = o + d * np.where(np.isfinite(t), t, np.nan)[..., None]
    return t, label, hit


def make_frame(
    scene: Scene,
    world_from_base: npt.NDArray[np.float64],
    stamp_ns: int = 0,
    index: int = 0,
    noise_seed: int | None = None,
    camera: CameraModel | None = None,
    max_range: float = 7.0,
) -> tuple[ToFFrame, npt.NDArray[np.uint8], npt.NDArray[np.float64]]:
    """A ToFFrame (radial ranges -> points; amplitude from the CamCube model) plus labels and hits."""
    cam = camera or thesis_camera()
    world_from_camera = world_from_base @ base_from_camera()
    t, label, hit = cast(scene, world_from_camera, cam)
    t = np.where(t <= max_range, t, np.nan)
    label[~np.isfinite(t)] = Label.NONE
    params = sensor_params()
    rng = np.random.default_rng(noise_seed if noise_seed is not None else 0)
    meas = measure(t, np.where(np.isfinite(t), 0.6, 0.0), vignetting(cam.pixel_rays(), params), params, rng)
    # measure()'s demodulated distance carries a cyclic error of about 0.1 m whatever the wiggling
    # parameter; the frames use its amplitude and its noise model around the true range instead
    std = params.expected_depth_std(meas.amplitude, meas.intensity)
    noisy = t + rng.normal(0.0, 1.0, t.shape) * std + fixed_pattern(t.shape[0], t.shape[1], params, 1)
    noisy = np.where(np.isfinite(meas.distance), noisy, np.nan)
    distance = noisy.astype(np.float32) if noise_seed is not None else t.astype(np.float32)
    amplitude = meas.amplitude if noise_seed is not None else np.where(np.isfinite(t), 1000.0, 0.0).astype(np.float32)
    pts = cam.radial_to_points(distance)
    frame = ToFFrame.from_points(stamp_ns, "camera", pts, amplitude, meas.intensity, camera=cam)
    frame.index = index
    return frame, label, hit


def sensor_params() -> SensorParams:
    """The CamCube model's noise parameters."""
    return SensorParams.of(Config().camera)


def pose(x: float, y: float, yaw: float) -> npt.NDArray[np.float64]:
    return matrix_from_rpy([x, y, 0.0], [0.0, 0.0, yaw])


def transforms(poses: list[tuple[int, npt.NDArray[np.float64]]], config: Config | None = None) -> TransformBuffer:
    """odom -> base_footprint at each stamp plus the static Teo chain."""
    tf = TransformBuffer()
    for t in (config or Config()).frames.tf_chain:
        tf.add_static_matrix(t.parent, t.child, matrix_from_rpy(t.translation, t.rpy))
    for stamp, m in poses:
        yaw = float(np.arctan2(m[1, 0], m[0, 0]))
        tf.add(StampedTransform(stamp, "odom", "base_footprint", m[:3, 3].copy(), quaternion_from_yaw(yaw)))
    return tf


def truth_cells(
    scene: Scene,
    frames_hits: list[tuple[npt.NDArray[np.uint8], npt.NDArray[np.float64]]],
    res: float,
    origin: tuple[float, float],
    shape: tuple[int, int],
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """(obstacles, holes, seen) grids like the synthetic truth: object footprints, pit areas, hit cells."""
    rows, cols = shape
    yc = origin[1] + (np.arange(rows) + 0.5) * res
    xc = origin[0] + (np.arange(cols) + 0.5) * res
    gx, gy = np.meshgrid(xc, yc)
    obstacles = np.zeros(shape, bool)
    for b in scene.boxes:
        obstacles |= (gx >= b.lo[0]) & (gx <= b.hi[0]) & (gy >= b.lo[1]) & (gy <= b.hi[1])
    holes = np.zeros(shape, bool)
    for p in scene.pits:
        holes |= (gx >= p.lo[0]) & (gx <= p.hi[0]) & (gy >= p.lo[1]) & (gy <= p.hi[1])
    seen = np.zeros(shape, bool)
    for _, hit in frames_hits:
        h = hit.reshape(-1, 3)
        ok = np.isfinite(h).all(axis=1) & (h[:, 2] > -10)
        c = np.floor((h[ok, 0] - origin[0]) / res).astype(int)
        r = np.floor((h[ok, 1] - origin[1]) / res).astype(int)
        inside = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
        seen[r[inside], c[inside]] = True
    return obstacles, holes, seen


__all__ = [
    "Box",
    "Pit",
    "Scene",
    "apply",
    "cast",
    "invert",
    "make_frame",
    "pose",
    "thesis_camera",
    "transforms",
    "truth_cells",
]


def drive(
    scene: Scene, frames: int, step_m: float
) -> tuple[list[ToFFrame], TransformBuffer, list[tuple[npt.NDArray[np.uint8], npt.NDArray[np.float64]]]]:
    """Noisy frames of a straight drive along x (``step_m`` per frame at 10 Hz), its transforms, labels and hits."""
    out, poses, hits = [], [], []
    for i in range(frames):
        p = pose(step_m * i, 0.0, 0.0)
        f, labels, hit = make_frame(scene, p, stamp_ns=i * 100_000_000, index=i, noise_seed=i)
        out.append(f)
        poses.append((f.stamp_ns, p))
        hits.append((labels, hit))
    return out, transforms(poses), hits
