"""Hole detection (section 3.3.1) and, beyond the thesis, missing ground anywhere in the field of view.

Thesis zones: three boxes ahead of the robot (left / centre / right, 0.6 m wide) where the ground must
be seen; a zone with fewer than ``min_points`` ground points (after the 0.02 m voxel grid) is a hole.
The thesis gives the boxes in the camera frame of Teo (x +-0.9 m, y -0.05 .. 0.05 m, z 0.8 .. 1.0 m).
tofnav states them in base_footprint: y bands of ``zone_width_m`` (left = +y), and an x band where
the ground lies at camera depth z 0.8 .. 1.0 m on the camera's centre line for the mounting in use
(0.28 .. 0.51 m for Teo's default mounting). The thesis y band is dropped: with Teo's mounting, ground
at depth 0.8 .. 1.0 m lies at camera y -0.09 .. -0.21 m, outside the band. A zone only partly in the
field of view is checked when enough of its ground is in view (``zone_min_expected``), and a zone hidden
by an object in front of it is occluded, not a hole.

Missing ground: every pixel's ray is cut with the ground plane of base_footprint (the known mounting),
giving the range at which the ground should have been seen. A pixel is evidence of a hole when its
return lies below the ground (it sees into the hole), or when it has no return although ground nearer and
farther along the same image column was seen (so range, light and saturation do not explain the gap)
and no object is within
``edge_margin_px`` of it. Returns above the ground occlude: occluded ground is not a hole. Evidence is
gathered per ground cell; a cell whose expected pixels are mostly evidence is a hole cell.

Far missing ground (beyond ``check_range_m``): far ground is often darker than the amplitude threshold,
so only the raw range counts there: a return clearly farther than the ground along its ray (margin and
noise from its amplitude), in an image-connected group, saw below the ground plane.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from numba import njit
from scipy import ndimage

import tofnav_cli.core.compiled  # noqa: F401  (a compilation at run time says so)
from tofnav_cli.chain.average import pixel_noise
from tofnav_cli.chain.voxel import packed_keys, voxel_keys
from tofnav_cli.io.labels import Label

Matrix = npt.NDArray[np.float64]
ZONE_NAMES = ("left", "centre", "right")
MAX_ZONE_TABLE = 1 << 22  # largest occupancy table of a zone's cells; wider extents are counted by sorting


@dataclass
class Zone:
    name: str
    x: tuple[float, float]
    y: tuple[float, float]
    ground_points: int = 0
    expected_voxels: int = 0
    occluded: bool = False
    checked: bool = False
    hole: bool = False


@dataclass
class HoleResult:
    zones: list[Zone]
    cells_xy: npt.NDArray[np.float64]  # K x 2 centres of hole cells in base_footprint
    cell_m: float
    evidence: npt.NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), np.bool_))

    @property
    def counts(self) -> dict[str, int]:
        return {z.name: int(z.hole) for z in self.zones}


@dataclass
class GroundModel:
    """Where each pixel's ray meets the ground plane z = 0 of base_footprint (NaN: it does not)."""

    expected_xy: npt.NDArray[np.float64]  # H x W x 2
    expected_range: npt.NDArray[np.float64]  # H x W, metres along the ray
    # per zone (x0, x1, y0, y1, leaf): the flat indices of the pixels whose ground lies in it, its cells
    zone_cache: dict[tuple[float, ...], tuple[npt.NDArray[np.intp], int]] = field(default_factory=dict)
    cell_cache: dict[float, CellTable] = field(default_factory=dict)

    def cells(self, cell_m: float) -> CellTable:
        """The ground cells of ``cell_m`` under the pixels (computed once per cell size)."""
        if cell_m not in self.cell_cache:
            self.cell_cache[cell_m] = _cell_table(self, cell_m)
        return self.cell_cache[cell_m]


@dataclass
class CellTable:
    """Ground cells (``cell_m``) of a ground model: each pixel's cell in a dense grid from ``low``."""

    keys: npt.NDArray[np.int64]  # H x W x 2 floor(expected_xy / cell_m), valid where ``flat >= 0``
    flat: npt.NDArray[np.intp]  # H x W index into the grid, -1 where the ray misses the ground
    low: npt.NDArray[np.int64]  # (2,) smallest cell
    shape: tuple[int, int]
    total: npt.NDArray[np.int64]  # grid shape, pixels per cell


