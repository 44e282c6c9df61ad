"""Systematic depth error of a ToF camera from a flat wall at known distances (thesis 3.1.2, 4.1).

The error of a measured radial distance d at a pixel p with amplitude A is modelled as

    e(d, A, p) = c0 + c1 d + sum_k (a_k cos(2 pi k d / L) + b_k sin(2 pi k d / L)) + cA ln(A / A_ref) + o[p]

with L the unambiguous range: k = 4 is the wiggling of period L/4 left by the third harmonic of the
correlation, k = 2 and k = 8 its neighbours; o[p] is the per-pixel offset (fixed pattern, including
the rotation of the image plane); the amplitude term models the amplitude error. The correction is
d - e. The fit alternates a weighted least-squares fit of the global terms with per-pixel means of
what is left, weighted by amplitude ** 1.5 (noise falls as 1 / amplitude, and the mean of noisy far pixels is
biased, but far distances must still count).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.config import Config
from tofnav_cli.core.arrays import FloatArray
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.depth_correction import (
    AMPLITUDE_REF,
    HARMONICS,
    DepthCorrection,
    apply_depth_correction,
    harmonic_terms,
)
from tofnav_cli.core.frames import LaserScan, ToFFrame
from tofnav_cli.core.tof import unambiguous_range_m
from tofnav_cli.errors import InputError

Array = npt.NDArray[np.float64]
OUTLIER_M = 0.5
MIN_DISTANCES = 8


@dataclass
class WallData:
    """Per true distance and amplitude level (albedo): per-pixel mean distance and amplitude, frames."""

    true_distance_m: Array  # G (a distance appears once per albedo of the wall)
    true_range: Array  # G x H x W
    distance: Array  # G x H x W
    amplitude: Array  # G x H x W
    count: Array  # G x H x W


def accumulate_wall(
    frames: Iterable[tuple[FloatArray, FloatArray, float]],
    camera: CameraModel,
    unambiguous_range_m: float,
) -> WallData:
    """(distance, amplitude, true wall distance along the optical axis) per frame -> per-distance means.

    Noisy far pixels whose phase wrapped are put back next to the known true range before averaging.
    """
    rays_z = camera.pixel_rays()[..., 2]
    sums: dict[tuple[float, int], list[Array]] = {}
    for distance, amplitude, wall in frames:
        d = np.asarray(distance, np.float64)
        if d.shape != rays_z.shape:
            raise InputError(
                f"depth frame is {d.shape[1]}x{d.shape[0]}, the camera model {camera.width}x{camera.height}"
            )
        true_range = float(wall) / rays_z
        d = d + unambiguous_range_m * np.round((true_range - d) / unambiguous_range_m)
        ok = np.isfinite(d) & (d > 0)
        amp_level = np.nanmedian(np.where(ok, np.asarray(amplitude, np.float64), np.nan)) if ok.any() else 1.0
        key = (round(float(wall), 6), round(2.0 * float(np.log(max(amp_level, 1.0)))))
        acc = sums.setdefault(key, [np.zeros(d.shape) for _ in range(3)])
        acc[0] += np.where(ok, d, 0.0)
        acc[1] += np.where(ok, np.asarray(amplitude, np.float64), 0.0)
        acc[2] += ok
    walls = {k[0] for k in sums}
    if len(walls) < MIN_DISTANCES:
        raise InputError(f"depth calibration needs the wall at {MIN_DISTANCES} or more distances, got {len(walls)}")
    keys = sorted(sums)
    count = np.stack([sums[k][2] for k in keys])
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = np.stack([sums[k][0] for k in keys]) / count
        amp = np.stack([sums[k][1] for k in keys]) / count
    true_d = np.array([k[0] for k in keys])
    return WallData(true_d, true_d[:, None, None] / rays_z[None], dist, amp, count)


def _design(d: Array, amp: Array, L: float) -> Array:
    cols = [np.ones_like(d), d]
    for cos_k, sin_k in harmonic_terms(d, L, list(HARMONICS)):
        cols += [cos_k, sin_k]
    cols.append(np.log(np.maximum(amp, 1.0) / AMPLITUDE_REF))
    return np.stack(cols, axis=1)


def fit_depth_correction(
    data: WallData,
    unambiguous_range_m: float,
    iterations: int = 6,
    amplitude_term: bool = True,
    weight_power: float = 1.5,
    min_amplitude: float = 0.0,
    predicted_regressor: bool = True,
) -> DepthCorrection:
    """Fit the global terms and the per-pixel offsets to the wall data.

    Pixel means of amplitude below ``min_amplitude`` are left out. With ``predicted_regressor`` the
    terms are evaluated at the predicted noise-free measurement (true range + current model) instead of
    the measured mean: the measured distance carries the same noise as the error it is regressed
    against, which tilts the fit (errors in variables) when noisy far pixels are many.
    """
    ok = (data.count > 0) & np.isfinite(data.distance)
    if min_amplitude > 0:
        ok &= np.nan_to_num(data.amplitude, nan=0.0) >= min_amplitude
    err = data.distance - data.true_range
    ok &= np.abs(err - np.nanmedian(np.where(ok, err, np.nan))) < OUTLIER_M
    weight = np.where(ok, data.count * np.clip(data.amplitude, 0.0, None) ** weight_power, 0.0)
    shape = err.shape[1:]
    offset = np.zeros(shape)
    step = max(1, int(np.sqrt(shape[0] * shape[1] / 4000)))
    sub = (slice(None), slice(None, None, step), slice(None, None, step))
    coef = np.zeros(3 + 2 * len(HARMONICS))
    regressor = np.where(ok, data.true_range if predicted_regressor else data.distance, 0.0)
    for _ in range(iterations):
        sel = ok[sub]
        d_s, a_s = regressor[sub][sel], data.amplitude[sub][sel]
        y = (err - offset[None])[sub][sel]
        w = np.sqrt(weight[sub][sel] / weight[sub][sel].max())
        design = _design(d_s, a_s, unambiguous_range_m)
        if not amplitude_term:
            design[:, -1] = 0.0
        coef = np.linalg.lstsq(design * w[:, None], y * w, rcond=None)[0]
        current = _from_coef(coef, unambiguous_range_m, None)
        model = current.global_error(regressor, np.where(ok, data.amplitude, 1.0))
        rest = np.where(ok, err - model, 0.0)
        total = weight.sum(axis=0)
        offset = np.where(total > 0, (rest * weight).sum(axis=0) / np.maximum(total, 1e-300), 0.0)
        offset -= np.average(offset, weights=np.maximum(total, 1e-300))
        if predicted_regressor:
            regressor = np.where(ok, data.true_range + model + offset[None], 0.0)
        ok &= np.abs(err - model - offset[None]) < OUTLIER_M
    corr = _from_coef(coef, unambiguous_range_m, offset.astype(np.float32))
    corr.valid_range_m = (float(data.true_distance_m.min()), float(data.true_distance_m.max()))
    corr.fit = {"distances": len(set(data.true_distance_m.tolist())), **evaluate_correction(data, corr)}
    return corr


def _from_coef(coef: Array, unambiguous_range_m: float, offset: npt.NDArray[np.float32] | None) -> DepthCorrection:
    nh = len(HARMONICS)
    return DepthCorrection(
        unambiguous_range_m=float(unambiguous_range_m),
        constant_m=float(coef[0]),
        slope=float(coef[1]),
        cos_m=[float(coef[2 + 2 * i]) for i in range(nh)],
        sin_m=[float(coef[3 + 2 * i]) for i in range(nh)],
        amplitude_term_m=float(coef[2 + 2 * nh]),
        pixel_offset_m=offset,
    )


def evaluate_correction(data: WallData, correction: DepthCorrection) -> dict[str, Any]:
    """Error before and after: RMS over pixels and distances of the frame-mean error (systematic error when
    the capture is noise-free), and RMS over distances of the image-median error (noise averaged out)."""
    ok = (data.count > 0) & np.isfinite(data.distance)
    before = data.distance - data.true_range
    after = apply_depth_correction(data.distance, data.amplitude, correction).astype(np.float64) - data.true_range
    ok &= np.abs(before) < OUTLIER_M + 0.2

    def rms(values: Array) -> float:
        return float(np.sqrt(np.mean(values[ok] ** 2)))

    per_distance_before = [float(np.nanmedian(np.where(ok[i], before[i], np.nan))) for i in range(len(ok))]
    per_distance_after = [float(np.nanmedian(np.where(ok[i], after[i], np.nan))) for i in range(len(ok))]
    means_before = np.array(per_distance_before)
    means_after = np.array(per_distance_after)
    return {
        "rms_of_means_before_m": float(np.sqrt(np.nanmean(means_before**2))),
        "rms_of_means_after_m": float(np.sqrt(np.nanmean(means_after**2))),
        "rms_before_m": rms(before),
        "rms_after_m": rms(after),
        "mean_error_before_m": per_distance_before,
        "mean_error_after_m": per_distance_after,
        "true_distance_m": [float(v) for v in data.true_distance_m],
        "wall_levels": len(data.true_distance_m),
    }


@dataclass(frozen=True)
class ErrorFigure:
    """One before / after figure of a depth correction, with what it measures."""

    data: str  # "fit" or "check"
    label: str
    before_m: float
    after_m: float


def error_figures(fit: dict[str, Any], check: dict[str, Any] | None = None) -> list[ErrorFigure]:
    """The before / after figures that the command line and the report both give, under the same words.

    The image-median error per distance averages the noise out and is the systematic error the
    correction removes; the per-pixel RMS of the frame means keeps the noise of the few frames averaged
    per pixel (dim far pixels: several cm) and hardly changes, except on a noise-free capture.
    """
    median = "image-median error per distance, RMS over distances (systematic error)"
    pixel = "per-pixel error of the frame means, RMS (noise of the frames included)"
    out = [
        ErrorFigure("fit", median, fit["rms_of_means_before_m"], fit["rms_of_means_after_m"]),
        ErrorFigure("fit", pixel, fit["rms_before_m"], fit["rms_after_m"]),
    ]
    if check:
        out += [
            ErrorFigure("check", median, check["rms_of_means_before_m"], check["rms_of_means_after_m"]),
            ErrorFigure(
                "check",
                "per-pixel error of the frame means, RMS (the systematic error when the check is noise-free)",
                check["rms_before_m"],
                check["rms_after_m"],
            ),
        ]
    return out


def read_wall_capture(
    path: Path, distances: list[float] | None = None, camera: CameraModel | None = None
) -> tuple[WallData, float]:
    """A CamCube capture of the wall and the true wall distance of every frame (from its truth by default)."""
    from tofnav_cli.io.camcube import CamCubeCapture
    from tofnav_cli.io.truth_layout import truth_dir_for

    capture = CamCubeCapture(path)
    if distances is None:
        truth = truth_dir_for(Path(path)) / "truth.json"
        if not truth.is_file():
            raise InputError(f"{path}: no wall distances (give --distances or put truth.json in {truth.parent})")
        try:
            distances = [float(v) for v in json.loads(truth.read_text(encoding="utf-8"))["wall_distance_m"]]
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{truth}: expected a 'wall_distance_m' list with one distance per frame") from exc
    if len(distances) != len(capture):
        raise InputError(f"{path}: {len(capture)} frames but {len(distances)} wall distances")
    cam = camera or capture.info.camera

    def frames() -> Iterable[tuple[FloatArray, FloatArray, float]]:
        read = 0
        for index, wall in enumerate(distances):
            try:
                arrays = capture.read_arrays(index)
            except InputError as error:
                capture.skip_frame(index, error)  # with its wall distance; InputError under --strict
                continue
            read += 1
            if "distance" not in arrays:
                from tofnav_cli.io.camcube import demodulate

                demod = demodulate(
                    arrays["m0"],
                    arrays["m1"],
                    arrays["m2"],
                    arrays["m3"],
                    capture.info.modulation_frequency_hz,
                )
                yield demod.distance, demod.amplitude, wall
            else:
                yield arrays["distance"], arrays["amplitude"], wall
        capture.warn_damage(read)

    unambiguous = unambiguous_range_m(capture.info.modulation_frequency_hz)
    return accumulate_wall(frames(), cam, unambiguous), unambiguous


# --- the laser as the reference (thesis 3.1.3, figure 11) -------------------------------------------
#
# The front laser measures the wall along its scan plane: a line. With the wall standing
# perpendicular to the scan plane (a vertical wall, a level laser) the line is the wall plane, and the
# laser -> camera transform carries it into the camera frame, where it gives every pixel's true range.

MIN_LINE_POINTS = 30
LINE_TOLERANCE_M = 0.05
SECTOR_MARGIN_RAD = float(np.deg2rad(5.0))
SAME_STOP_M = 0.02
SAME_STOP_RAD = float(np.deg2rad(1.0))
REFERENCE_RANGE_M = (0.4, 7.2)
MIN_AGREEING = 0.5
MIN_MEASURED_PIXELS = 100  # fewer ToF returns on the wall than this: the stop says too little


@dataclass
class WallLine:
    """The wall in the laser's scan plane: unit normal (x, y) pointing away from the laser, offset."""

    normal: Array
    offset_m: float
    points: int
    rms_m: float


