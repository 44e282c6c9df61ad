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
from scipy import ndimage

from tofnav_cli.chain.traversability import GROUND, HOLE, OBSTACLE, OVERHEAD
from tofnav_cli.chain.voxel import packed_keys, voxel_keys

Matrix = npt.NDArray[np.float64]
ZONE_NAMES = ("left", "centre", "right")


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
    zone_cache: dict[tuple[float, ...], tuple[npt.NDArray[np.bool_], int]] = field(default_factory=dict)


def ground_model(
    rays_camera: npt.NDArray[np.float64], base_from_camera: Matrix, max_range_m: float
) -> GroundModel:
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
            (xy[..., 0] >= zone.x[0])
            & (xy[..., 0] < zone.x[1])
            & (xy[..., 1] >= zone.y[0])
            & (xy[..., 1] < zone.y[1])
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
) -> None:
    """The thesis test per zone: ground voxels (``leaf``) in the zone below ``min_points`` is a hole."""
    ground = labels == GROUND
    ground_pts = base_points[ground]
    for zone in zones:
        pts = ground_pts[_in_zone(ground_pts[:, :2], zone)]
        zone.ground_points = _count_cells(voxel_keys(pts, leaf)) if pts.size else 0
        if model is None:
            zone.checked = True
            zone.hole = zone.ground_points < min_points
            continue
        key = (*zone.x, *zone.y, leaf)
        if key not in model.zone_cache:
            inside = _in_zone(model.expected_xy, zone)
            exp_xy = model.expected_xy[inside]
            count = _count_cells(np.floor(exp_xy / leaf).astype(np.int64)) if exp_xy.size else 0
            model.zone_cache[key] = (inside, count)
        expected, zone.expected_voxels = model.zone_cache[key]
        blocked = np.isin(labels[expected], (OBSTACLE, OVERHEAD)).sum()
        zone.occluded = bool(expected.sum() > 0 and blocked / max(int(expected.sum()), 1) > max_occluded)
        zone.checked = zone.expected_voxels >= min_expected and not zone.occluded
        zone.hole = zone.checked and zone.ground_points < min_points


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
    expected = np.isfinite(model.expected_range)
    below = labels == HOLE
    ground = labels == GROUND
    blocked = np.isin(labels, (OBSTACLE, OVERHEAD))
    if edge_margin_px > 0:
        size = 2 * edge_margin_px + 1
        blocked = ndimage.maximum_filter(blocked, size=size, mode="nearest")  # = square binary dilation
    far_ground = np.where(ground & expected, model.expected_range, -np.inf).max(axis=0)
    near_ground = np.where(ground & expected, model.expected_range, np.inf).min(axis=0)
    with np.errstate(invalid="ignore"):
        bracketed = (model.expected_range < far_ground[None, :]) & (
            model.expected_range > near_ground[None, :]
        )
        gap = (labels == 0) & expected & bracketed & ~blocked
    if usable_gap is not None:
        gap &= usable_gap
    out: npt.NDArray[np.bool_] = expected & (below | gap)
    return out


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
    if min_pixels > 1 and out.any():
        lab, n = ndimage.label(out, structure=np.ones((3, 3), bool))
        sizes = np.bincount(lab.reshape(-1), minlength=n + 1)
        sizes[0] = 0
        out = sizes[lab] >= min_pixels
    return out


def evidence_cells(
    evidence: npt.NDArray[np.bool_], model: GroundModel, cell_m: float
) -> npt.NDArray[np.float64]:
    """Centres (K x 2, base frame) of the ground cells where evidence rays crossed the ground plane."""
    sel = evidence & np.isfinite(model.expected_range)
    if not sel.any():
        return np.zeros((0, 2))
    keys = np.unique(np.floor(model.expected_xy[sel] / cell_m).astype(np.int64), axis=0)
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
    expected = np.isfinite(model.expected_range)
    if not evidence.any():
        return np.zeros((0, 2))
    keys = np.floor(model.expected_xy[expected] / cell_m).astype(np.int64)
    ev = evidence[expected]
    lo = keys.min(axis=0)
    shape = keys.max(axis=0) - lo + 1
    flat = (keys[:, 0] - lo[0]) * shape[1] + (keys[:, 1] - lo[1])
    total = np.bincount(flat, minlength=int(shape[0] * shape[1])).reshape(shape)
    hits = np.bincount(flat, weights=ev.astype(np.float64), minlength=int(shape[0] * shape[1])).reshape(shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        hole = (hits >= min_cell_pixels) & (hits >= min_cell_fraction * total)
    if min_hole_cells > 1 and hole.any():
        lab, n = ndimage.label(hole, structure=np.ones((3, 3), bool))
        sizes = np.bincount(lab.reshape(-1), minlength=n + 1)
        hole = hole & (sizes[lab] >= min_hole_cells)
    ij = np.argwhere(hole)
    out: npt.NDArray[np.float64] = (ij + lo + 0.5) * cell_m
    return out


def zone_cells(
    zone: Zone, model: GroundModel | None, labels: npt.NDArray[np.uint8], cell_m: float
) -> npt.NDArray[np.float64]:
    """Cells of a hole zone (in view, without a ground return) that mark it as an obstacle."""
    xs = np.arange(np.floor(zone.x[0] / cell_m), np.ceil(zone.x[1] / cell_m))
    ys = np.arange(np.floor(zone.y[0] / cell_m), np.ceil(zone.y[1] / cell_m))
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    centres: npt.NDArray[np.float64] = (
        (np.stack([gx.reshape(-1), gy.reshape(-1)], axis=1) + 0.5) * cell_m
    ).astype(np.float64)
    if model is None:
        return centres
    expected = np.isfinite(model.expected_range) & _in_zone(model.expected_xy, zone)
    keys = np.floor(model.expected_xy[expected] / cell_m).astype(np.int64)
    ground = labels[expected] == GROUND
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