def _cell_table(model: GroundModel, cell_m: float) -> CellTable:
    expected = np.isfinite(model.expected_range)
    keys = np.zeros(model.expected_xy.shape, np.int64)
    keys[expected] = np.floor(model.expected_xy[expected] / cell_m).astype(np.int64)
    flat = np.full(expected.shape, -1, np.intp)
    if not expected.any():
        return CellTable(keys, flat, np.zeros(2, np.int64), (0, 0), np.zeros((0, 0), np.int64))
    sel = keys[expected]
    low = sel.min(axis=0)
    shape = sel.max(axis=0) - low + 1
    flat[expected] = (sel[:, 0] - low[0]) * shape[1] + (sel[:, 1] - low[1])
    size = int(shape[0] * shape[1])
    total = np.bincount(flat[expected], minlength=size).reshape(shape)
    return CellTable(keys, flat, low, (int(shape[0]), int(shape[1])), total)


def ground_model(rays_camera: npt.NDArray[np.float64], base_from_camera: Matrix, max_range_m: float) -> GroundModel:
    """Intersect unit camera rays (H x W x 3) with the ground plane, within ``max_range_m`` of the camera."""
    rot = base_from_camera[:3, :3]
    origin = base_from_camera[:3, 3]
    d = rays_camera @ rot.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d[..., 2] < -1e-9, -origin[2] / d[..., 2], np.nan)
    t = np.where(t <= max_range_m, t, np.nan)
    xy = origin[:2] + d[..., :2] * t[..., None]
    return GroundModel(expected_xy=xy, expected_range=t)


def thesis_zone_x(zone_z_m: list[float], base_from_camera: Matrix) -> tuple[float, float]:
    """Base-frame x band of the ground seen at camera depth zone_z_m on the camera's centre line."""
    rot = base_from_camera[:3, :3]
    origin = base_from_camera[:3, 3]
    axis = rot[:, 2]  # optical axis in base
    heading = np.array([axis[0], axis[1], 0.0])
    heading /= max(float(np.linalg.norm(heading)), 1e-12)
    out = []
    for depth in zone_z_m:
        # ground point g = origin + s * heading - origin_z * up: its camera depth is axis . (g - origin)
        s = (depth + origin[2] * axis[2]) / max(float(axis @ heading), 1e-9)
        out.append(float(origin[0] + s * heading[0]))
    return min(out), max(out)


def make_zones(zone_x: tuple[float, float], width: float) -> list[Zone]:
    half = width / 2.0
    return [
        Zone("left", zone_x, (half, 3 * half)),
        Zone("centre", zone_x, (-half, half)),
        Zone("right", zone_x, (-3 * half, -half)),
    ]


def _in_zone(xy: npt.NDArray[np.float64], zone: Zone) -> npt.NDArray[np.bool_]:
    with np.errstate(invalid="ignore"):
        inside: npt.NDArray[np.bool_] = (
            (xy[..., 0] >= zone.x[0]) & (xy[..., 0] < zone.x[1]) & (xy[..., 1] >= zone.y[0]) & (xy[..., 1] < zone.y[1])
        )
    return inside