def camera_sector(camera: CameraModel, laser_from_camera: Array) -> tuple[float, float]:
    """Bearing interval (laser frame, radians) of the camera's view, with a margin."""
    rays = camera.pixel_rays()
    border = np.concatenate([rays[0], rays[-1], rays[:, 0], rays[:, -1]])
    dirs = border @ laser_from_camera[:3, :3].T
    bearing = np.unwrap(np.arctan2(dirs[:, 1], dirs[:, 0]))
    return float(bearing.min() - SECTOR_MARGIN_RAD), float(bearing.max() + SECTOR_MARGIN_RAD)


def fit_wall_line(scan: LaserScan, sector: tuple[float, float], min_points: int = MIN_LINE_POINTS) -> WallLine | None:
    """The dominant line of the scan points in a bearing sector (RANSAC, then total least squares)."""
    ranges = np.asarray(scan.ranges, np.float64)
    angles = scan.angle_min + scan.angle_increment * np.arange(ranges.size)
    keep = np.isfinite(ranges) & (ranges >= scan.range_min) & (ranges <= scan.range_max)
    keep &= (angles >= sector[0]) & (angles <= sector[1])
    pts = np.stack([ranges * np.cos(angles), ranges * np.sin(angles)], axis=1)[keep]
    if len(pts) < min_points:
        return None
    rng = np.random.default_rng(0)
    best = np.zeros(len(pts), bool)
    for _ in range(150):
        i, j = rng.choice(len(pts), 2, replace=False)
        direction = pts[j] - pts[i]
        length = float(np.hypot(*direction))
        if length < 1e-6:
            continue
        normal = np.array([-direction[1], direction[0]]) / length
        inliers = np.abs(pts @ normal - pts[i] @ normal) < LINE_TOLERANCE_M
        if inliers.sum() > best.sum():
            best = inliers
    tolerance = LINE_TOLERANCE_M
    normal, offset, rms = np.zeros(2), 0.0, np.inf
    for _ in range(4):
        if best.sum() < min_points:
            return None
        centre = pts[best].mean(axis=0)
        normal = np.linalg.svd(pts[best] - centre, full_matrices=False)[2][1]
        offset = float(centre @ normal)
        if offset < 0:
            normal, offset = -normal, -offset
        residual = pts @ normal - offset
        rms = float(np.sqrt(np.mean(residual[best] ** 2)))
        tolerance = min(LINE_TOLERANCE_M, max(3.0 * rms, 0.005))
        best = np.abs(residual) < tolerance
    if best.sum() < min_points:
        return None
    return WallLine(normal, offset, int(best.sum()), rms)


