"""Pinhole camera with plumb_bob (Brown-Conrady k1 k2 p1 p2 k3) distortion, as ROS CameraInfo."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.arrays import FloatArray

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CameraModel:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))
    distortion_model: str = "plumb_bob"

    def to_dict(self) -> dict[str, object]:
        """The size, matrix and distortion as JSON values (summaries and truth files)."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "distortion_model": self.distortion_model,
            "distortion": [float(d) for d in self.distortion],
        }

    @property
    def k(self) -> Array:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def d(self) -> Array:
        values = list(self.distortion) + [0.0] * max(0, 5 - len(self.distortion))
        return np.array(values[:5], dtype=np.float64)

    def distort_normalized(self, x: Array, y: Array) -> tuple[Array, Array]:
        """Ideal normalized coordinates -> distorted normalized coordinates."""
        k1, k2, p1, p2, k3 = self.d
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return xd, yd

    def undistort_normalized(self, xd: Array, yd: Array, iterations: int = 20) -> tuple[Array, Array]:
        """Distorted normalized coordinates -> ideal, by fixed-point iteration (as OpenCV's undistortPoints)."""
        k1, k2, p1, p2, k3 = self.d
        x = xd.copy()
        y = yd.copy()
        for _ in range(iterations):
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
            dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
            x = (xd - dx) / radial
            y = (yd - dy) / radial
        return x, y

    def project(self, points: Array) -> tuple[Array, Array]:
        """N x 3 camera-frame points -> pixel coordinates u, v (distortion applied)."""
        z = points[:, 2]
        xd, yd = self.distort_normalized(points[:, 0] / z, points[:, 1] / z)
        return self.fx * xd + self.cx, self.fy * yd + self.cy

    def pixel_rays(self) -> Array:
        """H x W x 3 unit rays through every pixel centre, distortion removed (read-only, made once per
        camera: the 20 undistortion steps over the whole image cost more than most uses of the rays)."""
        return _pixel_rays(self)

    def radial_to_points(self, distance: FloatArray) -> npt.NDArray[np.float32]:
        """Radial distance image (metres along the ray) -> H x W x 3 points; NaN where not finite or <= 0."""
        dist = np.asarray(distance, dtype=np.float64)
        ok = np.isfinite(dist) & (dist > 0)
        pts = self.pixel_rays() * np.where(ok, dist, np.nan)[..., np.newaxis]
        return pts.astype(np.float32)

    def zdepth_to_points(self, depth: FloatArray) -> npt.NDArray[np.float32]:
        """z-depth image (REP 118: metres along the optical axis) -> H x W x 3 points."""
        rays = self.pixel_rays()
        dz = np.asarray(depth, dtype=np.float64)
        ok = np.isfinite(dz) & (dz > 0)
        pts = rays / rays[..., 2:3] * np.where(ok, dz, np.nan)[..., np.newaxis]
        return pts.astype(np.float32)

    def scaled(self, factor: float) -> CameraModel:
        return CameraModel(
            width=round(self.width * factor),
            height=round(self.height * factor),
            fx=self.fx * factor,
            fy=self.fy * factor,
            cx=(self.cx + 0.5) * factor - 0.5,
            cy=(self.cy + 0.5) * factor - 0.5,
            distortion=self.distortion,
            distortion_model=self.distortion_model,
        )


@functools.lru_cache(maxsize=8)
def _pixel_rays(camera: CameraModel) -> Array:
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
    x, y = camera.undistort_normalized((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy)
    rays = np.stack([x, y, np.ones_like(x)], axis=2)
    out: Array = rays / np.linalg.norm(rays, axis=2, keepdims=True)
    out.flags.writeable = False
    return out
