"""The chain's stages as functions: each reads the frame's view and one typed input, returns a new value.

The values flow pixels -> pixels in the robot frame -> (normals) -> classified -> holes -> costmap; each
type holds what later stages read, and no stage writes into its input or into the frame. Per-run state
(the average filter's buffer, the rolling costmap, cached geometry) lives in the objects passed in.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import numpy.typing as npt

from tofnav_cli.chain import filters, holes, normals, open3d_naive, outliers, traversability, voxel
from tofnav_cli.chain.average import TemporalAverage, range_noise
from tofnav_cli.chain.dim_returns import dim_obstacle_evidence, dim_rule
from tofnav_cli.config import (
    AmplitudeFilterConfig,
    AverageFilterConfig,
    CostmapConfig,
    HoleConfig,
    JumpEdgeConfig,
    NormalsConfig,
    OutlierConfig,
    PassThroughConfig,
    TraversabilityConfig,
)
from tofnav_cli.core.arrays import finite_points
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.core.transforms import invert
from tofnav_cli.io.labels import Label
from tofnav_cli.mapping.costmap import CostmapGrid, RollingCostmap

Matrix = npt.NDArray[np.float64]
Cloud = npt.NDArray[np.float64]
BoolImage = npt.NDArray[np.bool_]
HOLE_MARK_HEIGHT_M = 0.05  # hole marker points sit in the lowest costmap voxel


@dataclass(frozen=True)
class FrameView:
    """One frame with its transforms, as the stages read it (never written)."""

    frame: ToFFrame
    camera: CameraModel | None  # the frame's intrinsics, else the run's for an organized frame
    base_from_camera: Matrix
    odom_from_camera: Matrix

    @property
    def organized(self) -> bool:
        return bool(self.frame.organized and self.frame.points.shape[0] > 1 and self.camera is not None)


@dataclass(frozen=True)
class Pixels:
    """The frame's points (camera frame) and which of them the filters kept so far."""

    points: npt.NDArray[np.float32]
    valid: BoolImage
    returned: BoolImage  # pixels with a return above the amplitude threshold, before any other filter

    def count(self) -> int:
        return int(self.valid.sum())


@dataclass(frozen=True)
class BasePixels(Pixels):
    """Pixels after the pass-through, with their positions in base_footprint."""

    base: npt.NDArray[np.float64]


@dataclass(frozen=True)
class Normals:
    """Base-frame normals of pixels (grid) or of voxels (knn, open3d).

    ``span`` is the height span of each normal's neighbourhood (grid only).
    """

    normals_base: npt.NDArray[np.float64]
    has_normal: npt.NDArray[np.bool_]
    span: npt.NDArray[np.float32] | None = None

    def count(self) -> int:
        return int(self.has_normal.sum())


@dataclass(frozen=True)
class Voxels:
    """Voxel centroids in base_footprint, their labels, and the voxel of each pixel (-1: none)."""

    cloud: Cloud
    labels: npt.NDArray[np.uint8]
    pixel_voxel: npt.NDArray[np.intp]

    @cached_property
    def obstacles(self) -> Cloud:
        cloud: Cloud = self.cloud[self.labels == Label.OBSTACLE]
        return cloud

    @cached_property
    def traversable(self) -> Cloud:
        cloud: Cloud = self.cloud[self.labels == Label.GROUND]
        return cloud

    def count(self) -> int:
        return int(self.cloud.shape[0])

    def obstacle_count(self) -> int:
        return int((self.labels == Label.OBSTACLE).sum())


NO_VOXELS = Voxels(np.zeros((0, 3)), np.zeros(0, np.uint8), np.zeros(0, np.intp))
NO_NORMALS = Normals(np.zeros((0, 3)), np.zeros(0, np.bool_))


@dataclass(frozen=True)
class Oriented:
    """Pixels on their way to classification, with what the variant has so far.

    grid: normals of the pixels, no voxels yet; knn and open3d: voxels first, then their normals.
    """

    pixels: BasePixels
    voxels: Voxels
    normals: Normals


@dataclass(frozen=True)
class Classified:
    """Per-pixel labels and the labelled voxels."""

    pixels: BasePixels
    labels: npt.NDArray[np.uint8]
    voxels: Voxels

    def obstacle_pixels(self) -> int:
        return int((self.labels == Label.OBSTACLE).sum())