def check_zones(
    zones: list[Zone],
    base_points: npt.NDArray[np.float64],
    labels: npt.NDArray[np.uint8],
    model: GroundModel | None,
    leaf: float,
    min_points: int,
    min_expected: int,
    max_occluded: float,
    blocking: npt.NDArray[np.bool_] | None = None,
) -> None:
    """The thesis test per zone: ground voxels (``leaf``) in the zone below ``min_points`` is a hole.

    ``blocking`` (H x W): pixels that saw no ground through no fault of the ground: without a range
    because a near, bright surface saturated them, or ground too dim for the amplitude filter
    (:func:`dim_ground_pixels`); they block the zone's view like an object above the ground (a hole
    returns less light, not more, and a dim return from it lies below the plane).
    """
    if not zones:
        return
    bounds = np.array([(*z.x, *z.y) for z in zones], np.float64)
    points = base_points.reshape(-1, 3)
    counts, members, starts = _zone_ground_cells(
        points, np.ascontiguousarray(labels).reshape(-1), bounds, float(leaf), MAX_ZONE_TABLE
    )
    flat_labels = labels.reshape(-1)
    for k, zone in enumerate(zones):
        if counts[k] < 0:  # cell extents too wide for a table: count the rows as numpy does
            zone.ground_points = _count_cells(voxel_keys(points[members[starts[k] : starts[k + 1]]], leaf))
        else:
            zone.ground_points = int(counts[k])
        if model is None:
            zone.checked = True
            zone.hole = zone.ground_points < min_points
            continue
        key = (*zone.x, *zone.y, leaf)
        if key not in model.zone_cache:
            inside = _in_zone(model.expected_xy, zone)
            exp_xy = model.expected_xy[inside]
            count = _count_cells(np.floor(exp_xy / leaf).astype(np.int64)) if exp_xy.size else 0
            model.zone_cache[key] = (np.flatnonzero(inside), count)
        expected, zone.expected_voxels = model.zone_cache[key]
        seen = flat_labels[expected]
        over = (seen == Label.OBSTACLE) | (seen == Label.OVERHEAD)
        if blocking is not None:
            over |= blocking.reshape(-1)[expected]
        blocked = int(np.count_nonzero(over))
        zone.occluded = bool(expected.size > 0 and blocked / max(expected.size, 1) > max_occluded)
        zone.checked = zone.expected_voxels >= min_expected and not zone.occluded
        zone.hole = zone.checked and zone.ground_points < min_points


