"""Measurement artifacts of other ToF sensors, applied on top of (or instead of) the CamCube model.

The CamCube model of :mod:`tofnav_cli.synth.sensor` is one sensor. :class:`ArtifactParams` describes a
family around it, each artifact with a level in stated units; :class:`ArtifactModel` applies them to
a rendered frame's measurement in a fixed order:

1. base: ``camcube`` keeps the physical model's noise, cyclic error and fixed pattern underneath;
   ``clean`` renders the same model without them (every error then comes from the artifacts).
2. saturation: returns closer than ``saturation_range_m`` saturate (no distance, flagged).
3. range noise against amplitude: std ``noise_m * (noise_reference_amplitude / A) ** p`` with
   p = 1 (``inverse``), 0.5 (``inverse_sqrt``) or 0 (``constant``), A the physical amplitude.
4. wiggling: ``wiggle_amplitude_m * sin(2 pi r / wiggle_period_m)`` added to the range r.
5. multipath: ground returns within ``multipath_reach_m`` of the foot of an upright (obstacle)
   surface measured farther by ``multipath_m * (1 - d / reach)``, d their distance from the foot.
6. flying pixels: a pixel whose row (``rows``) or column (``columns``) neighbour lies more than
   ``flying_jump_m`` away in range becomes, with probability ``flying_fraction``, a random mix
   ``t r + (1 - t) r_n`` (t uniform in 0..1); ``both`` picks the axis at random per pixel.
7. isolated outliers: ``outlier_fraction`` of the returns at ``u * r``, u uniform in
   ``outlier_scale_min .. outlier_scale_max``.
8. amplitude scale: amplitude, intensity and raw samples reported in units ``amplitude_scale`` times
   the CamCube's (range noise unchanged: only the units differ).

The truth is the scene's and is never touched: artifacts change only the measurement. Every random
draw comes from a generator seeded by the recording's seed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.config import TransformConfig
from tofnav_cli.core.transforms import matrix_from_rpy
from tofnav_cli.errors import InputError
from tofnav_cli.synth.raycast import LABEL_GROUND, LABEL_OBSTACLE, SceneGeometry
from tofnav_cli.synth.sensor import Measurement, SensorParams
from tofnav_cli.synth.truth import GridSpec, footprint_grids, grid_for

BASES = ("camcube", "clean")
NOISE_LAWS = ("none", "inverse", "inverse_sqrt", "constant")
NOISE_POWERS = {"inverse": 1.0, "inverse_sqrt": 0.5, "constant": 0.0}
FLYING_AXES = ("rows", "columns", "both")
MULTIPATH_GRID_M = 0.02  # resolution of the distance-to-foot map of upright surfaces
ARTIFACT_SEED = 11  # stream of the recording's seed used by the artifacts


@dataclass(frozen=True)
class ArtifactParams:
    """One sensor of the family: every artifact with its level (0 or none: off)."""

    base: str = "camcube"  # camcube: the physical model underneath; clean: the same without its errors
    saturation_range_m: float = 0.0  # m, returns closer than this saturate
    noise_law: str = "none"  # none, inverse, inverse_sqrt, constant
    noise_m: float = 0.0  # m, range noise std at noise_reference_amplitude
    noise_reference_amplitude: float = 1000.0  # CamCube amplitude units
    noise_max_m: float = 0.5  # m, cap of the std where the amplitude is near 0
    wiggle_amplitude_m: float = 0.0  # m, half peak-to-peak
    wiggle_period_m: float = 1.0  # m of range
    multipath_m: float = 0.0  # m, extra range of the ground at the foot of an upright surface
    multipath_reach_m: float = 0.5  # m, distance from the foot at which the extra range falls to 0
    flying_fraction: float = 0.0  # probability that a pixel beside a range jump is mixed
    flying_axis: str = "both"  # rows, columns, both
    flying_jump_m: float = 0.15  # m, range difference to the neighbour that makes a jump
    outlier_fraction: float = 0.0  # fraction of the returns, 0 .. 1
    outlier_scale_min: float = 0.3  # outlier range / true range, lower bound
    outlier_scale_max: float = 1.5  # outlier range / true range, upper bound
    amplitude_scale: float = 1.0  # reported amplitude units / the CamCube's

    @property
    def active(self) -> bool:
        """Whether anything differs from the plain CamCube model."""
        return self != ArtifactParams()

    def sensor_params(self, params: SensorParams) -> SensorParams:
        """The physical model underneath: unchanged, or without noise, cyclic error and fixed pattern."""
        if self.base == "camcube":
            return params
        return dataclasses.replace(
            params,
            shot_gain=0.0,
            read_noise=0.0,
            wiggling_amplitude_m=0.0,
            fixed_pattern_std_m=0.0,
            fixed_pattern_tilt_m=0.0,
        )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


CHOICES = {"base": BASES, "noise_law": NOISE_LAWS, "flying_axis": FLYING_AXES}
FRACTIONS = ("flying_fraction", "outlier_fraction")
POSITIVE = ("noise_reference_amplitude", "wiggle_period_m", "multipath_reach_m", "amplitude_scale")


def artifact_params(values: dict[str, Any], where: str, base: ArtifactParams | None = None) -> ArtifactParams:
    """ArtifactParams from a table (scene ``[artifacts]`` or flags); errors name ``where`` and the key."""
    base = base or ArtifactParams()
    fields = {f.name: f for f in dataclasses.fields(ArtifactParams)}
    out: dict[str, Any] = {}
    for key, value in values.items():
        if key not in fields:
            raise InputError(f"{where}{key}: unknown artifact (expected one of: {', '.join(fields)})")
        if key in CHOICES:
            if value not in CHOICES[key]:
                raise InputError(f"{where}{key}: expected one of {', '.join(CHOICES[key])}, got {value!r}")
            out[key] = value
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise InputError(f"{where}{key}: expected a number, got {value!r}")
        number = float(value)
        if number < 0 or (key in POSITIVE and number == 0) or (key in FRACTIONS and number > 1):
            limits = "in [0, 1]" if key in FRACTIONS else "> 0" if key in POSITIVE else ">= 0"
            raise InputError(f"{where}{key}: expected a number {limits}, got {value!r}")
        out[key] = number
    params = dataclasses.replace(base, **out)
    if params.outlier_scale_min > params.outlier_scale_max:
        raise InputError(f"{where}outlier_scale_min: above outlier_scale_max")
    return params


def parse_assignments(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` flags: numbers where they parse as numbers, else text."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise InputError(f"--artifact {item}: expected KEY=VALUE")
        try:
            out[key.strip()] = float(text)
        except ValueError:
            out[key.strip()] = text.strip()
    return out


def _camera_edge(chain: list[TransformConfig], height_m: float, pitch_deg: float) -> TransformConfig:
    """The chain's camera edge (its last, parent laser) for a camera ``height_m`` above the ground,
    pitched down by ``pitch_deg``; its x offset from the laser and its yaw stay those of the chain."""
    edge = next(tf for tf in chain if not any(other.parent == tf.child for other in chain))
    base_from_parent = np.eye(4)
    for tf in chain:
        if tf is edge:
            break
        base_from_parent = base_from_parent @ matrix_from_rpy(tf.translation, tf.rpy)
    laser_height = float(base_from_parent[2, 3])
    roll = -(math.pi / 2.0 + math.radians(pitch_deg))
    translation = [edge.translation[0], 0.0, round(height_m - laser_height, 4)]
    return TransformConfig(edge.parent, edge.child, translation, [round(roll, 4), 0.0, edge.rpy[2]])


# name -> the camera's height above the ground (m) and its pitch down (deg); None keeps the scene's
# mounting (the thesis one by default: 0.32 m high, pitched 30 deg down, section 4.1)
MOUNTINGS: dict[str, tuple[float, float] | None] = {
    "thesis": None,
    "high": (0.77, 15.0),  # a taller robot looking far ahead
    "low": (0.22, 12.0),  # a small robot, the camera nearly level
}


def apply_mounting(chain: list[TransformConfig], name: str) -> list[TransformConfig]:
    """The TF chain with the camera edge of mounting ``name``."""
    if name not in MOUNTINGS:
        raise InputError(f"--mounting {name}: expected one of {', '.join(MOUNTINGS)}")
    mounting = MOUNTINGS[name]
    if mounting is None:
        return chain
    edge = _camera_edge(chain, *mounting)
    return [edge if (tf.parent, tf.child) == (edge.parent, edge.child) else tf for tf in chain]


class ArtifactModel:
    """The artifacts of one recording, ready to corrupt its frames (state: the seeded generator)."""

    def __init__(
        self,
        params: ArtifactParams,
        sensor: SensorParams,
        geometry: SceneGeometry,
        rays: npt.NDArray[np.float32],
        seed: int,
    ) -> None:
        """Args: the artifacts, the physical sensor (full scale, modulation), the scene (multipath),
        the H x W x 3 unit rays of the pixel centres in the camera frame, the recording's seed."""
        self.params, self.sensor = params, sensor
        self.ray_z = rays[..., 2]
        self.rng = np.random.default_rng([seed, ARTIFACT_SEED])
        self.foot: tuple[GridSpec, npt.NDArray[np.float64]] | None = None
        if params.multipath_m > 0:
            self.foot = _foot_distance(geometry, params.multipath_reach_m)

    def apply(
        self,
        m: Measurement,
        true_range: npt.NDArray[np.float32],
        labels: npt.NDArray[np.uint8],
        hit_xy: npt.NDArray[np.float64],
    ) -> tuple[Measurement, npt.NDArray[np.float32]]:
        """The corrupted measurement and its z-depth.

        Args: the model's measurement, the true range and label of every pixel centre (H x W), and
        the world x y of every pixel centre's hit (H x W x 2, NaN where none).
        """
        p = self.params
        d = m.distance.astype(np.float64)
        saturated = m.saturated.copy()
        if p.saturation_range_m > 0:
            close = true_range < p.saturation_range_m
            saturated |= close
            d[close] = np.nan
        finite = np.isfinite(d)
        if p.noise_law != "none" and p.noise_m > 0:
            amp = np.maximum(m.amplitude.astype(np.float64), 1e-6)
            std = p.noise_m * (p.noise_reference_amplitude / amp) ** NOISE_POWERS[p.noise_law]
            d += self.rng.standard_normal(d.shape) * np.minimum(std, p.noise_max_m)
        if p.wiggle_amplitude_m > 0:
            d += p.wiggle_amplitude_m * np.sin(2.0 * np.pi * d / p.wiggle_period_m)
        if self.foot is not None:
            d += self._multipath(labels, hit_xy)
        if p.flying_fraction > 0:
            d = self._flying(d)
        if p.outlier_fraction > 0:
            pick = self.rng.random(d.shape) < p.outlier_fraction
            scale = self.rng.uniform(p.outlier_scale_min, p.outlier_scale_max, d.shape)
            d = np.where(pick, d * scale, d)
        d = np.where(finite, np.maximum(d, 0.0), np.nan)
        distance = d.astype(np.float32)
        s = p.amplitude_scale
        amplitude = (m.amplitude * np.float32(s)).astype(np.float32)
        intensity = (m.intensity * np.float32(s)).astype(np.float32)
        samples = _samples(distance, amplitude, intensity, saturated, m.samples * np.float32(s), self.sensor, s)
        out = Measurement(distance, amplitude, intensity, samples, saturated)
        return out, (distance * self.ray_z).astype(np.float32)

    def _multipath(self, labels: npt.NDArray[np.uint8], hit_xy: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        assert self.foot is not None
        grid, dist = self.foot
        p = self.params
        extra = np.zeros(labels.shape)
        ground = (labels == LABEL_GROUND) & np.isfinite(hit_xy).all(axis=-1)
        xy = hit_xy[ground]
        cols = np.floor((xy[:, 0] - grid.origin[0]) / grid.resolution).astype(np.intp)
        rows = np.floor((xy[:, 1] - grid.origin[1]) / grid.resolution).astype(np.intp)
        inside = (rows >= 0) & (rows < grid.shape[0]) & (cols >= 0) & (cols < grid.shape[1])
        near = np.full(len(xy), np.inf)
        near[inside] = dist[rows[inside], cols[inside]]
        extra[ground] = p.multipath_m * np.clip(1.0 - near / p.multipath_reach_m, 0.0, 1.0)
        return extra

    def _flying(self, d: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        p = self.params
        h, w = d.shape
        axis = {"rows": np.ones((h, w), bool), "columns": np.zeros((h, w), bool)}.get(p.flying_axis)
        along_row = self.rng.random((h, w)) < 0.5 if axis is None else axis
        step = np.where(self.rng.random((h, w)) < 0.5, -1, 1)
        mix = self.rng.random((h, w))
        pick = self.rng.random((h, w)) < p.flying_fraction
        yy, xx = np.mgrid[0:h, 0:w]
        ny = np.clip(np.where(along_row, yy, yy + step), 0, h - 1)
        nx = np.clip(np.where(along_row, xx + step, xx), 0, w - 1)
        other = d[ny, nx]
        jump = np.isfinite(d) & np.isfinite(other) & (np.abs(other - d) > p.flying_jump_m)
        out: npt.NDArray[np.float64] = np.where(pick & jump, mix * d + (1.0 - mix) * other, d)
        return out


def _foot_distance(geometry: SceneGeometry, reach: float) -> tuple[GridSpec, npt.NDArray[np.float64]]:
    """Distance of every cell of a fine grid from the nearest footprint of an obstacle surface."""
    from scipy.ndimage import distance_transform_edt

    upright = SceneGeometry([s for s in geometry.surfaces if s.label == LABEL_OBSTACLE])
    if not upright.surfaces:
        return GridSpec(MULTIPATH_GRID_M, (0.0, 0.0), (1, 1)), np.full((1, 1), np.inf)
    grid = grid_for(upright, np.empty((0, 3)), MULTIPATH_GRID_M, reach + 0.1)
    obstacles, _ = footprint_grids(upright, grid)
    dist: npt.NDArray[np.float64] = distance_transform_edt(~obstacles) * MULTIPATH_GRID_M
    return grid, dist


def _samples(
    distance: npt.NDArray[np.float32],
    amplitude: npt.NDArray[np.float32],
    intensity: npt.NDArray[np.float32],
    saturated: npt.NDArray[np.bool_],
    original: npt.NDArray[np.float32],
    sensor: SensorParams,
    scale: float,
) -> npt.NDArray[np.float32]:
    """Four-bucket samples that demodulate to the corrupted distance (raw captures stay consistent).

    m0, m2 = B +- A sin(phi), m1, m3 = B +- A cos(phi), phi = 2 pi D / L: the demodulation of
    section 3.1.1 gives back A, B and D. Pixels without a distance keep their samples; saturated ones
    read full scale.
    """
    phi = 2.0 * np.pi * distance.astype(np.float64) / sensor.unambiguous_range_m
    a, b = amplitude.astype(np.float64), intensity.astype(np.float64)
    built = np.stack([b + a * np.sin(phi), b + a * np.cos(phi), b - a * np.sin(phi), b - a * np.cos(phi)])
    out = np.where(np.isfinite(distance)[np.newaxis], built, original).astype(np.float32)
    out[:, saturated] = np.float32(sensor.full_scale * scale)
    return out