@dataclass(frozen=True)
class Holes:
    """The hole branch's result and the points that mark hole cells in the costmap."""

    classified: Classified
    result: holes.HoleResult
    points: Cloud

    def count(self) -> int:
        return int(self.result.cells_xy.shape[0])


@dataclass(frozen=True)
class Mapped:
    """The frame's costmap after its marks and clearing."""

    holes: Holes
    costmap: CostmapGrid

    def count(self) -> int:
        return int(self.costmap.lethal.sum())


class Geometry:
    """Per-run caches of what depends only on the camera pose and intrinsics."""

    def __init__(
        self,
        traversability_config: TraversabilityConfig,
        hole_config: HoleConfig,
        pass_through_config: PassThroughConfig,
    ) -> None:
        self._traversability = traversability_config
        self._holes = hole_config
        self._pass_through = pass_through_config
        self._ground_cache: dict[tuple[bytes, int, float], holes.GroundModel] = {}
        t = traversability_config
        # the robot's slope limit: the same whatever the camera's mounting
        self.slope_deg = traversability.slope_limit_deg(t.max_slope_deg, t.normal_limit_camera, t.limit_camera_rpy)

    def ground(self, view: FrameView, reach: float | None = None) -> holes.GroundModel | None:
        camera = view.camera
        if not view.organized or camera is None:
            return None
        if reach is None:
            reach = min(self._holes.check_range_m, self._pass_through.max_m)
        key = (view.base_from_camera.round(9).tobytes(), hash(camera), reach)
        if key not in self._ground_cache:
            self._ground_cache[key] = holes.ground_model(camera.pixel_rays(), view.base_from_camera, reach)
        return self._ground_cache[key]

    def zones(self, base_from_camera: Matrix) -> list[holes.Zone]:
        h = self._holes
        if len(h.zone_base_x_m) == 2:
            zx = (float(h.zone_base_x_m[0]), float(h.zone_base_x_m[1]))
        else:
            zx = holes.thesis_zone_x(h.zone_z_m, base_from_camera)
        return holes.make_zones(zx, h.zone_width_m)


def temporal_average(config: AverageFilterConfig) -> TemporalAverage:
    """The average filter's buffer for a run."""
    return TemporalAverage(
        config.buffer_frames,
        config.max_disagreement_m,
        config.min_frames,
        noise_scale=config.noise_scale,
        noise_floor_m=config.noise_floor_m,
        noise_sigmas=config.noise_sigmas,
        systematic_m=config.systematic_m,
    )


def rolling_costmap(config: CostmapConfig, footprint: list[list[float]]) -> RollingCostmap:
    """The run's rolling costmap."""
    return RollingCostmap(
        resolution=config.resolution_m,
        width_m=config.width_m,
        z_resolution=config.z_resolution_m,
        max_obstacle_height=config.max_obstacle_height_m,
        raytrace_range=config.raytrace_range_m,
        obstacle_range=config.obstacle_range_m,
        footprint=footprint,
        inflation_radius=config.inflation_radius_m,
        cost_scaling_factor=config.cost_scaling_factor,
        min_points_per_cell=config.min_points_per_cell,
        evidence_frames=config.evidence_frames,
    )


# --- pixel filters ----------------------------------------------------------------------------------
def initial_pixels(frame: ToFFrame) -> Pixels:
    """The frame's finite valid points as float32 (the frame's own array when it is float32)."""
    valid = frame.valid & finite_points(frame.points)
    # no stage writes into an array it was given, so the masks and the points are shared, not copied
    return Pixels(np.asarray(frame.points, np.float32), valid, valid)


def amplitude(view: FrameView, pixels: Pixels, config: AmplitudeFilterConfig) -> Pixels:
    valid = filters.amplitude_filter(pixels.valid, view.frame.amplitude, config.threshold)
    return Pixels(pixels.points, valid, valid)


def average(view: FrameView, pixels: Pixels, buffer: TemporalAverage) -> Pixels:
    if not view.organized or view.camera is None:
        return pixels
    points, valid = buffer.apply(pixels.points, pixels.valid, view.odom_from_camera, view.camera, view.frame.amplitude)
    return Pixels(points, valid, pixels.returned)