@njit(cache=True, nogil=True)
def _zone_ground_cells(
    points: npt.NDArray[np.floating],
    labels: npt.NDArray[np.uint8],
    bounds: npt.NDArray[np.float64],
    leaf: float,
    max_table: int,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Distinct ``leaf`` cells of the ground points in each zone (x0 <= x < x1, y0 <= y < y1).

    Returns the counts (-1 where the cells span more than ``max_table``), and the members of each zone
    (point indices, zone k at ``members[starts[k]:starts[k + 1]]``).
    """
    n_zones = bounds.shape[0]
    n = points.shape[0]
    x_low, x_high = bounds[:, 0].min(), bounds[:, 1].max()
    y_low, y_high = bounds[:, 2].min(), bounds[:, 3].max()
    near = np.empty(n, np.int64)  # ground points within the box around all zones: most points are not
    n_near = 0
    for i in range(n):
        if labels[i] == Label.GROUND:
            x = points[i, 0]
            y = points[i, 1]
            if x >= x_low and x < x_high and y >= y_low and y < y_high:
                near[n_near] = i
                n_near += 1
    per_zone = np.zeros(n_zones, np.int64)
    for j in range(n_near):
        x = points[near[j], 0]
        y = points[near[j], 1]
        for k in range(n_zones):
            if x >= bounds[k, 0] and x < bounds[k, 1] and y >= bounds[k, 2] and y < bounds[k, 3]:
                per_zone[k] += 1
    starts = np.zeros(n_zones + 1, np.int64)
    for k in range(n_zones):
        starts[k + 1] = starts[k] + per_zone[k]
    members = np.empty(starts[n_zones], np.int64)
    fill = starts[:n_zones].copy()
    for j in range(n_near):
        x = points[near[j], 0]
        y = points[near[j], 1]
        for k in range(n_zones):
            if x >= bounds[k, 0] and x < bounds[k, 1] and y >= bounds[k, 2] and y < bounds[k, 3]:
                members[fill[k]] = near[j]
                fill[k] += 1
    counts = np.zeros(n_zones, np.int64)
    for k in range(n_zones):
        m = per_zone[k]
        if m == 0:
            continue
        cells = np.empty((m, 3), np.int64)
        finite = True
        for j in range(m):
            for d in range(3):
                v = np.floor(np.float64(points[members[starts[k] + j], d]) / leaf)
                if not np.isfinite(v) or abs(v) > 2.0**61:
                    finite = False
                    v = 0.0
                cells[j, d] = np.int64(v)
        if not finite:
            counts[k] = -1
            continue
        low = cells[0].copy()
        high = cells[0].copy()
        for j in range(1, m):
            for d in range(3):
                low[d] = min(low[d], cells[j, d])
                high[d] = max(high[d], cells[j, d])
        volume = 1.0
        for d in range(3):
            volume *= float(high[d] - low[d] + 1)
        if volume > max_table:
            counts[k] = -1
            continue
        ny = high[1] - low[1] + 1
        nz = high[2] - low[2] + 1
        table = np.zeros(int(volume), np.bool_)
        distinct = 0
        for j in range(m):
            at = ((cells[j, 0] - low[0]) * ny + (cells[j, 1] - low[1])) * nz + (cells[j, 2] - low[2])
            if not table[at]:
                table[at] = True
                distinct += 1
        counts[k] = distinct
    return counts, members, starts


def _count_cells(cells: npt.NDArray[np.int64]) -> int:
    """Distinct rows of integer cells."""
    key = packed_keys(cells)
    return int(np.unique(cells, axis=0).shape[0] if key is None else np.unique(key).size)


def missing_ground_evidence(
    labels: npt.NDArray[np.uint8],
    model: GroundModel,
    edge_margin_px: int,
    usable_gap: npt.NDArray[np.bool_] | None = None,
) -> npt.NDArray[np.bool_]:
    """Pixels whose ray should have met the ground and saw into a hole, or saw nothing where it should.

    ``usable_gap``: the pixels without a label that may count (those with no return, or whose raw
    return lies beyond the expected ground); a pixel that the filters removed is not evidence.
    """
    usable = np.ones(labels.shape, np.bool_) if usable_gap is None else np.ascontiguousarray(usable_gap)
    out: npt.NDArray[np.bool_] = _near_evidence(
        np.ascontiguousarray(labels), np.ascontiguousarray(model.expected_range), usable, max(int(edge_margin_px), 0)
    )
    return out


@njit(cache=True, nogil=True)
def _near_evidence(
    labels: npt.NDArray[np.uint8],
    expected_range: npt.NDArray[np.float64],
    usable: npt.NDArray[np.bool_],
    margin: int,
) -> npt.NDArray[np.bool_]:
    """:func:`missing_ground_evidence` in one pass per image axis (square dilation of the objects by
    ``margin`` clipped at the border, column extents of the seen ground, the pixel tests)."""
    height, width = labels.shape
    across = np.zeros((height, width), np.bool_)  # objects dilated along the rows
    far_ground = np.full(width, -np.inf)
    near_ground = np.full(width, np.inf)
    for r in range(height):
        last = -(1 << 30)  # column of the latest object at or left of c + margin
        for c in range(min(margin, width - 1) + 1):
            if labels[r, c] == Label.OBSTACLE or labels[r, c] == Label.OVERHEAD:
                last = c
        for c in range(width):
            ahead = c + margin
            if ahead < width and (labels[r, ahead] == Label.OBSTACLE or labels[r, ahead] == Label.OVERHEAD):
                last = ahead
            across[r, c] = last >= c - margin
            e = expected_range[r, c]
            if labels[r, c] == Label.GROUND and np.isfinite(e):
                far_ground[c] = max(far_ground[c], e)
                near_ground[c] = min(near_ground[c], e)
    out = np.zeros((height, width), np.bool_)
    for c in range(width):
        last = -(1 << 30)
        for r in range(min(margin, height - 1) + 1):
            if across[r, c]:
                last = r
        for r in range(height):
            ahead = r + margin
            if ahead < height and across[ahead, c]:
                last = ahead
            e = expected_range[r, c]
            if not np.isfinite(e):
                continue
            if labels[r, c] == Label.HOLE:
                out[r, c] = True
            elif labels[r, c] == Label.NONE and usable[r, c] and e < far_ground[c] and e > near_ground[c]:
                out[r, c] = last < r - margin
    return out


@dataclass
class RawTests:
    """The tests on a frame's raw returns (before any filter)."""

    usable_gap: npt.NDArray[np.bool_]  # no return after the filters, or a raw return beyond the ground
    far: npt.NDArray[np.bool_]  # far_range_evidence before the group size test


def raw_tests(
    points: npt.NDArray[np.floating],
    returned: npt.NDArray[np.bool_],
    amplitude: npt.NDArray[np.floating] | None,
    model: GroundModel,
    gap_margin_m: float,
    far_model: GroundModel | None,
    near_m: float,
    far_margin_m: float,
    sigmas: float,
    noise_scale: float,
    noise_floor_m: float,
) -> RawTests:
    """Usable gaps (raw range beyond ``model``'s ground + ``gap_margin_m``, or no return after the filters)
    and the far test of :func:`far_range_evidence` on ``far_model`` in one pass over the raw points.

    The raw range is the float32 norm of ``points``; the noise is ``average.range_noise`` of the amplitude.
    """
    if amplitude is None or noise_scale <= 0.0:
        mode, fixed = 0, (noise_floor_m if amplitude is not None else 0.0)
        amp = np.zeros((1, 1))
    else:
        mode, fixed = 1, 0.0
        amp = np.ascontiguousarray(amplitude)
        if amp.dtype not in (np.float32, np.float64):
            amp = amp.astype(np.float64)
    far_range = model.expected_range if far_model is None else far_model.expected_range
    usable, far = _raw_tests(
        np.ascontiguousarray(points),
        np.ascontiguousarray(returned),
        amp,
        np.ascontiguousarray(model.expected_range),
        float(gap_margin_m),
        np.ascontiguousarray(far_range),
        far_model is not None,
        float(near_m),
        float(far_margin_m),
        np.float32(sigmas),
        mode,
        np.float32(fixed),
        float(noise_scale),
        float(noise_floor_m),
    )
    return RawTests(usable, far)


@njit(cache=True, nogil=True, error_model="numpy")
def _raw_tests(
    points: npt.NDArray[np.floating],
    returned: npt.NDArray[np.bool_],
    amplitude: npt.NDArray[np.floating],
    expected_range: npt.NDArray[np.float64],
    gap_margin: float,
    far_range: npt.NDArray[np.float64],
    with_far: bool,
    near_m: float,
    far_margin: float,
    sigmas: np.float32,
    noise_mode: int,
    fixed_noise: np.float32,
    noise_scale: float,
    noise_floor: float,
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    height, width = returned.shape
    usable = np.empty((height, width), np.bool_)
    far = np.zeros((height, width), np.bool_)
    for r in range(height):
        for c in range(width):
            x = points[r, c, 0]
            y = points[r, c, 1]
            z = points[r, c, 2]
            raw = np.float64(np.sqrt(x * x + y * y + z * z))  # in the points' precision, as numpy's norm
            usable[r, c] = (not returned[r, c]) or raw > expected_range[r, c] + gap_margin
            if not with_far:
                continue
            e = far_range[r, c]
            if not (np.isfinite(e) and e > near_m):
                continue
            excess = raw - e
            if not excess > far_margin:
                continue
            if noise_mode == 0:
                sigma = fixed_noise
            else:
                sigma = np.float32(pixel_noise(np.float64(amplitude[r, c]), noise_scale, noise_floor))
            far[r, c] = excess > np.float64(np.float32(sigmas * sigma))
    return usable, far


def far_range_evidence(
    raw_range: npt.NDArray[np.floating],
    sigma: npt.NDArray[np.floating],
    model: GroundModel,
    near_m: float,
    margin_m: float,
    sigmas: float,
    min_pixels: int,
) -> npt.NDArray[np.bool_]:
    """Pixels beyond ``near_m`` whose raw return lies clearly farther than the ground along their ray.

    ``raw_range`` is the measured range before any filter (NaN: no return), ``sigma`` its expected
    noise (std, m) from its amplitude. Such a ray passed the ground plane without meeting it and saw a
    surface below it (a hole's floor or far wall), whatever its amplitude; dark ground returns near the
    expected range and says nothing. Evidence must exceed ``margin_m`` and ``sigmas`` x noise, and come
    in image-connected groups of at least ``min_pixels``: a lone noisy return is not a hole.
    """
    with np.errstate(invalid="ignore"):
        excess = raw_range - model.expected_range
        far = np.isfinite(model.expected_range) & (model.expected_range > near_m)
        out: npt.NDArray[np.bool_] = far & (excess > margin_m) & (excess > sigmas * sigma)
    return keep_groups(out, min_pixels)


def coherent(
    mask: npt.NDArray[np.bool_], counted: npt.NDArray[np.bool_], window_px: int, min_share: float
) -> npt.NDArray[np.bool_]:
    """``mask`` where at least ``min_share`` of the ``counted`` pixels of the ``window_px`` run along the
    image row centred on a pixel are in ``mask``.

    A hole's mouth far off is a band along the image rows (the rows of the ground plane are lines of
    equal range), wide in columns and often one or two rows high, in which every ray passes the ground;
    range noise and outliers that land beyond the ground are scattered, each pixel on its own draw.
    The pixels of ``mask`` within the run of a pixel that passes are kept too: the ends of a band.
    """
    if window_px <= 1 or min_share <= 0.0 or not mask.any():
        return mask
    hits = ndimage.uniform_filter1d((mask & counted).astype(np.float32), window_px, axis=1, mode="constant")
    total = ndimage.uniform_filter1d(counted.astype(np.float32), window_px, axis=1, mode="constant")
    core = mask & (hits >= min_share * total - 1e-6) & (total > 0)
    near_core = ndimage.maximum_filter1d(core.astype(np.uint8), window_px, axis=1, mode="constant") > 0
    out: npt.NDArray[np.bool_] = mask & near_core
    return out


def saturated_pixels(
    valid: npt.NDArray[np.bool_], amplitude: npt.NDArray[np.floating] | None, threshold: float
) -> npt.NDArray[np.bool_] | None:
    """Pixels without a range whose amplitude reaches ``threshold`` (None: no amplitude to tell by).

    A ToF pixel loses its range both when too little light returns (dark, far, or a hole) and when too
    much does (a near bright surface saturates it, section 3.1.2); only the amplitude tells them apart.
    """
    if amplitude is None or threshold <= 0.0 or amplitude.shape != valid.shape:
        return None
    with np.errstate(invalid="ignore"):
        out: npt.NDArray[np.bool_] = ~valid & (amplitude >= threshold)
    return out


@njit(cache=True, nogil=True)
def _dim_ground_kernel(
    points: npt.NDArray[np.floating],
    candidates: npt.NDArray[np.bool_],
    expected_range: npt.NDArray[np.float64],
    amplitude: npt.NDArray[np.floating],
    noise_scale: float,
    noise_floor_m: float,
    sigmas: float,
) -> npt.NDArray[np.bool_]:
    out = np.zeros(candidates.shape[0], np.bool_)
    for i in range(candidates.shape[0]):
        if not candidates[i]:
            continue
        x, y, z = np.float64(points[i, 0]), np.float64(points[i, 1]), np.float64(points[i, 2])
        expected = expected_range[i]
        sigma = pixel_noise(np.float64(amplitude[i]), noise_scale, noise_floor_m)
        # False for NaN: a ray that misses the ground plane, or an infinite noise
        out[i] = abs(np.sqrt(x * x + y * y + z * z) - expected) <= sigmas * sigma
    return out


def dim_ground_pixels(
    points: npt.NDArray[np.floating],
    ranged: npt.NDArray[np.bool_],
    returned: npt.NDArray[np.bool_],
    model: GroundModel,
    amplitude: npt.NDArray[np.floating] | None,
    noise_scale: float,
    noise_floor_m: float,
    sigmas: float,
) -> npt.NDArray[np.bool_] | None:
    """Pixels with a range that the amplitude filter removed, lying on the ground plane within ``sigmas``
    std of their range noise (the average filter's model, ``noise_scale`` / ``noise_floor_m``; None: off,
    or no amplitude to judge the noise by).

    Such a pixel saw ground, too dim to keep (a sensor darker than the threshold's units): a hole zone
    counts it as not seen, not as missing ground. A dim return from below the plane stays hole evidence.
    """
    shape = model.expected_range.shape
    if sigmas <= 0.0 or amplitude is None or points.shape[:2] != shape or amplitude.shape != shape:
        return None
    candidates = np.ascontiguousarray(ranged & ~returned).reshape(-1)
    out = _dim_ground_kernel(
        np.ascontiguousarray(points).reshape(-1, 3),
        candidates,
        np.ascontiguousarray(model.expected_range, np.float64).reshape(-1),
        np.ascontiguousarray(amplitude).reshape(-1),
        float(noise_scale),
        float(noise_floor_m),
        float(sigmas),
    )
    return out.reshape(shape)


def keep_groups(mask: npt.NDArray[np.bool_], min_pixels: int) -> npt.NDArray[np.bool_]:
    """``mask`` without its image-connected (8-neighbour) groups smaller than ``min_pixels``."""
    if min_pixels > 1 and mask.any():
        lab, n = ndimage.label(mask, structure=np.ones((3, 3), bool))
        sizes = np.bincount(lab.reshape(-1), minlength=n + 1)
        sizes[0] = 0
        out: npt.NDArray[np.bool_] = sizes[lab] >= min_pixels
        return out
    return mask


def evidence_cells(evidence: npt.NDArray[np.bool_], model: GroundModel, cell_m: float) -> npt.NDArray[np.float64]:
    """Centres (K x 2, base frame) of the ground cells where evidence rays crossed the ground plane."""
    table = model.cells(cell_m)
    sel = evidence & (table.flat >= 0)
    if not sel.any():
        return np.zeros((0, 2))
    keys = np.unique(table.keys[sel], axis=0)
    out: npt.NDArray[np.float64] = ((keys + 0.5) * cell_m).astype(np.float64)
    return out


def hole_cells(
    evidence: npt.NDArray[np.bool_],
    model: GroundModel,
    cell_m: float,
    min_cell_pixels: int,
    min_cell_fraction: float,
    min_hole_cells: int,
) -> npt.NDArray[np.float64]:
    """Centres (K x 2, base frame) of ground cells whose expected pixels are mostly hole evidence."""
    if not evidence.any():
        return np.zeros((0, 2))
    table = model.cells(cell_m)
    flat = table.flat[evidence]
    hits = np.bincount(flat[flat >= 0], minlength=table.total.size).reshape(table.shape).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        hole = (hits >= min_cell_pixels) & (hits >= min_cell_fraction * table.total)
    ij = np.argwhere(keep_groups(hole, min_hole_cells))
    out: npt.NDArray[np.float64] = ((ij + table.low + 0.5) * cell_m).astype(np.float64)
    return out


def return_cells(
    points_xy: npt.NDArray[np.floating], cell_m: float, min_points: int, min_hole_cells: int
) -> npt.NDArray[np.float64]:
    """Centres (K x 2, base frame) of the cells holding at least ``min_points`` returns from below the ground.

    A return below the ground plane lies over the hole that it sees into: its own cell is a hole cell.
    The cells where such rays cross the ground stop short of the far wall, which the last centimetres of
    ground in front of it hide from rays that graze the rim; the wall's returns mark it.
    """
    xy = np.asarray(points_xy, np.float64).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    if xy.shape[0] == 0:
        return np.zeros((0, 2))
    keys = np.floor(xy / cell_m).astype(np.int64)
    low = keys.min(axis=0)
    shape = keys.max(axis=0) - low + 1
    if int(shape[0]) * int(shape[1]) > MAX_ZONE_TABLE:  # scattered returns far apart: no wall, no floor
        return np.zeros((0, 2))
    counts = np.zeros((int(shape[0]), int(shape[1])), np.int64)
    np.add.at(counts, (keys[:, 0] - low[0], keys[:, 1] - low[1]), 1)
    ij = np.argwhere(keep_groups(counts >= max(min_points, 1), min_hole_cells))
    out: npt.NDArray[np.float64] = ((ij + low + 0.5) * cell_m).astype(np.float64)
    return out


def ray_cells(
    evidence: npt.NDArray[np.bool_],
    raw_range: npt.NDArray[np.floating],
    sigma: npt.NDArray[np.floating],
    model: GroundModel,
    origin_xy: npt.NDArray[np.float64],
    cell_m: float,
    end_sigmas: float,
    min_rays: int,
    min_hole_cells: int,
    min_share: float = 0.0,
    stop_reach_m: float = 0.0,
) -> npt.NDArray[np.float64]:
    """Centres (K x 2, base frame) of the cells that at least ``min_rays`` evidence rays passed over below the ground.

    An evidence ray crossed the ground plane at its expected range and returned from farther along:
    between the two it ran below the ground, so every cell under that stretch lies over the hole, up to
    its far wall. The stretch ends at the raw return less ``end_sigmas`` times its range noise ``sigma``
    (std, m), so that noise does not carry it past the wall; a cell counts each ray once.

    A cell must also hold ``min_share`` of the evidence rays that headed over it: a ray whose stretch
    ended within ``stop_reach_m`` short of the cell, along its own line, stopped before it. Beyond a far
    wall, only the rays that noise carried past it pass, and the rays that met the wall outnumber
    them whatever the noise's size; over the hole, every ray aimed at the wall passes.
    """
    sel = evidence & np.isfinite(model.expected_range) & np.isfinite(raw_range)
    if min_rays <= 0 or not sel.any():
        return np.zeros((0, 2))
    start = model.expected_range[sel]
    end = raw_range[sel].astype(np.float64) - end_sigmas * np.nan_to_num(sigma[sel].astype(np.float64), posinf=np.inf)
    keep = end > start
    if not keep.any():
        return np.zeros((0, 2))
    start, end = start[keep], end[keep]
    crossing = model.expected_xy[sel][keep] - origin_xy[:2]
    step = cell_m / 2.0  # the horizontal run of a ray is shorter than its range: no cell is stepped over
    reach = max(float(stop_reach_m), 0.0) if min_share > 0.0 else 0.0
    n_pass = np.ceil((end - start) / step).astype(np.int64) + 1
    n_stop = np.full(start.size, int(np.ceil(reach / step)) if reach > 0.0 else 0, np.int64)
    n = n_pass + n_stop
    ray = np.repeat(np.arange(start.size), n)
    offset = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    passed = offset < n_pass[ray]
    t = np.where(
        passed,
        np.minimum(start[ray] + offset * step, end[ray]),
        np.minimum(end[ray] + (offset - n_pass[ray] + 1) * step, end[ray] + reach),
    )
    xy = origin_xy[:2] + crossing[ray] * (t / start[ray])[:, None]
    keys = np.floor(xy / cell_m).astype(np.int64)
    low = keys.min(axis=0)
    shape = keys.max(axis=0) - low + 1
    size = int(shape[0]) * int(shape[1])
    if size > MAX_ZONE_TABLE:
        return np.zeros((0, 2))
    flat = (keys[:, 0] - low[0]) * shape[1] + (keys[:, 1] - low[1])
    pair = ray * size + flat
    passed_pairs = np.unique(pair[passed])  # each ray once per cell
    counts = np.bincount(passed_pairs % size, minlength=size)
    hole = counts >= min_rays
    if reach > 0.0:
        stopped_pairs = np.setdiff1d(np.unique(pair[~passed]), passed_pairs, assume_unique=True)
        stopped = np.bincount(stopped_pairs % size, minlength=size)
        hole &= counts >= min_share * (counts + stopped) - 1e-9
    ij = np.argwhere(keep_groups(hole.reshape(int(shape[0]), int(shape[1])), min_hole_cells))
    out: npt.NDArray[np.float64] = ((ij + low + 0.5) * cell_m).astype(np.float64)
    return out


def zone_cells(
    zone: Zone, model: GroundModel | None, labels: npt.NDArray[np.uint8], cell_m: float
) -> npt.NDArray[np.float64]:
    """Cells of a hole zone (in view, without a ground return) that mark it as an obstacle."""
    xs = np.arange(np.floor(zone.x[0] / cell_m), np.ceil(zone.x[1] / cell_m))
    ys = np.arange(np.floor(zone.y[0] / cell_m), np.ceil(zone.y[1] / cell_m))
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    centres: npt.NDArray[np.float64] = ((np.stack([gx.reshape(-1), gy.reshape(-1)], axis=1) + 0.5) * cell_m).astype(
        np.float64
    )
    if model is None:
        return centres
    expected = np.isfinite(model.expected_range) & _in_zone(model.expected_xy, zone)
    keys = np.floor(model.expected_xy[expected] / cell_m).astype(np.int64)
    ground = labels[expected] == Label.GROUND
    seen = {tuple(k) for k in keys}
    grounded = {tuple(k) for k in keys[ground]}
    cells = [c for c in seen if c not in grounded]
    if not cells:
        return np.zeros((0, 2))
    arr: npt.NDArray[np.float64] = (np.asarray(cells, np.float64) + 0.5) * cell_m
    return arr


def marker_points(
    cells_xy: npt.NDArray[np.float64], cell_m: float, spacing: float, height: float
) -> npt.NDArray[np.float64]:
    """Obstacle points filling each hole cell at ``spacing`` (base frame, at ``height``), section 3.3.1."""
    if cells_xy.shape[0] == 0:
        return np.zeros((0, 3))
    n = max(1, round(cell_m / spacing))
    offsets = (np.arange(n) + 0.5) / n * cell_m - cell_m / 2.0
    ox, oy = np.meshgrid(offsets, offsets, indexing="ij")
    pts = cells_xy[:, None, :] + np.stack([ox.reshape(-1), oy.reshape(-1)], axis=1)[None]
    pts = pts.reshape(-1, 2)
    return np.column_stack([pts, np.full(pts.shape[0], height)])
