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
just entered the view cannot have more). Memory is bounded: the N - 1 buffered frames and the newest
live in N preallocated slots, reused as a ring.

One compiled pass per frame does the work: it stores the newest frame in its slot (points, ranges, noise,
the 2 x 2 blocks), then takes each row's valid points ``CHUNK`` at a time through every buffered frame:
one vectorised loop carries them into that frame, one looks up their 2 x 2 block records, one settles
most verdicts from those records (and adds the confirming surface to the points' sums), and the rest are
judged pixel by pixel; last it writes the output image.
:mod:`tofnav_cli.chain.average_reference` is the same filter as plain numpy, and gives the same bits.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from numba import njit

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.compiled import prange

Matrix = npt.NDArray[np.float64]
NO_INFO, CONFIRMS, CONTRADICTS, OUTSIDE = 0, 1, 2, 3  # the verdict of a buffered frame
NOISE_NONE, NOISE_FIXED, NOISE_AMPLITUDE, NOISE_GIVEN = 0, 1, 2, 3  # how a pixel's range noise is known
ROW_BLOCKS = 64  # rows are dealt to the threads in interleaved blocks: the work per row varies over the image
# the surface record of a buffered pixel (float32): its range and range noise; for the 2 x 2 block it
# starts (itself, right, below, diagonal) whether all four are valid, the other three ranges, the largest noise
RANGE, NOISE, QUAD, RIGHT, BELOW, DIAGONAL, QUAD_NOISE = 0, 1, 2, 3, 4, 5, 6
SURFACE_FIELDS = 8  # padded to 32 bytes
# A row's valid points are worked CHUNK at a time in one float64 array of fields, each field CHUNK long
# at a fixed offset: with one array and constant offsets the compiler sees that the loops' stores do not
# overlap their loads and vectorises them without run-time checks. The fields: the point, its squared
# noise, its votes (not yet contradicted, frames whose view held it, confirming frames with the current
# one) and the sum of its confirming points; projected into one buffered frame, the point in that camera,
# its image location (and that rounded down), its range there, whether it is outside that view; the
# 2 x 2 block it falls in (whether it does, its four ranges, their largest noise); whether it confirmed.
CHUNK = 64
(
    PX,
    PY,
    PZ,
    OWN2,
    ALIVE,
    IN_VIEW,
    SUPPORT,
    TX,
    TY,
    TZ,
    QX,
    QY,
    QZ,
    U,
    V,
    FLOOR_U,
    FLOOR_V,
    EXPECTED,
    OUT,
    IN_BLOCK,
    BLOCK_RANGE,
    BLOCK_RIGHT,
    BLOCK_BELOW,
    BLOCK_DIAGONAL,
    BLOCK_NOISE,
    CONFIRMED,
) = (field * CHUNK for field in range(26))
CHUNK_FIELDS = 26


class _Frame(NamedTuple):
    """The frame to filter: its points, validity and the source of its range noise (``_Noise.mode``)."""

    points: npt.NDArray[np.float32]
    valid: npt.NDArray[np.bool_]
    noise_source: npt.NDArray[np.float32]


class _Noise(NamedTuple):
    """How a pixel's range noise is known (NOISE_*) and the model of :func:`pixel_noise`."""

    mode: int
    scale: float
    floor_m: float


class _RingArrays(NamedTuple):
    """The ring's slots: points, validity and surface records (``SURFACE_FIELDS``) of the buffered frames."""

    points: npt.NDArray[np.float32]
    valid: npt.NDArray[np.bool_]
    surface: npt.NDArray[np.float32]


class _Motions(NamedTuple):
    """Per buffered frame: the 4 x 4 transforms current -> buffered camera and back, whether it moved."""

    old_from_current: npt.NDArray[np.float64]
    current_from_old: npt.NDArray[np.float64]
    moved: npt.NDArray[np.bool_]


class _Lens(NamedTuple):
    """The camera matrix K (3 x 3) and the plumb_bob distortion k1 k2 p1 p2 k3."""

    k: npt.NDArray[np.float64]
    d: npt.NDArray[np.float64]


class _Tolerance(NamedTuple):
    """Two ranges agree within ``systematic_m`` plus ``sigmas`` times the noise of their difference, at least
    ``min_m``."""

    min_m: float
    systematic_m: float
    sigmas: float


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def pixel_noise(amplitude: float, scale: float, floor_m: float) -> float:
    """``hypot(scale / amplitude, floor_m)``; infinite without a positive amplitude or for a NaN result."""
    low = scale / max(amplitude, 1e-9) if amplitude > 0 else np.inf
    sigma = math.hypot(low, floor_m)
    return np.inf if np.isnan(sigma) else sigma


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _noise_image(amplitude: npt.NDArray[np.floating], scale: float, floor_m: float) -> npt.NDArray[np.float32]:
    """:func:`pixel_noise` of every pixel, as float32."""
    height, width = amplitude.shape
    out = np.empty((height, width), np.float32)
    for r in prange(height):
        for c in range(width):
            out[r, c] = pixel_noise(np.float64(amplitude[r, c]), scale, floor_m)
    return out


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _filter_frame(
    frame: _Frame,
    noise: _Noise,
    ring: _RingArrays,
    current: int,
    slots: npt.NDArray[np.int64],
    motions: _Motions,
    lens: _Lens,
    tolerance: _Tolerance,
    min_frames: int,
    out: npt.NDArray[np.float32],
    keep: npt.NDArray[np.bool_],
) -> None:
    """Filter one frame against the buffered frames ``ring[slots[k]]`` and store it in ring slot ``current``.

    First every valid pixel goes into slot ``current``: its point, its range and its range noise
    (``noise.mode``: :func:`pixel_noise` of the amplitude ``frame.noise_source``, that noise itself,
    ``noise.floor_m`` or 0). Then, row by row, the 2 x 2 blocks of that slot (:func:`_store_quads`) and the
    verdicts of the buffered frames on the row's points, ``CHUNK`` points at a time, frame by frame in the
    order of ``slots`` (``motions`` k). A frame taken from the same pose (``motions.moved[k]`` false) sees
    every pixel: NO_INFO and OUTSIDE contradict, only the pixel itself is compared, and no systematic term
    is added. A pixel is kept when no frame contradicts and enough confirm: all of them when no frame moved,
    else ``min_frames`` (current included) or the current frame plus every frame whose view held it, when
    those are fewer. ``out`` gets the mean of the confirming points (NaN where not kept) in the current
    camera frame. Pixels are independent, so rows run in parallel, in interleaved blocks.

    The tolerance of a comparison (:func:`_tolerance`) follows the noise of both points.
    """
    # the arrays written leave their tuples before the parallel loops: numba's parfors lose the writes made
    # through a tuple's fields (reads through them are kept)
    points, valid, noise_source = frame
    ring_points, ring_valid, ring_surface = ring
    old_from_current, current_from_old, moved_frames = motions
    height, width = valid.shape
    frames = slots.shape[0]
    all_static = True
    for k in range(frames):
        if moved_frames[k]:
            all_static = False
    for r in prange(height):
        for c in range(width):
            ok = valid[r, c]
            ring_valid[current, r, c] = ok
            if ok:
                mx = points[r, c, 0]
                my = points[r, c, 1]
                mz = points[r, c, 2]
                ring_points[current, r, c, 0] = mx
                ring_points[current, r, c, 1] = my
                ring_points[current, r, c, 2] = mz
                if noise.mode == NOISE_AMPLITUDE:
                    sigma = np.float32(pixel_noise(np.float64(noise_source[r, c]), noise.scale, noise.floor_m))
                elif noise.mode == NOISE_GIVEN:
                    sigma = noise_source[r, c]
                elif noise.mode == NOISE_FIXED:
                    sigma = np.float32(noise.floor_m)
                else:
                    sigma = np.float32(0.0)
                ring_surface[current, r, c, RANGE] = np.sqrt(mx * mx + my * my + mz * mz)
                ring_surface[current, r, c, NOISE] = sigma
    blocks = min(ROW_BLOCKS, height)
    for block in prange(blocks):
        cols = np.empty(width, np.int64)
        s = np.zeros(CHUNK_FIELDS * CHUNK)
        for r in range(block, height, blocks):
            _store_quads(ring_valid, ring_surface, current, r)
            n = 0
            for c in range(width):
                keep[r, c] = False
                out[r, c, 0] = np.nan
                out[r, c, 1] = np.nan
                out[r, c, 2] = np.nan
                if valid[r, c]:
                    cols[n] = c
                    n += 1
            for first in range(0, n, CHUNK):
                m = min(CHUNK, n - first)
                for i in range(m):
                    c = cols[first + i]
                    s[PX + i] = np.float64(points[r, c, 0])
                    s[PY + i] = np.float64(points[r, c, 1])
                    s[PZ + i] = np.float64(points[r, c, 2])
                    s[TX + i] = s[PX + i]
                    s[TY + i] = s[PY + i]
                    s[TZ + i] = s[PZ + i]
                    own = np.float64(ring_surface[current, r, c, NOISE])
                    s[OWN2 + i] = own * own
                    s[ALIVE + i] = 1.0
                    s[IN_VIEW + i] = 0.0
                    s[SUPPORT + i] = 1.0
                for k in range(frames):
                    moved = moved_frames[k]
                    slot = slots[k]
                    tol = _Tolerance(tolerance.min_m, tolerance.systematic_m if moved else 0.0, tolerance.sigmas)
                    _project(s, m, old_from_current, k, lens, 1 if moved else 0, height, width)
                    if moved:
                        # the surface interpolated in the 2 x 2 block answers most points; the others are judged
                        # pixel by pixel
                        _gather_blocks(s, m, ring_surface, slot)
                        _block_agreement(s, m, tol, current_from_old, k)
                    for i in range(m):
                        if s[ALIVE + i] == 0.0 or s[CONFIRMED + i] != 0.0:
                            continue
                        if s[OUT + i] != 0.0:
                            if not moved:
                                s[ALIVE + i] = 0.0  # a frame from the same pose sees every pixel
                            continue
                        status, hit = _pixel_verdict(s, i, ring_points, ring_valid, ring_surface, slot, tol, moved)
                        _tally(s, i, status, hit, current_from_old, k)
                for i in range(m):
                    # a point that entered the view lately can only have the confirmations of the frames that saw it
                    support = s[SUPPORT + i]
                    needed = frames + 1 if all_static else min(min_frames, int(s[IN_VIEW + i]) + 1)
                    if s[ALIVE + i] != 0.0 and support >= needed:
                        c = cols[first + i]
                        keep[r, c] = True
                        out[r, c, 0] = np.float32(s[TX + i] / support)
                        out[r, c, 1] = np.float32(s[TY + i] / support)
                        out[r, c, 2] = np.float32(s[TZ + i] / support)


@njit(cache=True, nogil=True, error_model="numpy")
def _store_quads(ring_valid: npt.NDArray[np.bool_], ring_surface: npt.NDArray[np.float32], slot: int, r: int) -> None:
    """The 2 x 2 blocks whose top left pixel lies on row ``r`` of ``slot``: whether all four are valid
    (``QUAD``), their ranges and their largest noise, so that one record answers a sub-pixel look-up."""
    height = ring_valid.shape[1]
    width = ring_valid.shape[2]
    for c in range(width):
        if (
            r + 1 < height
            and c + 1 < width
            and ring_valid[slot, r, c]
            and ring_valid[slot, r, c + 1]
            and ring_valid[slot, r + 1, c]
            and ring_valid[slot, r + 1, c + 1]
        ):
            sig = 0.0
            for dr in range(2):
                for dc in range(2):
                    sig = max(sig, ring_surface[slot, r + dr, c + dc, NOISE])
            ring_surface[slot, r, c, RIGHT] = ring_surface[slot, r, c + 1, RANGE]
            ring_surface[slot, r, c, BELOW] = ring_surface[slot, r + 1, c, RANGE]
            ring_surface[slot, r, c, DIAGONAL] = ring_surface[slot, r + 1, c + 1, RANGE]
            ring_surface[slot, r, c, QUAD_NOISE] = sig
            ring_surface[slot, r, c, QUAD] = 1.0
        else:
            ring_surface[slot, r, c, QUAD] = 0.0


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _project(
    s: npt.NDArray[np.float64],
    m: int,
    old_from_current: npt.NDArray[np.float64],
    k: int,
    lens: _Lens,
    search: int,
    height: int,
    width: int,
) -> None:
    """The chunk's points (``PX`` ...) carried into a buffered camera (``old_from_current``, 4 x 4): the
    fields ``QX`` ... ``EXPECTED`` of ``s``, and ``OUT``: 1 behind that camera or with the nearest pixel off
    its image by more than ``search`` pixels. The image location has the distortion applied and means
    nothing behind the camera. The points are independent and every field of ``s`` lies at a fixed offset
    in one array, so the compiler vectorises this loop without run-time alias checks."""
    # scalars, not array reads inside the loop: the compiler cannot tell that the writes to s leave them
    r00, r01, r02 = old_from_current[k, 0, 0], old_from_current[k, 0, 1], old_from_current[k, 0, 2]
    r10, r11, r12 = old_from_current[k, 1, 0], old_from_current[k, 1, 1], old_from_current[k, 1, 2]
    r20, r21, r22 = old_from_current[k, 2, 0], old_from_current[k, 2, 1], old_from_current[k, 2, 2]
    t0, t1, t2 = old_from_current[k, 0, 3], old_from_current[k, 1, 3], old_from_current[k, 2, 3]
    fx, fy, cx, cy = lens.k[0, 0], lens.k[1, 1], lens.k[0, 2], lens.k[1, 2]
    k1, k2, p1, p2, k3 = lens.d[0], lens.d[1], lens.d[2], lens.d[3], lens.d[4]
    low_u, high_u = np.float64(-search), np.float64(width + search)
    low_v, high_v = np.float64(-search), np.float64(height + search)
    for i in range(m):
        px, py, pz = s[PX + i], s[PY + i], s[PZ + i]
        qx = r00 * px + r01 * py + r02 * pz + t0
        qy = r10 * px + r11 * py + r12 * pz + t1
        qz = r20 * px + r21 * py + r22 * pz + t2
        x = qx / qz
        y = qy / qz
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        u = fx * xd + cx
        v = fy * yd + cy
        nearest_u = np.rint(u)
        nearest_v = np.rint(v)
        s[QX + i] = qx
        s[QY + i] = qy
        s[QZ + i] = qz
        s[U + i] = u
        s[V + i] = v
        s[FLOOR_U + i] = np.floor(u)
        s[FLOOR_V + i] = np.floor(v)
        s[EXPECTED + i] = np.sqrt(qx * qx + qy * qy + qz * qz)
        # just outside the image its in-image neighbours still say something; a NaN location is outside
        inside = (nearest_u >= low_u) & (nearest_u < high_u) & (nearest_v >= low_v) & (nearest_v < high_v)
        s[OUT + i] = 0.0 if (qz > 1e-6) & inside else 1.0
        s[CONFIRMED + i] = 0.0


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _gather_blocks(s: npt.NDArray[np.float64], m: int, ring_surface: npt.NDArray[np.float32], slot: int) -> None:
    """Whether each live point of the chunk that is not ``OUT`` (:func:`_project`) falls IN_BLOCK of 2 x 2
    valid pixels of buffered frame ``slot`` (``IN_BLOCK`` 1, their ranges and largest noise copied to
    ``BLOCK_RANGE`` ... ``BLOCK_NOISE``); after motion only. Else the pixels must say (:func:`_pixel_verdict`)."""
    height = ring_surface.shape[1]
    width = ring_surface.shape[2]
    for i in range(m):
        s[IN_BLOCK + i] = 0.0
        if s[ALIVE + i] == 0.0 or s[OUT + i] != 0.0:
            continue
        floor_u = s[FLOOR_U + i]
        floor_v = s[FLOOR_V + i]
        if 0.0 <= floor_u < width and 0.0 <= floor_v < height:
            c0 = int(floor_u)
            r0 = int(floor_v)
            if ring_surface[slot, r0, c0, QUAD] != 0.0:
                s[IN_BLOCK + i] = 1.0
                s[BLOCK_RANGE + i] = ring_surface[slot, r0, c0, RANGE]
                s[BLOCK_RIGHT + i] = ring_surface[slot, r0, c0, RIGHT]
                s[BLOCK_BELOW + i] = ring_surface[slot, r0, c0, BELOW]
                s[BLOCK_DIAGONAL + i] = ring_surface[slot, r0, c0, DIAGONAL]
                s[BLOCK_NOISE + i] = ring_surface[slot, r0, c0, QUAD_NOISE]


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _block_agreement(
    s: npt.NDArray[np.float64], m: int, tol: _Tolerance, current_from_old: npt.NDArray[np.float64], k: int
) -> None:
    """For the points IN_BLOCK (:func:`_gather_blocks`): whether the range interpolated in the block
    agrees with the point's range there; if so (``CONFIRMED`` 1) that surface on the carried ray (no pixel
    beside it says more: it lies off the ray) is added to the point's total in the current camera
    (``current_from_old``, 4 x 4) and counted. One branch-free loop over every point of the chunk (the
    others compute values that are not kept), which the compiler vectorises."""
    r00, r01, r02 = current_from_old[k, 0, 0], current_from_old[k, 0, 1], current_from_old[k, 0, 2]
    r10, r11, r12 = current_from_old[k, 1, 0], current_from_old[k, 1, 1], current_from_old[k, 1, 2]
    r20, r21, r22 = current_from_old[k, 2, 0], current_from_old[k, 2, 1], current_from_old[k, 2, 2]
    t0, t1, t2 = current_from_old[k, 0, 3], current_from_old[k, 1, 3], current_from_old[k, 2, 3]
    for i in range(m):
        a = s[U + i] - s[FLOOR_U + i]
        b = s[V + i] - s[FLOOR_V + i]
        ranged = 0.0
        ranged += ((1.0 - a) * (1.0 - b)) * s[BLOCK_RANGE + i]
        ranged += (a * (1.0 - b)) * s[BLOCK_RIGHT + i]
        ranged += ((1.0 - a) * b) * s[BLOCK_BELOW + i]
        ranged += (a * b) * s[BLOCK_DIAGONAL + i]
        expected = s[EXPECTED + i]
        agree = abs(ranged - expected) <= _tolerance(tol, s[OWN2 + i], s[BLOCK_NOISE + i])
        confirmed = agree & (s[IN_BLOCK + i] != 0.0)
        scale = ranged / expected
        hx = s[QX + i] * scale
        hy = s[QY + i] * scale
        hz = s[QZ + i] * scale
        total_x = s[TX + i] + (r00 * hx + r01 * hy + r02 * hz + t0)
        total_y = s[TY + i] + (r10 * hx + r11 * hy + r12 * hz + t1)
        total_z = s[TZ + i] + (r20 * hx + r21 * hy + r22 * hz + t2)
        count = 1.0 if confirmed else 0.0
        s[TX + i] = total_x if confirmed else s[TX + i]
        s[TY + i] = total_y if confirmed else s[TY + i]
        s[TZ + i] = total_z if confirmed else s[TZ + i]
        s[IN_VIEW + i] += count
        s[SUPPORT + i] += count
        s[CONFIRMED + i] = count


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _tolerance(tol: _Tolerance, own2: float, noise: float) -> float:
    """Range tolerance of a comparison: the point's squared noise ``own2``, the buffered pixel's ``noise``."""
    sig = np.float64(noise)
    return float(max(tol.min_m, tol.systematic_m + tol.sigmas * np.sqrt(own2 + sig * sig)))


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _tally(
    s: npt.NDArray[np.float64],
    i: int,
    status: int,
    hit: tuple[float, float, float],
    current_from_old: npt.NDArray[np.float64],
    k: int,
) -> None:
    """Count the verdict of one buffered frame (:func:`_pixel_verdict`) on point ``i`` of the chunk
    (``ALIVE``, ``IN_VIEW``, ``SUPPORT``); a confirming point (``hit``, in that frame's camera) is added to
    its total in the current camera (``current_from_old``, 4 x 4)."""
    if status == CONTRADICTS:
        s[ALIVE + i] = 0.0  # dropped whatever the other frames say
        return
    s[IN_VIEW + i] += 1.0
    if status == CONFIRMS:
        s[SUPPORT + i] += 1.0
        t = current_from_old
        for j in range(3):
            s[TX + j * CHUNK + i] += t[k, j, 0] * hit[0] + t[k, j, 1] * hit[1] + t[k, j, 2] * hit[2] + t[k, j, 3]


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _pixel_verdict(
    s: npt.NDArray[np.float64],
    i: int,
    ring_points: npt.NDArray[np.float32],
    ring_valid: npt.NDArray[np.bool_],
    ring_surface: npt.NDArray[np.float32],
    slot: int,
    tol: _Tolerance,
    moved: bool,
) -> tuple[int, tuple[float, float, float]]:
    """The verdict of buffered frame ``slot`` on point ``i`` of the chunk (projected: :func:`_project`) that
    the 2 x 2 block did not confirm, from the pixel nearest to its projection and (after motion) its 8
    neighbours: the closest range that agrees confirms (with that pixel's point); none agreeing, NO_INFO
    when every valid pixel there lies nearer (the point is occluded from there) or none is valid while the
    point lies farther from that camera than from the current one, else CONTRADICTS (a frame from the same
    pose sees every pixel: no NO_INFO)."""
    height = ring_valid.shape[1]
    width = ring_valid.shape[2]
    search = 1 if moved else 0
    min_tol = tol.min_m
    own2 = s[OWN2 + i]
    expected = s[EXPECTED + i]
    col = int(np.rint(s[U + i]))
    row = int(np.rint(s[V + i]))
    best = np.inf
    source_r = -1  # the confirming pixel
    source_c = -1
    nearer = True
    any_valid = False
    for rr in range(max(0, row - search), min(height, row + search + 1)):
        for cc in range(max(0, col - search), min(width, col + search + 1)):
            if not ring_valid[slot, rr, cc]:
                continue
            any_valid = True
            measured = ring_surface[slot, rr, cc, RANGE]
            err = abs(measured - expected)
            # the tolerance is at least min_tol (max returns min_tol for a NaN noise term): it is worked
            # out only when a comparison with min_tol does not settle the question, once per pixel
            limit = -1.0
            if nearer:
                if measured > expected - min_tol:
                    nearer = False
                else:
                    limit = _tolerance(tol, own2, ring_surface[slot, rr, cc, NOISE])
                    nearer = not measured > expected - limit
            if err < best:
                if err <= min_tol:
                    best = err
                    source_r = rr
                    source_c = cc
                else:
                    if limit < 0.0:
                        limit = _tolerance(tol, own2, ring_surface[slot, rr, cc, NOISE])
                    if err <= limit:
                        best = err
                        source_r = rr
                        source_c = cc
    if source_r >= 0:
        # element by element: a view of the pixel would count references on every call
        hx = float(ring_points[slot, source_r, source_c, 0])
        hy = float(ring_points[slot, source_r, source_c, 1])
        hz = float(ring_points[slot, source_r, source_c, 2])
        return CONFIRMS, (hx, hy, hz)
    nothing = (0.0, 0.0, 0.0)
    px, py, pz = s[PX + i], s[PY + i], s[PZ + i]
    if moved and any_valid and nearer:
        return NO_INFO, nothing
    if moved and not any_valid and expected > np.sqrt(px**2 + py**2 + pz**2):
        return NO_INFO, nothing  # farther from there: its amplitude may have fallen below the threshold
    return CONTRADICTS, nothing


def range_noise(
    amplitude: npt.NDArray[np.floating] | None, shape: tuple[int, int], scale: float, floor_m: float
) -> npt.NDArray[np.float32]:
    """Expected range noise (std, m) per pixel: ``hypot(scale / amplitude, floor_m)``.

    The phase noise of the four-bucket estimate falls as the amplitude rises (section 3.1.2):
    ``scale`` is std x amplitude at low amplitude, ``floor_m`` what remains at high amplitude; infinite
    where the amplitude is not positive. Zeros when no amplitude is given, ``floor_m`` when ``scale`` is
    0 (then only the fixed tolerance applies).
    """
    if amplitude is None or scale <= 0.0:
        return np.full(shape, floor_m if amplitude is not None else 0.0, np.float32)
    return _noise_image(_float_array(amplitude), float(scale), float(floor_m))


def _float_array(values: npt.NDArray[np.floating]) -> npt.NDArray[np.floating]:
    """``values`` as a contiguous float32 or float64 array (the kernels read either as float64, exactly)."""
    a = np.ascontiguousarray(values)
    if a.dtype not in (np.float32, np.float64):
        a = a.astype(np.float64)
    return a


class _Ring:
    """The buffered frames in preallocated arrays (slot k of each), oldest first by :meth:`slots`.

    One slot more than the frames it keeps: the frame being filtered is written into the free slot while
    the others are compared with it, then :meth:`advance` makes it the newest buffered frame.
    """

    def __init__(self, capacity: int, height: int, width: int) -> None:
        self.capacity = capacity
        self.shape = (height, width)
        slots = capacity + 1
        self.points = np.zeros((slots, height, width, 3), np.float32)
        self.valid = np.zeros((slots, height, width), np.bool_)
        self.surface = np.zeros((slots, height, width, SURFACE_FIELDS), np.float32)
        self.poses = np.zeros((slots, 4, 4))
        self.count = 0
        self.next = 0  # the free slot

    def slots(self) -> npt.NDArray[np.int64]:
        first = self.next - self.count
        return np.array([(first + j) % (self.capacity + 1) for j in range(self.count)], np.int64)

    def advance(self, pose: Matrix) -> None:
        self.poses[self.next] = pose
        self.next = (self.next + 1) % (self.capacity + 1)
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
        """Push the frame, return (averaged points, validity). The points are read as float32."""
        height, width = valid.shape
        points = np.ascontiguousarray(points, np.float32)
        valid = np.ascontiguousarray(valid, np.bool_)
        if self._capacity <= 0:
            # nothing buffered: every valid point is its own mean
            return np.where(valid[..., None], points, np.nan).astype(np.float32), valid.copy()
        pose = np.asarray(odom_from_camera, np.float64)
        ring = self._ring
        if ring is None or ring.shape != (height, width):
            # (another image size: the buffered frames cannot be compared pixel by pixel)
            ring = self._ring = _Ring(self._capacity, height, width)
        # one compiled signature: a float32 amplitude is read as it is, any other type gives its noise first
        noise_mode, noise_source = NOISE_NONE, np.zeros((1, 1), np.float32)
        if amplitude is not None and self.noise_scale <= 0.0:
            noise_mode = NOISE_FIXED
        elif amplitude is not None:
            amplitude = np.asarray(amplitude)
            if amplitude.shape != (height, width):
                raise ValueError(f"amplitude image {amplitude.shape} does not match the points {(height, width)}")
            if amplitude.dtype == np.float32:
                noise_mode, noise_source = NOISE_AMPLITUDE, np.ascontiguousarray(amplitude)
            else:
                noise_mode = NOISE_GIVEN
                noise_source = range_noise(amplitude, (height, width), self.noise_scale, self.noise_floor_m)
        slots = ring.slots()
        old_from_current = np.asarray(
            np.linalg.solve(ring.poses[slots], np.broadcast_to(pose, (slots.size, 4, 4))), np.float64
        )
        # np.isclose(old_from_current, I, rtol=1e-5, atol=1e-9) for finite values; NaN is not close
        close = np.abs(old_from_current - _EYE) <= 1e-9 + 1e-5 * _EYE
        current_from_old = np.asarray(np.linalg.inv(old_from_current), np.float64)
        motions = _Motions(old_from_current, current_from_old, ~np.all(close, axis=(1, 2)))
        out = np.empty((height, width, 3), np.float32)
        keep = np.empty((height, width), np.bool_)
        _filter_frame(
            _Frame(points, valid, noise_source),
            _Noise(noise_mode, self.noise_scale, self.noise_floor_m),
            _RingArrays(ring.points, ring.valid, ring.surface),
            ring.next,
            slots,
            motions,
            _Lens(camera.k, camera.d),
            _Tolerance(self.max_disagreement_m, self.systematic_m, self.noise_sigmas),
            self.min_frames,
            out,
            keep,
        )
        ring.advance(pose)
        return out, keep


_EYE = np.eye(4)