def jump_edge(view: FrameView, pixels: Pixels, config: JumpEdgeConfig) -> Pixels:
    if not view.organized:
        return pixels
    c = config
    valid = filters.jump_edge_filter(
        pixels.valid, pixels.points, c.max_angle_deg, c.min_jump_m, c.smooth_tolerance, c.keep_slivers
    )
    return replace(pixels, valid=valid)


def pass_through(view: FrameView, pixels: Pixels, config: PassThroughConfig) -> BasePixels:
    valid, points, base = filters.pass_through_to_base(
        pixels.valid, pixels.points, config.min_m, config.max_m, view.base_from_camera
    )
    return BasePixels(points, valid, pixels.returned, base)


# --- grid variant: normals and classification on the image grid, then voxels -------------------------
def grid_normals(view: FrameView, pixels: BasePixels, config: NormalsConfig) -> Oriented:
    camera = view.camera
    if not view.organized or camera is None:
        return Oriented(pixels, NO_VOXELS, pixel_knn_normals(view, pixels, config))
    heights = np.where(pixels.valid, pixels.base[..., 2], 0.0).astype(np.float32)
    nrm, has, span = normals.grid_normals(
        pixels.points,
        pixels.valid,
        heights,
        focal_px=0.5 * (camera.fx + camera.fy),
        radius_m=config.radius_m,
        max_half_window_px=config.max_half_window_px,
        min_neighbours=config.min_neighbours,
    )
    if config.open_top_edge:
        # a face in the top rows may continue above the view: its height is not known to be a step
        span = span.copy()
        span[: config.max_half_window_px] = np.inf
    return Oriented(pixels, NO_VOXELS, Normals(nrm @ view.base_from_camera[:3, :3].T, has, span))


def pixel_knn_normals(view: FrameView, pixels: BasePixels, config: NormalsConfig) -> Normals:
    """Normals of an unorganized cloud from its k nearest neighbours (no image grid)."""
    nrm, _ = normals.knn_normals(pixels.points[pixels.valid].astype(np.float64), config.neighbours)
    full = np.full(pixels.points.shape, np.nan)
    full[pixels.valid] = nrm
    return Normals(full @ view.base_from_camera[:3, :3].T, pixels.valid & finite_points(full))


def _classify(
    points_base: npt.NDArray[np.float64],
    normals_: Normals,
    slope_deg: float,
    t: TraversabilityConfig,
    base_from_camera: Matrix,
    supported: npt.NDArray[np.bool_] | None = None,
) -> npt.NDArray[np.uint8]:
    margin = (
        traversability.height_uncertainty(points_base, base_from_camera[:3, 3], t.step_range_error_m)
        if t.step_range_error_m > 0.0
        else 0.0
    )
    return traversability.classify(
        points_base[..., 2],
        normals_.normals_base,
        normals_.has_normal,
        normals_.span,
        max_slope_deg=slope_deg,
        max_step_m=t.max_step_m,
        robot_height_m=t.robot_height_m,
        ground_tolerance_m=t.ground_tolerance_m,
        min_face_height_m=t.min_face_height_m,
        supported=supported,
        step_margin_m=margin,
    )


def classify_pixels(
    view: FrameView, oriented: Oriented, geometry: Geometry, config: TraversabilityConfig
) -> Classified:
    pixels, n = oriented.pixels, oriented.normals
    b2c = view.base_from_camera
    supported = None
    if config.drivable_slopes and pixels.base.ndim == 3:
        base = np.where(pixels.valid[..., None], pixels.base, np.nan)
        supported = traversability.slope_supported(
            base, n.normals_base, n.has_normal, geometry.slope_deg, config.max_step_m, config.slope_rise_tolerance_m
        )
    labels = _classify(pixels.base, n, geometry.slope_deg, config, b2c, supported)
    labels[~pixels.valid] = Label.NONE
    return Classified(pixels, labels, NO_VOXELS)


