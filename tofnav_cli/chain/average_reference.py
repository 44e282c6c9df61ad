"""The temporal average of one frame (section 3.2.2, following the motion) as plain numpy expressions.

This is the definition that the compiled pass of :mod:`tofnav_cli.chain.average` implements, written
over all pixels at once and one buffered frame after the other, without its speed-ups (ring slots,
2 x 2 block records, row blocks, early exits). Both give the same bits: the operations are the same and
in the same order (ranges in float32 from the float32 points, projections, tolerances and sums in
float64, the mean rounded to float32 once).

For every valid pixel ``p`` of the newest frame and every buffered frame (oldest first):

1. ``p`` is carried into that frame's camera (current camera -> odom -> buffered camera) and projected
   into its image, distortion applied. Behind that camera, or with the nearest pixel more than
   ``search`` pixels off its image, the frame's view did not hold the point: OUTSIDE. ``search`` is 1
   after motion, 0 for a frame taken from the same pose.
2. After motion, when the 2 x 2 pixels around the projection are all valid, their ranges interpolated
   bilinearly give the surface on the carried ray; within the tolerance it CONFIRMS, with the point of
   that range on the ray.
3. Otherwise the nearest pixel and (after motion) its 8 neighbours decide: the valid pixel whose range
   agrees best CONFIRMS, with its own point; with none agreeing, the frame has NO_INFO when every valid
   pixel there lies nearer than the point (occluded from there) or none is valid while the point lies
   farther from that camera than from the current one (its amplitude may have fallen below the
   threshold); else it CONTRADICTS.
4. A frame taken from the same pose sees every pixel: OUTSIDE and NO_INFO contradict there.

The tolerance of a comparison is ``systematic_m`` (after motion only) plus ``noise_sigmas`` times the
noise of the difference (the two pixels' range noise, from their amplitudes), at least
``max_disagreement_m``. A pixel is kept when no frame contradicts and enough frames confirm (the current
one included): all of them when no frame moved (the thesis filter), else ``min_frames`` or, when fewer,
the current frame plus every frame whose view held the point. Its value is the mean of the current
point and the confirming points, in the current camera frame.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel

Matrix = npt.NDArray[np.float64]
Vector = npt.NDArray[np.float64]
CONFIRMS, NO_INFO, CONTRADICTS, OUTSIDE = 1, 0, 2, 3  # the verdict of a buffered frame on a point


@dataclass(frozen=True)
class AverageParameters:
    """The filter's settings, as in ``[average_filter]`` of the configuration."""

    max_disagreement_m: float
    min_frames: int = 3
    noise_scale: float = 0.0
    noise_floor_m: float = 0.0
    noise_sigmas: float = 3.0
    systematic_m: float = 0.0


@dataclass(frozen=True)
class Frame:
    """One frame as the filter keeps it: its points, validity, range noise and odom -> camera pose."""

    points: npt.NDArray[np.float32]
    valid: npt.NDArray[np.bool_]
    noise: npt.NDArray[np.float32]
    odom_from_camera: Matrix

    @property
    def ranges(self) -> npt.NDArray[np.float32]:
        p = self.points
        with np.errstate(invalid="ignore", over="ignore"):
            r: npt.NDArray[np.float32] = np.sqrt(p[..., 0] * p[..., 0] + p[..., 1] * p[..., 1] + p[..., 2] * p[..., 2])
        return r


@dataclass(frozen=True)
class Averaged:
    """One frame's temporal average, with the counts that decided each valid pixel."""

    points: npt.NDArray[np.float32]  # the mean, NaN where not kept
    keep: npt.NDArray[np.bool_]
    support: npt.NDArray[np.int64]  # confirming frames, the current one included
    in_view: npt.NDArray[np.int64]  # buffered frames whose view held the point


