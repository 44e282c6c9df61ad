"""The front 2D laser in the same geometry as the camera: 270 degrees in 0.25 degree steps, cm noise."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.frames import LaserScan
from tofnav_cli.synth.raycast import SceneGeometry, cast


@dataclass(frozen=True)
class LaserParams:
    """A SICK LMS-class scanner as on Teo's front."""

    fov_deg: float = 270.0
    increment_deg: float = 0.25
    range_min_m: float = 0.05
    range_max_m: float = 30.0
    noise_std_m: float = 0.01

    @property
    def count(self) -> int:
        return round(self.fov_deg / self.increment_deg) + 1

    @property
    def angle_min(self) -> float:
        return -math.radians(self.fov_deg) / 2.0

    @property
    def angle_increment(self) -> float:
        return math.radians(self.increment_deg)

    def angles(self) -> npt.NDArray[np.float64]:
        """Beam angles (rad), counter-clockwise from x forward."""
        out: npt.NDArray[np.float64] = self.angle_min + self.angle_increment * np.arange(self.count, dtype=np.float64)
        return out

    def directions(self) -> npt.NDArray[np.float64]:
        """N x 3 unit beam directions in the laser frame (x forward, counter-clockwise)."""
        angles = self.angles()
        return np.column_stack([np.cos(angles), np.sin(angles), np.zeros(self.count)])


def simulate_scan(
    geometry: SceneGeometry,
    world_from_laser: npt.NDArray[np.float64],
    params: LaserParams,
    rng: np.random.Generator,
    stamp_ns: int,
    *,
    frame_id: str = "front_laser",
) -> LaserScan:
    """One scan; beams that hit nothing within range report +inf (REP 117)."""
    dirs = params.directions() @ world_from_laser[:3, :3].T
    hits = cast(geometry, world_from_laser[:3, 3], dirs, params.range_max_m)
    noise = rng.standard_normal(params.count) * params.noise_std_m
    ranges = np.where(hits.hit, hits.range + noise, np.inf).astype(np.float32)
    ranges[ranges < params.range_min_m] = -np.inf
    intensities = np.where(hits.hit, 1000.0 * hits.albedo * hits.cos_incidence, 0.0).astype(np.float32)
    return LaserScan(
        stamp_ns,
        frame_id,
        params.angle_min,
        math.radians(params.increment_deg),
        params.range_min_m,
        params.range_max_m,
        ranges,
        intensities,
    )