def dim_obstacles(
    view: FrameView,
    classified: Classified,
    t: TraversabilityConfig,
    noise: AverageFilterConfig,
    reach: PassThroughConfig,
    min_jump_m: float | None,
) -> Classified:
    """Obstacle pixels among the returns that the amplitude filter removed (``dim_obstacle_sigmas``).

    The thesis threshold is in the CamCube's units; a darker sensor, or a dark or far object, returns
    ranges below it that are noisy but not wrong. Such a return is kept as an obstacle pixel when it
    stands above the step by ``dim_obstacle_sigmas`` std of its height noise and below the robot, with
    ``dim_obstacle_support`` of its 3 x 3 pixels doing the same. It marks the costmap and blocks the hole
    zones like the other obstacle pixels; it is not averaged, voxelised or used for normals. With
    ``min_jump_m`` (the jump-edge filter's, None when it is off) a dim return beside a kept one across
    a range jump is not taken: a flying pixel between a near edge and the background is dim too. (The
    jump-edge filter itself would take the range noise of dim returns, several cm, for jumps: it
    removed most of a dark kerb top.)
    """
    frame = view.frame
    if not view.organized or frame.amplitude is None or t.dim_obstacle_sigmas <= 0.0:
        return classified
    pixels = classified.pixels
    rule = dim_rule(t, noise, reach, min_jump_m)
    b2c = view.base_from_camera
    found = dim_obstacle_evidence(frame.valid, pixels.returned, frame.points, frame.amplitude, b2c, rule)
    evidence = found.mask
    if not evidence.any():
        return classified
    labels = classified.labels.copy()
    labels[evidence] = Label.OBSTACLE
    merged_points, merged_base = pixels.points.copy(), pixels.base.copy()
    merged_points[evidence], merged_base[evidence] = found.points[evidence], found.base[evidence]
    merged = BasePixels(merged_points, pixels.valid | evidence, pixels.returned, merged_base)
    return Classified(merged, labels, classified.voxels)


def voxel_classified(classified: Classified, leaf_m: float) -> Classified:
    """Voxel grid of the classified cloud, one set of voxels per class (obstacle, ground)."""
    cloud, labels, pixel_voxel = voxel.voxel_downsample_classes(
        classified.pixels.base, classified.labels, (Label.OBSTACLE, Label.GROUND), leaf_m
    )
    return replace(classified, voxels=Voxels(cloud, labels, pixel_voxel))


def remove_outliers(voxels: Voxels, config: OutlierConfig) -> Voxels:
    keep = outliers.statistical_outliers(voxels.cloud, config.neighbours, config.std_multiplier)
    remap = np.full(keep.size + 1, -1, np.intp)
    remap[:-1][keep] = np.arange(int(keep.sum()))
    return Voxels(voxels.cloud[keep], voxels.labels[keep], remap[voxels.pixel_voxel])


# --- knn variant (the thesis order): voxels, outliers, k-NN normals, classification ------------------
def voxel_cloud(view: FrameView, pixels: BasePixels, leaf_m: float) -> Oriented:
    """The thesis voxel grid on the filtered cloud (camera frame, as PCL on the camera's cloud)."""
    cents, inverse, _ = voxel.voxel_downsample(pixels.points[pixels.valid].astype(np.float64), leaf_m)
    pixel_voxel = np.full(pixels.valid.shape, -1, np.intp)
    pixel_voxel[pixels.valid] = inverse
    cloud = cents @ view.base_from_camera[:3, :3].T + view.base_from_camera[:3, 3]
    labels = np.full(cents.shape[0], Label.GROUND, np.uint8)
    return Oriented(pixels, Voxels(cloud, labels, pixel_voxel), NO_NORMALS)


def _camera_cloud(view: FrameView, voxels: Voxels) -> Cloud:
    cam: Cloud = (voxels.cloud - view.base_from_camera[:3, 3]) @ view.base_from_camera[:3, :3]
    return cam


def knn_normals(view: FrameView, oriented: Oriented, config: NormalsConfig) -> Oriented:
    nrm, _ = normals.knn_normals(_camera_cloud(view, oriented.voxels), config.neighbours)
    has: npt.NDArray[np.bool_] = np.asarray(np.isfinite(nrm).all(axis=1))
    return replace(oriented, normals=Normals(nrm @ view.base_from_camera[:3, :3].T, has))


def _mark_below_ground(pixels: BasePixels, labels: npt.NDArray[np.uint8], config: TraversabilityConfig) -> None:
    # tofnav's hole branch reads pixels below the ground plane as seeing into a hole
    with np.errstate(invalid="ignore"):
        below = pixels.valid & (pixels.base[..., 2] < -config.ground_tolerance_m)
    labels[below & (labels != Label.OBSTACLE)] = Label.HOLE