def wall_plane_camera(line: WallLine, laser_from_camera: Array) -> tuple[Array, float]:
    """The vertical plane through the laser line, as n . p = c in the camera frame."""
    n_l = np.array([line.normal[0], line.normal[1], 0.0])
    rot, t = laser_from_camera[:3, :3], laser_from_camera[:3, 3]
    return rot.T @ n_l, float(line.offset_m - n_l @ t)


def plane_ranges(rays: Array, normal: Array, offset: float) -> Array:
    """Range along every unit ray to the plane n . p = c; NaN where the ray does not meet it ahead."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = offset / (rays @ normal)
    out: Array = np.where(np.isfinite(s) & (s > 0), s, np.nan)
    return out


@dataclass
class _Stop:
    normal_sum: Array
    offset_sum: float
    frames: int = 0

    @property
    def plane(self) -> tuple[Array, float]:
        n = self.normal_sum / np.linalg.norm(self.normal_sum)
        return n, self.offset_sum / self.frames


@dataclass
class PlaneWallStats:
    """What the reader saw: frames used, frames without a wall, stops the ToF camera disagreed with."""

    frames: int = 0
    frames_without_wall: int = 0
    stops: int = 0
    stops_rejected: list[dict[str, Any]] = field(default_factory=list)


def accumulate_plane_wall(
    frames: Iterable[tuple[FloatArray, FloatArray, tuple[Array, float] | None]],
    camera: CameraModel,
    unambiguous_range_m: float,
    source: str,
    stats: PlaneWallStats | None = None,
) -> WallData:
    """(distance, amplitude, wall plane n . p = c in the camera frame or None) per frame -> per-stop means.

    Frames whose planes agree (2 cm, 1 degree) are one stop of the wall; the stop's plane is their mean,
    and every pixel's reference range is the range along its ray to that plane. Pixels whose reference
    range is outside 0.4 .. 7.2 m are left out; a stop with fewer than ``MIN_MEASURED_PIXELS`` returns
    on the wall, or where fewer than half of its returns agree with the plane within 0.5 m, is rejected
    (the camera does not see the wall the laser sees). Pixels without a return do not count either way.
    """
    stats = stats if stats is not None else PlaneWallStats()
    rays = camera.pixel_rays()
    stops: list[_Stop] = []
    sums: dict[tuple[int, int], list[Array]] = {}
    for distance, amplitude, plane in frames:
        stats.frames += 1
        d = np.asarray(distance, np.float64)
        if d.shape != rays.shape[:2]:
            raise InputError(
                f"{source}: depth frame is {d.shape[1]}x{d.shape[0]}, the camera model {camera.width}x{camera.height}"
            )
        if plane is None:
            stats.frames_without_wall += 1
            continue
        normal, offset = plane
        index = next(
            (
                i
                for i, stop in enumerate(stops)
                if abs(stop.plane[1] - offset) < SAME_STOP_M and float(stop.plane[0] @ normal) > np.cos(SAME_STOP_RAD)
            ),
            None,
        )
        if index is None:
            stops.append(_Stop(np.zeros(3), 0.0))
            index = len(stops) - 1
        stops[index].normal_sum = stops[index].normal_sum + normal
        stops[index].offset_sum += offset
        stops[index].frames += 1
        ref = plane_ranges(rays, normal, offset)
        d = d + unambiguous_range_m * np.round((ref - d) / unambiguous_range_m)
        amp = np.asarray(amplitude, np.float64)
        ok = np.isfinite(d) & (d > 0) & np.isfinite(ref)
        amp_level = float(np.nanmedian(np.where(ok, amp, np.nan))) if ok.any() else 1.0
        key = (index, round(2.0 * float(np.log(max(amp_level, 1.0)))))
        acc = sums.setdefault(key, [np.zeros(d.shape) for _ in range(3)])
        acc[0] += np.where(ok, d, 0.0)
        acc[1] += np.where(ok, amp, 0.0)
        acc[2] += ok
    if not stops:
        raise InputError(f"{source}: no frame has a wall in front of the camera to measure against")
    keys, true_ranges, distances = [], [], []
    lo, hi = REFERENCE_RANGE_M
    for key in sorted(sums):
        normal, offset = stops[key[0]].plane
        ref = plane_ranges(rays, normal, offset)
        ref = np.where((ref >= lo) & (ref <= hi), ref, np.nan)
        count = sums[key][2]
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = sums[key][0] / count
        seen = np.isfinite(ref)
        if not seen.any():
            continue
        # pixels without a return (low amplitude at a far or dark stop) neither agree nor disagree
        measured = seen & (count > 0)
        if int(measured.sum()) < MIN_MEASURED_PIXELS:
            stats.stops_rejected.append(
                {"distance_m": offset, "measured_pixels": int(measured.sum()), "reason": "too few ToF returns"}
            )
            continue
        agree = float(np.mean(np.abs(mean - ref)[measured] < OUTLIER_M))
        if agree < MIN_AGREEING:
            stats.stops_rejected.append(
                {"distance_m": offset, "agreeing_pixels": agree, "reason": "ToF does not see the wall"}
            )
            continue
        sums[key][2] = np.where(seen, count, 0.0)
        keys.append(key)
        true_ranges.append(ref)
        distances.append(offset)
    stats.stops = len({k[0] for k in keys})
    if stats.stops < MIN_DISTANCES:
        raise InputError(
            f"{source}: depth calibration needs the wall at {MIN_DISTANCES} or more distances, got {stats.stops}"
        )
    count = np.stack([sums[k][2] for k in keys])
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = np.where(count > 0, np.stack([sums[k][0] for k in keys]) / count, np.nan)
        amp = np.where(count > 0, np.stack([sums[k][1] for k in keys]) / count, np.nan)
    true_range = np.where(count > 0, np.stack(true_ranges), np.nan)
    return WallData(np.round(np.array(distances), 6), true_range, dist, amp, count)


def laser_wall_planes(
    pairs: Iterable[tuple[ToFFrame, LaserScan]],
    laser_from_camera: Array,
    min_points: int = MIN_LINE_POINTS,
) -> Iterator[tuple[FloatArray, FloatArray, tuple[Array, float] | None]]:
    """(ToF frame, laser scan) pairs -> (radial distance, amplitude, the laser's wall plane in the camera
    frame or None when the laser sees no wall in the camera's view)."""
    sector: tuple[float, float] | None = None
    for frame, scan in pairs:
        if frame.camera is None:
            raise InputError(f"frame {frame.index}: no camera model to cast the pixel rays")
        if sector is None:
            sector = camera_sector(frame.camera, laser_from_camera)
        line = fit_wall_line(scan, sector, min_points)
        plane = wall_plane_camera(line, laser_from_camera) if line is not None else None
        yield frame.range_m, frame.amplitude, plane


def fit_laser_depth_correction(
    data: WallData, unambiguous_range_m: float, amplitude_term: bool = True
) -> DepthCorrection:
    """The correction of :func:`fit_depth_correction` on laser-referenced wall data; valid over the
    reference ranges it was fitted on."""
    corr = fit_depth_correction(data, unambiguous_range_m, amplitude_term=amplitude_term)
    used = data.true_range[(data.count > 0) & np.isfinite(data.true_range)]
    corr.valid_range_m = (float(used.min()), float(used.max()))
    corr.fit["reference"] = "laser"
    return corr


@dataclass
class LaserWallResult:
    data: WallData
    unambiguous_range_m: float
    stats: PlaneWallStats
    extrinsic_source: str
    laser_from_camera: Array


def _range_image(frame: ToFFrame, camera: CameraModel | None) -> FloatArray:
    if camera is None:
        return frame.range_m
    z = frame.points[..., 2].astype(np.float64)
    if z.shape != (camera.height, camera.width):
        raise InputError(f"depth frame is {z.shape[1]}x{z.shape[0]}, --intrinsics is {camera.width}x{camera.height}")
    out: FloatArray = z / camera.pixel_rays()[..., 2]
    return out


def read_laser_wall_recording(
    path: Path,
    config: Config,
    topics: Any = None,
    extrinsic: Path | None = None,
    camera: CameraModel | None = None,
) -> LaserWallResult:
    """A recording of a wall at many distances, referenced by the laser (``topics``: CalibrationTopics)."""
    from tofnav_cli.calibration.recording import data_frames, laser_from_camera, read_frame_scan_pairs

    pairs = iter(read_frame_scan_pairs(path, topics))
    first = next(pairs, None)
    if first is None:
        raise InputError(f"{path}: no depth frame has a laser scan within 50 ms")
    frame0, scan0 = first
    matrix, source = laser_from_camera(path, *data_frames(frame0, scan0, config), extrinsic, config, flag="--extrinsic")
    cam = camera or frame0.camera
    if cam is None:
        raise InputError(f"{path}: no camera_info for the depth frames (give --intrinsics)")
    unambiguous = config.camera.unambiguous_range_m
    stats = PlaneWallStats()

    def frames() -> Iterator[tuple[FloatArray, FloatArray, tuple[Array, float] | None]]:
        for frame, scan in _chain_first(first, pairs):
            frame.camera = cam
            for _, amp, plane in laser_wall_planes([(frame, scan)], matrix):
                yield _range_image(frame, camera), amp, plane

    try:
        data = accumulate_plane_wall(frames(), cam, unambiguous, str(path), stats)
    except InputError as exc:
        if stats.frames and stats.frames_without_wall == stats.frames:
            lo, hi = np.rad2deg(camera_sector(cam, matrix))
            raise InputError(
                f"{path}: the laser ({scan0.frame_id}) sees no wall in front of the camera in any of "
                f"{stats.frames} scans (a line of {MIN_LINE_POINTS} or more points at bearings "
                f"{lo:.0f} .. {hi:.0f} deg expected)"
            ) from exc
        raise
    return LaserWallResult(data, unambiguous, stats, source, matrix)


def _chain_first(first: Any, rest: Iterator[Any]) -> Iterator[Any]:
    yield first
    yield from rest


def read_truth_wall_recording(
    path: Path, config: Config, topics: Any = None, camera: CameraModel | None = None
) -> tuple[WallData, float]:
    """A ``synth wall-laser`` recording measured against the true wall planes of its truth."""
    from tofnav_cli.calibration.recording import read_frame_scan_pairs
    from tofnav_cli.io.truth_layout import truth_dir_for

    truth_path = truth_dir_for(Path(path)) / "truth.json"
    if not truth_path.is_file():
        raise InputError(f"{path}: no truth beside it ({truth_path} expected)")
    try:
        planes = {
            int(f["stamp_ns"]): (
                np.asarray(f["plane_camera"]["normal"], np.float64),
                float(f["plane_camera"]["offset"]),
            )
            for f in json.loads(truth_path.read_text(encoding="utf-8"))["frames"]
        }
    except OSError as exc:
        raise InputError(f"{truth_path}: cannot read it ({exc.strerror or exc})") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{truth_path}: expected 'frames' with stamp_ns and plane_camera") from exc
    unambiguous = config.camera.unambiguous_range_m
    pairs = iter(read_frame_scan_pairs(path, topics))
    first = next(pairs, None)
    if first is None:
        raise InputError(f"{path}: no depth frame has a laser scan within 50 ms")
    cam = camera or first[0].camera
    if cam is None:
        raise InputError(f"{path}: no camera_info for the depth frames (give --intrinsics)")

    def frames() -> Iterator[tuple[FloatArray, FloatArray, tuple[Array, float] | None]]:
        for frame, _ in _chain_first(first, pairs):
            yield _range_image(frame, camera), frame.amplitude, planes.get(frame.stamp_ns)

    return accumulate_plane_wall(frames(), cam, unambiguous, str(path)), unambiguous