def frame_noise(
    amplitude: npt.NDArray[np.floating] | None, shape: tuple[int, int], params: AverageParameters
) -> npt.NDArray[np.float32]:
    """Range noise (std, m) per pixel: ``hypot(noise_scale / amplitude, noise_floor_m)``, infinite without a
    positive amplitude; ``noise_floor_m`` when ``noise_scale`` is not positive, 0 without an amplitude."""
    if amplitude is None:
        return np.zeros(shape, np.float32)
    if params.noise_scale <= 0.0:
        return np.full(shape, params.noise_floor_m, np.float32)
    a = np.asarray(amplitude, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        low = np.where(a > 0, params.noise_scale / np.maximum(a, 1e-9), np.inf)
        sigma = np.hypot(low, params.noise_floor_m)
    return np.where(np.isnan(sigma), np.inf, sigma).astype(np.float32)


def average_frame(
    current: Frame, buffered: Sequence[Frame], camera: CameraModel, params: AverageParameters
) -> Averaged:
    """The temporal average of ``current`` against the ``buffered`` frames (oldest first)."""
    rows, cols = np.nonzero(current.valid)
    p = current.points[rows, cols].astype(np.float64)
    own = current.noise[rows, cols].astype(np.float64)
    own2 = own * own
    total = p.copy()
    support = np.ones(rows.size, np.int64)
    in_view = np.zeros(rows.size, np.int64)
    alive = np.ones(rows.size, np.bool_)
    pose = np.asarray(current.odom_from_camera, np.float64)
    all_static = True
    for frame in buffered:
        old_from_current = np.asarray(np.linalg.solve(frame.odom_from_camera, pose), np.float64)
        moved = not np.all(np.abs(old_from_current - np.eye(4)) <= 1e-9 + 1e-5 * np.eye(4))
        all_static &= not moved
        verdict, hit = _verdicts(p, own2, frame, old_from_current, moved, camera, params)
        if not moved:
            verdict[(verdict == NO_INFO) | (verdict == OUTSIDE)] = CONTRADICTS
        alive &= verdict != CONTRADICTS
        in_view += verdict != OUTSIDE
        confirms = verdict == CONFIRMS
        support += confirms
        current_from_old = np.asarray(np.linalg.inv(old_from_current), np.float64)
        total[confirms] += _rigid(current_from_old, hit[confirms])
    needed = len(buffered) + 1 if all_static else np.minimum(params.min_frames, in_view + 1)
    kept = alive & (support >= needed)
    shape = current.valid.shape
    out = np.full((*shape, 3), np.nan, np.float32)
    out[rows[kept], cols[kept]] = (total[kept] / support[kept, None]).astype(np.float32)
    keep = np.zeros(shape, np.bool_)
    keep[rows[kept], cols[kept]] = True
    return Averaged(out, keep, _image(support, rows, cols, shape), _image(in_view, rows, cols, shape))


def _verdicts(
    p: Matrix,
    own2: Vector,
    frame: Frame,
    old_from_current: Matrix,
    moved: bool,
    camera: CameraModel,
    params: AverageParameters,
) -> tuple[npt.NDArray[np.int64], Matrix]:
    """The verdict of ``frame`` on each point ``p`` (current camera) and, where it confirms, the
    confirming point in that frame's camera."""
    height, width = frame.valid.shape
    search = 1 if moved else 0
    q = _rigid(old_from_current, p)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        u, v = camera.project(q)
        expected = np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2])
        col, row = np.rint(u), np.rint(v)
        inside = (q[:, 2] > 1e-6) & (col >= -search) & (col < width + search) & (row >= -search)
        inside &= row < height + search
    verdict = np.full(p.shape[0], OUTSIDE, np.int64)
    hit = np.zeros_like(p)
    pending = inside.copy()
    ranges = frame.ranges
    if moved:
        c0, r0 = np.floor(u[inside]).astype(np.int64), np.floor(v[inside]).astype(np.int64)
        in_block = _full_blocks(frame.valid)[np.clip(r0, 0, height - 1), np.clip(c0, 0, width - 1)]
        in_block &= (c0 >= 0) & (c0 < width) & (r0 >= 0) & (r0 < height)
        r0, c0 = np.clip(r0, 0, height - 2), np.clip(c0, 0, width - 2)
        a, b = u[inside] - c0, v[inside] - r0
        block = np.s_[r0, c0], np.s_[r0, c0 + 1], np.s_[r0 + 1, c0], np.s_[r0 + 1, c0 + 1]
        weights = (1.0 - a) * (1.0 - b), a * (1.0 - b), (1.0 - a) * b, a * b
        surface = np.zeros(r0.size)
        for w, at in zip(weights, block, strict=True):
            surface += w * ranges[at].astype(np.float64)
        sig = np.maximum.reduce([frame.noise[at] for at in block]).astype(np.float64)
        tol = _tolerance(own2[inside], sig, moved, params)
        agree = in_block & (np.abs(surface - expected[inside]) <= tol)
        where = np.flatnonzero(inside)[agree]
        verdict[where] = CONFIRMS
        hit[where] = q[where] * (surface[agree] / expected[where])[:, None]
        pending[where] = False
    i = np.flatnonzero(pending)
    # the window around the nearest pixel, row by row: the first of equally good pixels confirms
    dr, dc = (offsets.ravel() for offsets in np.mgrid[-search : search + 1, -search : search + 1])
    rr = row[i].astype(np.int64)[:, None] + dr
    cc = col[i].astype(np.int64)[:, None] + dc
    in_image = (rr >= 0) & (rr < height) & (cc >= 0) & (cc < width)
    rr, cc = np.clip(rr, 0, height - 1), np.clip(cc, 0, width - 1)
    seen = in_image & frame.valid[rr, cc]
    measured = ranges[rr, cc].astype(np.float64)
    tol = _tolerance(own2[i, None], frame.noise[rr, cc].astype(np.float64), moved, params)
    err = np.abs(measured - expected[i, None])
    candidate = np.where(seen & (err <= tol), err, np.inf)
    best = np.argmin(candidate, axis=1)
    confirms = candidate[np.arange(i.size), best] < np.inf
    nearer = np.all(~seen | ~(measured > expected[i, None] - tol), axis=1)
    farther = expected[i] > np.sqrt(p[i, 0] ** 2 + p[i, 1] ** 2 + p[i, 2] ** 2)
    any_seen = seen.any(axis=1)
    no_info = moved & ((any_seen & nearer) | (~any_seen & farther))
    verdict[i] = np.where(confirms, CONFIRMS, np.where(no_info, NO_INFO, CONTRADICTS))
    source = i[confirms]
    hit[source] = frame.points[rr[confirms, best[confirms]], cc[confirms, best[confirms]]].astype(np.float64)
    return verdict, hit