def classify_voxels(
    view: FrameView, oriented: Oriented, geometry: Geometry, config: TraversabilityConfig
) -> Classified:
    v = oriented.voxels
    b2c = view.base_from_camera
    voxel_labels = _classify(v.cloud, oriented.normals, geometry.slope_deg, config, b2c)
    table = np.concatenate([voxel_labels, [Label.NONE]]).astype(np.uint8)
    labels = table[v.pixel_voxel]
    _mark_below_ground(oriented.pixels, labels, config)
    return Classified(oriented.pixels, labels, Voxels(v.cloud, voxel_labels, v.pixel_voxel))


# --- open3d variant (clouds in the camera frame, as the thesis) -------------------------------------
def o3d_voxel(view: FrameView, pixels: BasePixels, leaf_m: float) -> Oriented:
    cam = open3d_naive.voxel_down_sample(pixels.points[pixels.valid].astype(np.float64), leaf_m)
    cloud = cam @ view.base_from_camera[:3, :3].T + view.base_from_camera[:3, 3]
    labels = np.full(cam.shape[0], Label.GROUND, np.uint8)
    return Oriented(pixels, Voxels(cloud, labels, NO_VOXELS.pixel_voxel), NO_NORMALS)


def o3d_outliers(view: FrameView, oriented: Oriented, config: OutlierConfig) -> Oriented:
    v = oriented.voxels
    keep = open3d_naive.remove_statistical_outlier(_camera_cloud(view, v), config.neighbours, config.std_multiplier)
    return replace(oriented, voxels=Voxels(v.cloud[keep], v.labels[keep], v.pixel_voxel))


def o3d_normals(view: FrameView, oriented: Oriented, config: NormalsConfig) -> Oriented:
    nrm = open3d_naive.estimate_normals(_camera_cloud(view, oriented.voxels), config.neighbours)
    normals_ = Normals(nrm @ view.base_from_camera[:3, :3].T, np.ones(nrm.shape[0], np.bool_))
    return replace(oriented, normals=normals_)


def o3d_classify(view: FrameView, oriented: Oriented, config: TraversabilityConfig, leaf_m: float) -> Classified:
    pixels, v = oriented.pixels, oriented.voxels
    voxel_labels = open3d_naive.classify(
        oriented.normals.normals_base @ view.base_from_camera[:3, :3], config.normal_limit_camera
    )
    labels = np.full(pixels.valid.shape, Label.NONE, np.uint8)
    labels[pixels.valid] = open3d_naive.pixel_labels(
        pixels.points[pixels.valid].astype(np.float64), _camera_cloud(view, v), voxel_labels, leaf_m
    )
    _mark_below_ground(pixels, labels, config)
    return Classified(pixels, labels, Voxels(v.cloud, voxel_labels, v.pixel_voxel))


