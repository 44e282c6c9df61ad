"""Typed frames: what every reader yields and every stage consumes.

A ToF frame is organized: every array is H x W, pixel (row, col) of the sensor. Points are in the
camera's optical frame (x right, y down, z forward, metres). Invalid pixels carry NaN points and a
False ``valid`` entry. Unorganized clouds (from other sensors) are H = 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.arrays import FloatArray
from tofnav_cli.core.camera import CameraModel

FloatImage = npt.NDArray[np.float32]
BoolImage = npt.NDArray[np.bool_]


@dataclass
class ToFFrame:
    """One ToF frame on the image grid."""

    stamp_ns: int
    frame_id: str
    points: FloatImage  # H x W x 3, camera optical frame, NaN where invalid
    amplitude: FloatImage  # H x W, camera units
    intensity: FloatImage  # H x W, camera units (offset B of section 3.1.1)
    valid: BoolImage  # H x W
    camera: CameraModel | None = None
    organized: bool = True
    index: int = 0
    # where the amplitude came from: "amplitude" (a ToF amplitude channel), another channel's name
    # (a cloud's "intensity" field), or "" (none: zeros)
    amplitude_channel: str = "amplitude"

    @property
    def height(self) -> int:
        return int(self.points.shape[0])

    @property
    def width(self) -> int:
        return int(self.points.shape[1])

    @property
    def range_m(self) -> FloatImage:
        """Radial distance of every pixel (NaN where invalid)."""
        out: FloatImage = np.linalg.norm(self.points, axis=2).astype(np.float32)
        return out

    def valid_points(self) -> npt.NDArray[np.float32]:
        """N x 3 of the valid pixels, row-major order."""
        out: npt.NDArray[np.float32] = self.points[self.valid]
        return out

    def copy(self) -> ToFFrame:
        return ToFFrame(
            stamp_ns=self.stamp_ns,
            frame_id=self.frame_id,
            points=self.points.copy(),
            amplitude=self.amplitude.copy(),
            intensity=self.intensity.copy(),
            valid=self.valid.copy(),
            camera=self.camera,
            organized=self.organized,
            index=self.index,
            amplitude_channel=self.amplitude_channel,
        )

    @staticmethod
    def from_points(
        stamp_ns: int,
        frame_id: str,
        points: FloatArray,
        amplitude: FloatArray | None = None,
        intensity: FloatArray | None = None,
        camera: CameraModel | None = None,
        organized: bool = True,
    ) -> ToFFrame:
        """Build a frame from H x W x 3 points; validity is finiteness (and z > 0 for the camera)."""
        pts = np.asarray(points, dtype=np.float32)
        if pts.ndim == 2:
            pts = pts[np.newaxis]
            organized = False
        shape = pts.shape[:2]
        amp = np.zeros(shape, np.float32) if amplitude is None else np.asarray(amplitude, np.float32).reshape(shape)
        inten = np.zeros(shape, np.float32) if intensity is None else np.asarray(intensity, np.float32).reshape(shape)
        valid: BoolImage = np.asarray(np.isfinite(pts).all(axis=2), dtype=np.bool_)
        pts = pts.copy()
        pts[~valid] = np.nan
        channel = "" if amplitude is None else "amplitude"
        return ToFFrame(stamp_ns, frame_id, pts, amp, inten, valid, camera, organized, 0, channel)


@dataclass
class LaserScan:
    stamp_ns: int
    frame_id: str
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: npt.NDArray[np.float32]
    intensities: npt.NDArray[np.float32] = field(default_factory=lambda: np.zeros(0, np.float32))

    def points_xy(self) -> npt.NDArray[np.float64]:
        """N x 2 of the valid returns in the laser frame."""
        angles = self.angle_min + self.angle_increment * np.arange(self.ranges.size)
        r = self.ranges.astype(np.float64)
        ok = np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max)
        return np.stack([r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])], axis=1)


@dataclass
class Odometry:
    stamp_ns: int
    frame_id: str
    child_frame_id: str
    position: npt.NDArray[np.float64]  # x y z
    orientation: npt.NDArray[np.float64]  # quaternion x y z w
    linear: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    angular: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))


@dataclass
class StampedTransform:
    stamp_ns: int
    parent: str
    child: str
    translation: npt.NDArray[np.float64]  # x y z
    rotation: npt.NDArray[np.float64]  # quaternion x y z w
    static: bool = False
