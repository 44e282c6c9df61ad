"""The temporal average filter of section 3.2.2, following the robot's motion.

The buffer holds the last N frames (points in their own camera frame and the odom -> camera transform
at their stamp). Each pixel of the newest frame is carried into every buffered frame (current camera
-> odom -> buffered camera), projected into that frame's image (distortion applied) and compared with
the surface measured there: the range interpolated over the 2 x 2 pixels around the projection, else
the pixel and its 8 neighbours. The buffered frame confirms the pixel when that surface lies within
``max_disagreement_m`` in range of the carried point (or within the noise tolerance below). The value
is the mean of the confirming points (the interpolated surface on the carried ray, else the closest
pixel's point), expressed in the current camera frame.

Static camera: exactly the thesis filter (the same pixel, valid and confirming in all N frames).
After motion a buffered frame can say nothing about a point that projects outside its image (the view
moved), behind a nearer surface (occluded from there), or among pixels without a value when it was
farther from that camera (its amplitude falls with the range): such frames are not counted; every other
buffered frame must confirm, and at least ``min_frames`` frames (current included) must have, or the
current frame plus every buffered frame whose view held the point when those are fewer (a point that
just entered the view cannot have more). Memory is bounded: the N - 1 buffered frames live in
preallocated arrays, reused as a ring.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.compiled import prange

Matrix = npt.NDArray[np.float64]
NO_INFO, CONFIRMS, CONTRADICTS, OUTSIDE = 0, 1, 2, 3


@njit(cache=True, nogil=True)
def _ranges(points: npt.NDArray[np.float32], valid: npt.NDArray[np.bool_]) -> npt.NDArray[np.float32]:
    """Range of every valid pixel, in float32 as :func:`_verdict` measures it (0 where invalid)."""
    height, width = valid.shape
    out = np.zeros((height, width), np.float32)
    for r in range(height):
        for c in range(width):
            if valid[r, c]:
                mx = points[r, c, 0]
                my = points[r, c, 1]
                mz = points[r, c, 2]
                out[r, c] = np.sqrt(mx * mx + my * my + mz * mz)
    return out


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _compare_all(
    p: npt.NDArray[np.float64],
    p_tol: npt.NDArray[np.float64],
    rots: npt.NDArray[np.float64],
    trans: npt.NDArray[np.float64],
    back_rots: npt.NDArray[np.float64],
    back_trans: npt.NDArray[np.float64],
    moved: npt.NDArray[np.bool_],
    slots: npt.NDArray[np.int64],
    intr: npt.NDArray[np.float64],
    old_points: npt.NDArray[np.float32],
    old_valid: npt.NDArray[np.bool_],
    old_sigma: npt.NDArray[np.float32],
    old_ranges: npt.NDArray[np.float32],
    n_sigma: float,
    min_tol: float,
    systematic: float,
    contradicted: npt.NDArray[np.bool_],
    support: npt.NDArray[np.int32],
    in_view: npt.NDArray[np.int32],
    acc: npt.NDArray[np.float64],
) -> None:
    """Compare every point with the buffered frames ``old_*[slots[k]]`` (current -> buffered camera
    ``rots[k], trans[k]``, back ``back_rots[k], back_trans[k]``), in the order of ``slots``.

    Per point a frame says NO_INFO, CONFIRMS, CONTRADICTS or OUTSIDE: the point lies outside that
    frame's view (behind the camera or more than one pixel off its image), so that frame could not have
    seen it. A frame taken from the same pose (``moved[k]`` false) sees every pixel: NO_INFO and OUTSIDE
    contradict, only the pixel itself is compared, and no systematic term is added. The verdicts update
    ``contradicted``, ``support`` and ``in_view``; a confirming point is added to ``acc`` in the current
    camera frame. Points are independent, so they run in parallel.

    ``p_tol`` is the current point's range noise (std, m); the tolerance of a comparison is
    ``systematic`` plus ``n_sigma`` times the noise of the difference (both points' noise), at least
    ``min_tol``.
    """
    n = p.shape[0]
    frames = slots.shape[0]
    fx, fy, cx, cy, k1, k2, p1, p2, k3 = (
        intr[0],
        intr[1],
        intr[2],
        intr[3],
        intr[4],
        intr[5],
        intr[6],
        intr[7],
        intr[8],
    )
    for i in prange(n):
        for k in range(frames):
            occlusion = moved[k]
            slot = slots[k]
            status, hit_x, hit_y, hit_z = _verdict(
                i, p, p_tol, rots[k], trans[k], fx, fy, cx, cy, k1, k2, p1, p2, k3, old_points[slot],
                old_valid[slot], old_sigma[slot], old_ranges[slot], n_sigma, min_tol,
                systematic if occlusion else 0.0, 1 if occlusion else 0, occlusion,
            )
            if not occlusion and status in (NO_INFO, OUTSIDE):
                status = CONTRADICTS
            if status != OUTSIDE:
                in_view[i] += 1
            if status == CONFIRMS:
                support[i] += 1
                b = back_rots[k]
                t = back_trans[k]
                for j in range(3):
                    acc[i, j] += b[j, 0] * hit_x + b[j, 1] * hit_y + b[j, 2] * hit_z + t[j]
            elif status == CONTRADICTS:
                contradicted[i] = True
                break  # dropped whatever the other frames say


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _tolerance(min_tol: float, systematic: float, n_sigma: float, own2: float, sig32: float) -> float:
    """Range tolerance of a comparison: the point's squared noise ``own2``, the buffered pixel's ``sig32``."""
    sig = np.float64(sig32)
    return float(max(min_tol, systematic + n_sigma * np.sqrt(own2 + sig * sig)))


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _verdict(
    i: int,
    p: npt.NDArray[np.float64],
    p_tol: npt.NDArray[np.float64],
    rot: npt.NDArray[np.float64],
    trans: npt.NDArray[np.float64],
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    k1: float,
    k2: float,
    p1: float,
    p2: float,
    k3: float,
    old_points: npt.NDArray[np.float32],
    old_valid: npt.NDArray[np.bool_],
    old_sigma: npt.NDArray[np.float32],
    old_ranges: npt.NDArray[np.float32],
    n_sigma: float,
    min_tol: float,
    systematic: float,
    search: int,
    occlusion: bool,
) -> tuple[int, float, float, float]:
    """The verdict of one buffered frame on point ``i``, and the confirming point (zeros otherwise)."""
    height, width = old_valid.shape
    qx = rot[0, 0] * p[i, 0] + rot[0, 1] * p[i, 1] + rot[0, 2] * p[i, 2] + trans[0]
    qy = rot[1, 0] * p[i, 0] + rot[1, 1] * p[i, 1] + rot[1, 2] * p[i, 2] + trans[1]
    qz = rot[2, 0] * p[i, 0] + rot[2, 1] * p[i, 1] + rot[2, 2] * p[i, 2] + trans[2]
    if qz <= 1e-6:
        return OUTSIDE, 0.0, 0.0, 0.0
    x = qx / qz
    y = qy / qz
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    u = fx * xd + cx
    v = fy * yd + cy
    col = int(np.rint(u))
    row = int(np.rint(v))
    # just outside the image: its in-image neighbours still say something
    if col < -search or col >= width + search or row < -search or row >= height + search:
        return OUTSIDE, 0.0, 0.0, 0.0
    expected = np.sqrt(qx * qx + qy * qy + qz * qz)
    own = p_tol[i]
    own2 = own * own
    best = np.inf
    source = -1  # the confirming pixel (row * width + col)
    nearer = True
    any_valid = False
    # the buffered surface at the sub-pixel location: ranges interpolated over the 2 x 2 pixels
    c0 = int(np.floor(u))
    r0 = int(np.floor(v))
    inside = search > 0 and c0 >= 0 and r0 >= 0 and c0 + 1 < width and r0 + 1 < height
    if (
        inside
        and old_valid[r0, c0]
        and old_valid[r0, c0 + 1]
        and old_valid[r0 + 1, c0]
        and old_valid[r0 + 1, c0 + 1]
    ):
        a = u - c0
        b = v - r0
        ranged = 0.0
        sig = 0.0
        for dr in range(2):
            for dc in range(2):
                w = (a if dc else 1.0 - a) * (b if dr else 1.0 - b)
                ranged += w * old_ranges[r0 + dr, c0 + dc]
                sig = max(sig, old_sigma[r0 + dr, c0 + dc])
        tol = max(min_tol, systematic + n_sigma * np.sqrt(own2 + sig * sig))
        if abs(ranged - expected) <= tol:
            # the surface itself, on the carried ray: no pixel beside it says more (it lies off the ray)
            scale = ranged / expected
            return CONFIRMS, qx * scale, qy * scale, qz * scale
    for rr in range(max(0, row - search), min(height, row + search + 1)):
        for cc in range(max(0, col - search), min(width, col + search + 1)):
            if not old_valid[rr, cc]:
                continue
            any_valid = True
            measured = old_ranges[rr, cc]
            err = abs(measured - expected)
            # the tolerance is at least min_tol (max returns min_tol for a NaN noise term): it is worked
            # out only when a comparison with min_tol does not settle the question
            if nearer and (
                measured > expected - min_tol
                or measured > expected - _tolerance(min_tol, systematic, n_sigma, own2, old_sigma[rr, cc])
            ):
                nearer = False
            if err < best and (
                err <= min_tol or err <= _tolerance(min_tol, systematic, n_sigma, own2, old_sigma[rr, cc])
            ):
                best = err
                source = rr * width + cc
    if source >= 0:
        sr = source // width
        sc = source % width
        return (
            CONFIRMS,
            float(old_points[sr, sc, 0]),
            float(old_points[sr, sc, 1]),
            float(old_points[sr, sc, 2]),
        )
    if occlusion and any_valid and nearer:
        return NO_INFO, 0.0, 0.0, 0.0
    if occlusion and not any_valid and expected > np.sqrt(p[i, 0] ** 2 + p[i, 1] ** 2 + p[i, 2] ** 2):
        return NO_INFO, 0.0, 0.0, 0.0  # farther from there: its amplitude may have fallen below the threshold
    return CONTRADICTS, 0.0, 0.0, 0.0


def range_noise(
    amplitude: npt.NDArray[np.floating] | None, shape: tuple[int, int], scale: float, floor_m: float
) -> npt.NDArray[np.float32]:
    """Expected range noise (std, m) per pixel: ``hypot(scale / amplitude, floor_m)``.

    The phase noise of the four-bucket estimate falls as the amplitude rises (section 3.1.2):
    ``scale`` is std x amplitude at low amplitude, ``floor_m`` what remains at high amplitude.
    Zeros when no amplitude is given or ``scale`` is 0 (then only the fixed tolerance applies).
    """
    if amplitude is None or scale <= 0.0:
        return np.full(shape, floor_m if amplitude is not None else 0.0, np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.asarray(amplitude, np.float64)
        sigma = np.hypot(np.where(a > 0, scale / np.maximum(a, 1e-9), np.inf), floor_m)
    out: npt.NDArray[np.float32] = np.nan_to_num(sigma, nan=np.inf, posinf=np.inf).astype(np.float32)
    return out


class _Ring:
    """The buffered frames in preallocated arrays (slot k of each), oldest first by :meth:`slots`."""

    def __init__(self, capacity: int, height: int, width: int) -> None:
        self.capacity = capacity
        self.shape = (height, width)
        self.points = np.zeros((capacity, height, width, 3), np.float32)
        self.valid = np.zeros((capacity, height, width), np.bool_)
        self.sigma = np.zeros((capacity, height, width), np.float32)
        self.ranges = np.zeros((capacity, height, width), np.float32)
        self.poses = np.zeros((capacity, 4, 4))
        self.count = 0
        self.next = 0

    def slots(self) -> npt.NDArray[np.int64]:
        first = self.next - self.count
        return np.array([(first + j) % self.capacity for j in range(self.count)], np.int64)

    def push(
        self,
        points: npt.NDArray[np.float32],
        valid: npt.NDArray[np.bool_],
        sigma: npt.NDArray[np.float32],
        pose: Matrix,
    ) -> None:
        k = self.next
        self.points[k] = points
        self.valid[k] = valid
        self.sigma[k] = sigma
        self.ranges[k] = _ranges(self.points[k], self.valid[k])
        self.poses[k] = pose
        self.next = (k + 1) % self.capacity
        self.count = min(self.count + 1, self.capacity)


class TemporalAverage:
    """Bounded buffer of the last ``buffer_frames`` frames; :meth:`apply` filters the newest one.

    Two points agree when their ranges differ by at most ``max_disagreement_m`` or by ``noise_sigmas``
    times the expected noise of the difference, whichever is larger (``noise_scale`` and
    ``noise_floor_m`` give the noise of a point from its amplitude, :func:`range_noise`). After motion
    the two were measured at different ranges, so the uncorrected systematic error (the cyclic error,
    up to ``systematic_m`` between two ranges) is added to the noise term.
    """

    def __init__(
        self,
        buffer_frames: int,
        max_disagreement_m: float,
        min_frames: int = 3,
        *,
        noise_scale: float = 0.0,
        noise_floor_m: float = 0.0,
        noise_sigmas: float = 3.0,
        systematic_m: float = 0.0,
    ) -> None:
        self.buffer_frames = max(1, int(buffer_frames))
        self.max_disagreement_m = float(max_disagreement_m)
        self.min_frames = max(1, int(min_frames))
        self.noise_scale = float(noise_scale)
        self.noise_floor_m = float(noise_floor_m)
        self.noise_sigmas = float(noise_sigmas)
        self.systematic_m = float(systematic_m)
        self._capacity = self.buffer_frames - 1
        self._ring: _Ring | None = None

    def __len__(self) -> int:
        return 0 if self._ring is None else self._ring.count

    def reset(self) -> None:
        self._ring = None

    def apply(
        self,
        points: npt.NDArray[np.float32],
        valid: npt.NDArray[np.bool_],
        odom_from_camera: Matrix,
        camera: CameraModel,
        amplitude: npt.NDArray[np.floating] | None = None,
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
        """Push the frame, return (averaged points, validity)."""
        height, width = valid.shape
        sigma = range_noise(amplitude, (height, width), self.noise_scale, self.noise_floor_m)
        pose = np.asarray(odom_from_camera, np.float64)
        ring = self._ring
        if ring is not None and ring.shape != (height, width):
            ring = None  # another image size: the buffered frames cannot be compared pixel by pixel
        if ring is None and self._capacity > 0:
            ring = self._ring = _Ring(self._capacity, height, width)
        idx = np.flatnonzero(valid)
        p = points.reshape(-1, 3)[idx].astype(np.float64)
        p_sigma = sigma.reshape(-1)[idx].astype(np.float64)
        intr = np.array(
            [camera.fx, camera.fy, camera.cx, camera.cy, *camera.d[:2], *camera.d[2:4], camera.d[4]]
        )
        contradicted = np.zeros(idx.size, np.bool_)
        support = np.ones(idx.size, np.int32)
        in_view = np.zeros(idx.size, np.int32)  # buffered frames whose view held the point
        acc = p.copy()
        all_static = True
        buffered = 0
        if ring is not None and ring.count:
            slots = ring.slots()
            buffered = slots.size
            old_from_current = np.linalg.solve(ring.poses[slots], np.broadcast_to(pose, (slots.size, 4, 4)))
            current_from_old = np.linalg.inv(old_from_current)
            moved = ~np.all(np.isclose(old_from_current, np.eye(4), rtol=1e-5, atol=1e-9), axis=(1, 2))
            all_static = not bool(moved.any())
            _compare_all(
                p,
                p_sigma,
                np.ascontiguousarray(old_from_current[:, :3, :3]),
                np.ascontiguousarray(old_from_current[:, :3, 3]),
                np.ascontiguousarray(current_from_old[:, :3, :3]),
                np.ascontiguousarray(current_from_old[:, :3, 3]),
                moved,
                slots,
                intr,
                ring.points,
                ring.valid,
                ring.sigma,
                ring.ranges,
                self.noise_sigmas,
                self.max_disagreement_m,
                self.systematic_m,
                contradicted,
                support,
                in_view,
                acc,
            )
        if all_static:
            needed: npt.NDArray[np.int32] | int = buffered + 1
        else:
            # a point that entered the view lately can only have the confirmations of the frames that saw it
            needed = np.minimum(self.min_frames, in_view + 1)
        ok = ~contradicted & (support >= needed)
        if ring is not None:
            ring.push(points, valid, sigma, pose)
        keep = np.zeros(height * width, np.bool_)
        keep[idx[ok]] = True
        out = np.full((height * width, 3), np.nan, dtype=np.float64)
        out[idx[ok]] = acc[ok] / support[ok, None]
        return out.reshape(height, width, 3).astype(np.float32), keep.reshape(height, width)