# --- hole branch and costmap ------------------------------------------------------------------------
def find_holes(
    view: FrameView,
    classified: Classified,
    geometry: Geometry,
    config: HoleConfig,
    hole_leaf_m: float,
    reach_m: float,
    noise: AverageFilterConfig,
    amplitude_threshold: float = 0.0,
) -> Holes:
    """Zones and missing ground; ``reach_m`` is the pass-through's limit, ``noise`` the range noise model,
    ``amplitude_threshold`` the amplitude filter's (0: not applied, saturation cannot be told)."""
    h = config
    pixels, labels = classified.pixels, classified.labels
    model = geometry.ground(view)
    zones = geometry.zones(view.base_from_camera)
    # pixels that saw no ground through no fault of the ground: saturated, or ground too dim to keep
    blocking = None
    ranged = view.frame.valid & finite_points(view.frame.points)
    if h.saturated_occludes:
        blocking = holes.saturated_pixels(ranged, view.frame.amplitude, amplitude_threshold)
    if model is not None and h.dim_ground_sigmas > 0.0 and amplitude_threshold > 0.0:
        dim = holes.dim_ground_pixels(
            view.frame.points,
            ranged,
            pixels.returned,
            model,
            view.frame.amplitude,
            noise.noise_scale,
            noise.noise_floor_m,
            h.dim_ground_sigmas,
        )
        if dim is not None and dim.any():
            blocking = dim if blocking is None else blocking | dim
    holes.check_zones(
        zones,
        pixels.base,
        labels,
        model,
        leaf=hole_leaf_m,
        min_points=h.min_points,
        min_expected=h.zone_min_expected,
        max_occluded=h.zone_max_occluded,
        blocking=blocking,
    )
    cells: list[Cloud] = [holes.zone_cells(z, model, labels, h.cell_m) for z in zones if z.hole]
    evidence = np.zeros(pixels.valid.shape, np.bool_)
    if h.missing_ground and model is not None:
        far_reach = min(h.far_check_range_m, reach_m)
        far_model = geometry.ground(view, far_reach) if far_reach > h.check_range_m else None
        raw = holes.raw_tests(
            view.frame.points,
            pixels.returned,
            view.frame.amplitude,
            model,
            gap_margin_m=h.gap_range_margin_m,
            far_model=far_model,
            near_m=h.check_range_m,
            far_margin_m=h.far_margin_m,
            sigmas=h.far_noise_sigmas,
            noise_scale=noise.noise_scale,
            noise_floor_m=noise.noise_floor_m,
        )
        usable = raw.usable_gap if blocking is None else raw.usable_gap & ~blocking
        evidence = holes.missing_ground_evidence(labels, model, h.edge_margin_px, usable)
        cells.append(
            holes.hole_cells(
                evidence,
                model,
                cell_m=h.cell_m,
                min_cell_pixels=h.min_cell_pixels,
                min_cell_fraction=h.min_cell_fraction,
                min_hole_cells=h.min_hole_cells,
            )
        )
        below = labels == Label.HOLE
        if far_model is not None:
            with_ground = np.isfinite(far_model.expected_range) & (far_model.expected_range > h.check_range_m)
            far = holes.coherent(raw.far, with_ground, h.far_window_px, h.far_min_share)
            far = holes.keep_groups(far, h.far_min_pixels)
            evidence |= far
            cells.append(holes.evidence_cells(far, far_model, h.cell_m))
            if h.far_ray_cell_rays > 0 and far.any():
                raw_range = np.linalg.norm(view.frame.points, axis=-1)
                sigma = range_noise(view.frame.amplitude, far.shape, noise.noise_scale, noise.noise_floor_m)
                origin = view.base_from_camera[:3, 3]
                cells.append(
                    holes.ray_cells(
                        far,
                        raw_range,
                        sigma,
                        far_model,
                        origin,
                        h.cell_m,
                        h.far_ray_end_sigmas,
                        h.far_ray_cell_rays,
                        h.min_hole_cells,
                        h.far_ray_min_share,
                        h.far_ray_stop_reach_m,
                    )
                )
        if h.return_cell_points > 0 and below.any():
            below_xy = pixels.base[below][:, :2]
            cells.append(holes.return_cells(below_xy, h.cell_m, h.return_cell_points, h.min_hole_cells))
    all_cells = (
        np.unique(np.round(np.concatenate(cells) / h.cell_m - 0.5).astype(np.int64), axis=0)
        if cells
        else np.zeros((0, 2), np.int64)
    )
    cells_xy: Cloud = ((all_cells + 0.5) * h.cell_m).astype(np.float64) if all_cells.size else np.zeros((0, 2))
    result = holes.HoleResult(zones, cells_xy, h.cell_m, evidence)
    return Holes(classified, result, holes.marker_points(cells_xy, h.cell_m, h.marker_spacing_m, HOLE_MARK_HEIGHT_M))


def update_costmap(view: FrameView, found: Holes, costmap: RollingCostmap, config: CostmapConfig, grid: bool) -> Mapped:
    """Mark and clear the rolling costmap; ``grid``: the labels are full-resolution pixel labels."""
    c = found.classified
    odom_from_base = view.odom_from_camera @ invert(view.base_from_camera)

    def to_odom(p: Cloud) -> Cloud:
        out: Cloud = p @ odom_from_base[:3, :3].T + odom_from_base[:3, 3]
        return out

    obstacles, traversable = c.voxels.obstacles, c.voxels.traversable
    marks = obstacles
    if config.mark_full_resolution and grid and c.labels.size:
        marks = c.pixels.base[c.labels == Label.OBSTACLE]
    clearing = np.concatenate([obstacles, traversable])
    grid_ = costmap.update(
        view.odom_from_camera[:3, 3],
        odom_from_base[:3, 3],
        to_odom(marks),
        to_odom(clearing),
        to_odom(traversable),
        to_odom(found.points),
    )
    return Mapped(found, grid_)