def _rigid(m: Matrix, points: Matrix) -> Matrix:
    """``m`` (4 x 4) applied to the N x 3 ``points``, each coordinate summed in the order x, y, z, t."""
    out: Matrix = points[:, 0:1] * m[:3, 0] + points[:, 1:2] * m[:3, 1] + points[:, 2:3] * m[:3, 2] + m[:3, 3]
    return out


def _tolerance(own2: Vector, noise: Vector, moved: bool, params: AverageParameters) -> Vector:
    """Largest range difference two points may have and agree (fmax: an undefined noise term,
    0 sigmas of an infinite noise, leaves the fixed tolerance)."""
    systematic = params.systematic_m if moved else 0.0
    with np.errstate(invalid="ignore"):
        spread = systematic + params.noise_sigmas * np.sqrt(own2 + noise * noise)
    tol: Vector = np.fmax(params.max_disagreement_m, spread)
    return tol


def _full_blocks(valid: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """Whether the 2 x 2 pixels starting at each pixel (right, below, diagonal) are all valid."""
    full = np.zeros_like(valid)
    full[:-1, :-1] = valid[:-1, :-1] & valid[:-1, 1:] & valid[1:, :-1] & valid[1:, 1:]
    return full


def _image(
    values: npt.NDArray[np.int64], rows: npt.NDArray[np.intp], cols: npt.NDArray[np.intp], shape: tuple[int, int]
) -> npt.NDArray[np.int64]:
    image = np.zeros(shape, np.int64)
    image[rows, cols] = values
    return image


class ReferenceAverage:
    """The last ``buffer_frames - 1`` frames and :func:`average_frame` of each new one against them."""

    def __init__(self, buffer_frames: int, params: AverageParameters) -> None:
        self.params = params
        self.frames: deque[Frame] = deque(maxlen=max(0, buffer_frames - 1))

    def apply(
        self,
        points: npt.NDArray[np.float32],
        valid: npt.NDArray[np.bool_],
        odom_from_camera: Matrix,
        camera: CameraModel,
        amplitude: npt.NDArray[np.floating] | None = None,
    ) -> Averaged:
        valid = np.asarray(valid, np.bool_)
        noise = frame_noise(amplitude, valid.shape, self.params)
        frame = Frame(np.asarray(points, np.float32), valid, noise, np.asarray(odom_from_camera, np.float64))
        if self.frames and self.frames[0].valid.shape != valid.shape:
            self.frames.clear()  # another image size: the buffered frames cannot be compared pixel by pixel
        result = average_frame(frame, list(self.frames), camera, params=self.params)
        self.frames.append(frame)
        return result
