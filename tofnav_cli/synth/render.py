"""One ToF frame of any geometry from any camera pose: rays, depth-edge supersampling, the sensor model.

:class:`ToFRig` holds what is fixed for one camera (its rays, vignetting, fixed pattern, sensor
parameters); :meth:`ToFRig.render` casts the rays of a pose against a :class:`SceneGeometry` and runs
the CamCube model. The scene synthesizer and the calibration captures both render through it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.synth.raycast import Hits, SceneGeometry, cast
from tofnav_cli.synth.sensor import Measurement, SensorParams, fixed_pattern, measure, vignetting

EDGE_JUMP_M = 0.1  # a neighbour this much (plus EDGE_JUMP_REL of the range) further marks a depth edge
EDGE_JUMP_REL = 0.1


@functools.lru_cache(maxsize=4)
def subpixel_rays(camera: CameraModel, n: int) -> npt.NDArray[np.float64]:
    """H x W x n^2 x 3 unit rays through an n x n grid of points inside every pixel (distortion removed)."""
    offsets = (np.arange(n) + 0.5) / n - 0.5
    rays = np.empty((camera.height, camera.width, n * n, 3))
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
    k = 0
    for dv in offsets:
        for du in offsets:
            x, y = camera.undistort_normalized((u + du - camera.cx) / camera.fx, (v + dv - camera.cy) / camera.fy)
            ray = np.stack([x, y, np.ones_like(x)], axis=2)
            rays[:, :, k] = ray / np.linalg.norm(ray, axis=2, keepdims=True)
            k += 1
    rays.flags.writeable = False
    return rays


@dataclass
class Rendered:
    """A rendered frame: the measurement and the true first hit of every pixel centre (row-major)."""

    measurement: Measurement
    centre: Hits
    centre_dirs: npt.NDArray[np.float32]  # H*W x 3 world directions of the pixel centres
    origin: npt.NDArray[np.float64]  # camera position in the world
    depth: npt.NDArray[np.float32]  # measured z-depth (REP 118), NaN = no return

    def true_range(self, height: int, width: int) -> npt.NDArray[np.float32]:
        out: npt.NDArray[np.float32] = self.centre.range.reshape(height, width)
        return out


class ToFRig:
    """A CamCube of given intrinsics and sensor parameters, ready to render frames."""

    def __init__(
        self,
        camera: CameraModel,
        params: SensorParams,
        seed: int,
        *,
        subpixels: int = 2,
        supersample_all: bool = False,
    ) -> None:
        """Args: camera model, sensor parameters, seed of the fixed pattern, sub-pixel grid side, and
        whether to cast sub-pixel rays for every pixel instead of only at depth edges (slower)."""
        self.camera, self.params = camera, params
        centre = camera.pixel_rays()
        self.ray_z = centre[..., 2].astype(np.float32)
        self.centre_rays = centre.reshape(-1, 3).astype(np.float32)
        self.subs = subpixels * subpixels
        self.sub_rays = subpixel_rays(camera, subpixels).reshape(-1, self.subs, 3).astype(np.float32)
        self.supersample_all = supersample_all
        self.vignette = vignetting(centre, params)
        self.pattern = fixed_pattern(camera.height, camera.width, params, seed)

    def edge_pixels(self, centre: Hits) -> npt.NDArray[np.intp]:
        """Flat indices of pixels next to a depth edge: a neighbour on another surface or much further."""
        h, w = self.camera.height, self.camera.width
        surface = np.pad(centre.surface.reshape(h, w), 1, mode="edge")
        rng = np.pad(np.where(centre.hit, centre.range, 1e6).reshape(h, w), 1, mode="edge")
        core_s, core_r = surface[1:-1, 1:-1], rng[1:-1, 1:-1]
        edge = np.zeros((h, w), bool)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                if dy == 0 and dx == 0:
                    continue
                other_s = surface[1 + dy : h + 1 + dy, 1 + dx : w + 1 + dx]
                other_r = rng[1 + dy : h + 1 + dy, 1 + dx : w + 1 + dx]
                jump = np.abs(other_r - core_r) > EDGE_JUMP_M + EDGE_JUMP_REL * np.minimum(core_r, other_r)
                edge |= (other_s != core_s) | jump
        return np.flatnonzero(edge)

    def subpixel_returns(
        self,
        geometry: SceneGeometry,
        centre: Hits,
        rot: npt.NDArray[np.float32],
        origin: npt.NDArray[np.float64],
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """H x W x S ranges and reflectances: the centre return, or S sub-pixel rays at depth edges."""
        h, w = self.camera.height, self.camera.width
        ranges = np.repeat(centre.range[:, np.newaxis], self.subs, axis=1)
        refl = np.repeat((centre.albedo * centre.cos_incidence)[:, np.newaxis], self.subs, axis=1)
        edges = np.arange(h * w) if self.supersample_all else self.edge_pixels(centre)
        if edges.size:
            sub = cast(geometry, origin, self.sub_rays[edges].reshape(-1, 3) @ rot.T)
            ranges[edges] = sub.range.reshape(-1, self.subs)
            refl[edges] = (sub.albedo * sub.cos_incidence).reshape(-1, self.subs)
        return ranges.reshape(h, w, self.subs), refl.reshape(h, w, self.subs)

    def render(
        self, geometry: SceneGeometry, world_from_camera: npt.NDArray[np.float64], rng: np.random.Generator
    ) -> Rendered:
        """One frame of ``geometry`` seen from ``world_from_camera`` (4x4, camera optical frame)."""
        rot = world_from_camera[:3, :3].astype(np.float32)
        origin = np.asarray(world_from_camera[:3, 3], np.float64)
        centre_dirs = self.centre_rays @ rot.T
        centre = cast(geometry, origin, centre_dirs)
        ranges, refl = self.subpixel_returns(geometry, centre, rot, origin)
        m = measure(ranges, refl, self.vignette, self.params, rng, self.pattern)
        return Rendered(m, centre, centre_dirs, origin, (m.distance * self.ray_z).astype(np.float32))
