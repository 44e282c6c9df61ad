"""The chain of figure 14, built from the configuration as a list of stages, run frame by frame.

Grid variant (``normals.method = "grid"``, default): amplitude -> average -> jump edges -> pass-through
-> normals and classification on the image grid at full resolution -> voxel grid 0.08 m -> outlier
removal -> hole branch -> costmap. Thesis variant (``"knn"``): ... pass-through -> voxel grid -> outlier
removal -> normals from the k nearest neighbours -> classification -> hole branch -> costmap. Naive
Open3D variant (``"open3d"``): ... pass-through -> Open3D's voxel_down_sample, remove_statistical_outlier,
estimate_normals (KNN) and the thesis's camera-frame normal limit (chain/open3d_naive.py) -> hole branch
-> costmap.
Every frame reports the points left after each stage and the milliseconds each stage took.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from tofnav_cli.chain import filters, holes, normals, open3d_naive, outliers, traversability, voxel
from tofnav_cli.chain.average import TemporalAverage
from tofnav_cli.chain.traversability import GROUND, HOLE, NONE, OBSTACLE
from tofnav_cli.config import Config
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.core.transforms import TransformBuffer, invert
from tofnav_cli.errors import InputError
from tofnav_cli.mapping.costmap import CostmapGrid, RollingCostmap

Matrix = npt.NDArray[np.float64]
Cloud = npt.NDArray[np.float64]
GRID_STAGES = ("average", "jump_edge", "missing_ground")
HOLE_MARK_HEIGHT_M = 0.05  # hole marker points sit in the lowest costmap voxel


@dataclass
class FrameResult:
    """What the chain produced for one frame. Clouds are in base_footprint unless named otherwise."""

    index: int
    stamp_ns: int
    frame_id: str
    filtered: npt.NDArray[np.float32]  # H x W x 3 camera frame, NaN where removed
    labels: npt.NDArray[
        np.uint8
    ]  # H x W, traversability labels (0 none, 1 ground, 2 obstacle, 3 hole, 4 overhead)
    obstacles: Cloud
    traversable: Cloud
    hole_points: Cloud
    holes: holes.HoleResult
    costmap: CostmapGrid
    base_from_camera: Matrix
    odom_from_base: Matrix
    counts: dict[str, int] = field(default_factory=dict)
    ms: dict[str, float] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)


@dataclass
class _State:
    frame: ToFFrame
    points: npt.NDArray[np.float32]
    valid: npt.NDArray[np.bool_]
    base_from_camera: Matrix
    odom_from_camera: Matrix
    returned: npt.NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), np.bool_))
    base: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0, 3)))
    labels: npt.NDArray[np.uint8] = field(default_factory=lambda: np.zeros((0, 0), np.uint8))
    normals_base: npt.NDArray[np.float64] | None = None
    has_normal: npt.NDArray[np.bool_] | None = None
    span: npt.NDArray[np.float32] | None = None
    obstacles: Cloud = field(default_factory=lambda: np.zeros((0, 3)))
    traversable: Cloud = field(default_factory=lambda: np.zeros((0, 3)))
    voxel_cloud: Cloud = field(default_factory=lambda: np.zeros((0, 3)))
    voxel_labels: npt.NDArray[np.uint8] = field(default_factory=lambda: np.zeros(0, np.uint8))
    pixel_voxel: npt.NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))
    hole_result: holes.HoleResult | None = None
    hole_points: Cloud = field(default_factory=lambda: np.zeros((0, 3)))
    costmap: CostmapGrid | None = None
    skipped: list[str] = field(default_factory=list)

    @property
    def organized(self) -> bool:
        return bool(self.frame.organized and self.points.shape[0] > 1 and self.frame.camera is not None)


Stage = tuple[str, Callable[[_State], int]]


class Chain:
    """The configured stages plus the per-run state (average buffer, rolling costmap, cached geometry)."""

    def __init__(self, config: Config, camera: CameraModel | None = None) -> None:
        self.config = config
        self.camera = camera
        self.average = TemporalAverage(
            config.average_filter.buffer_frames,
            config.average_filter.max_disagreement_m,
            config.average_filter.min_frames,
            noise_scale=config.average_filter.noise_scale,
            noise_floor_m=config.average_filter.noise_floor_m,
            noise_sigmas=config.average_filter.noise_sigmas,
            systematic_m=config.average_filter.systematic_m,
        )
        c = config.costmap
        self.costmap = RollingCostmap(
            c.resolution_m,
            c.width_m,
            c.z_resolution_m,
            c.max_obstacle_height_m,
            c.raytrace_range_m,
            c.obstacle_range_m,
            config.robot.footprint,
            c.inflation_radius_m,
            c.cost_scaling_factor,
            c.min_points_per_cell,
        )
        self._ground_cache: dict[tuple[bytes, int, float], holes.GroundModel] = {}
        self._slope_cache: dict[bytes, float] = {}
        self.stages = self.build_stages()

    @property
    def stage_names(self) -> list[str]:
        return [name for name, _ in self.stages]

    def build_stages(self) -> list[Stage]:
        cfg = self.config
        stages: list[Stage] = []
        if cfg.amplitude_filter.enabled:
            stages.append(("amplitude", self._amplitude))
        if cfg.average_filter.enabled:
            stages.append(("average", self._average))
        if cfg.jump_edge.enabled:
            stages.append(("jump_edge", self._jump_edge))
        stages.append(("pass_through", self._pass_through))
        method = cfg.normals.method
        if method == "grid":
            stages += [
                ("normals", self._grid_normals),
                ("classify", self._classify_grid),
                ("voxel", self._voxel_classified),
            ]
            if cfg.outliers.enabled:
                stages.append(("outliers", self._outliers))
        elif method == "knn":
            stages.append(("voxel", self._voxel_cloud))
            if cfg.outliers.enabled:
                stages.append(("outliers", self._outliers))
            stages += [("normals", self._knn_normals), ("classify", self._classify_knn)]
        elif method == "open3d":
            stages.append(("voxel", self._o3d_voxel))
            if cfg.outliers.enabled:
                stages.append(("outliers", self._o3d_outliers))
            stages += [("normals", self._o3d_normals), ("classify", self._o3d_classify)]
        else:
            raise InputError(f"configuration normals.method = {method!r}: expected 'grid', 'knn' or 'open3d'")
        stages += [("holes", self._holes), ("costmap", self._costmap)]
        return stages

    # --- geometry helpers -------------------------------------------------------------------------
    def _slope(self, base_from_camera: Matrix) -> float:
        key = base_from_camera[:3, :3].round(9).tobytes()
        if key not in self._slope_cache:
            t = self.config.traversability
            self._slope_cache[key] = traversability.slope_limit_deg(
                t.max_slope_deg, t.normal_limit_camera, base_from_camera
            )
        return self._slope_cache[key]

    def _ground(self, state: _State, reach: float | None = None) -> holes.GroundModel | None:
        camera = state.frame.camera
        if not state.organized or camera is None:
            return None
        if reach is None:
            reach = min(self.config.holes.check_range_m, self.config.pass_through.max_m)
        key = (state.base_from_camera.round(9).tobytes(), hash(camera), reach)
        if key not in self._ground_cache:
            self._ground_cache[key] = holes.ground_model(camera.pixel_rays(), state.base_from_camera, reach)
        return self._ground_cache[key]

    def _zones(self, base_from_camera: Matrix) -> list[holes.Zone]:
        h = self.config.holes
        if len(h.zone_base_x_m) == 2:
            zx = (float(h.zone_base_x_m[0]), float(h.zone_base_x_m[1]))
        else:
            zx = holes.thesis_zone_x(h.zone_z_m, base_from_camera)
        return holes.make_zones(zx, h.zone_width_m)

    # --- stages (each returns the points it leaves) -----------------------------------------------
    def _amplitude(self, s: _State) -> int:
        s.valid = filters.amplitude_filter(s.valid, s.frame.amplitude, self.config.amplitude_filter.threshold)
        s.returned = s.valid.copy()
        return int(s.valid.sum())

    def _average(self, s: _State) -> int:
        if not s.organized or s.frame.camera is None:
            s.skipped.append("average")
            return int(s.valid.sum())
        s.points, s.valid = self.average.apply(
            s.points, s.valid, s.odom_from_camera, s.frame.camera, s.frame.amplitude
        )
        return int(s.valid.sum())

    def _jump_edge(self, s: _State) -> int:
        if not s.organized:
            s.skipped.append("jump_edge")
            return int(s.valid.sum())
        j = self.config.jump_edge
        s.valid = filters.jump_edge_filter(s.valid, s.points, j.max_angle_deg, j.min_jump_m)
        return int(s.valid.sum())

    def _pass_through(self, s: _State) -> int:
        p = self.config.pass_through
        s.valid, s.points, s.base = filters.pass_through_to_base(
            s.valid, s.points, p.min_m, p.max_m, s.base_from_camera
        )
        return int(s.valid.sum())

    def _grid_normals(self, s: _State) -> int:
        camera = s.frame.camera
        if not s.organized or camera is None:
            s.skipped.append("normals(grid)")
            return self._knn_pixel_normals(s)
        n = self.config.normals
        heights = np.where(s.valid, s.base[..., 2], 0.0).astype(np.float32)
        nrm, has, span = normals.grid_normals(
            s.points,
            s.valid,
            heights,
            0.5 * (camera.fx + camera.fy),
            n.radius_m,
            n.max_half_window_px,
            n.min_neighbours,
        )
        s.normals_base = nrm @ s.base_from_camera[:3, :3].T
        if n.open_top_edge:
            # a face in the top rows may continue above the view: its height is not known to be a step
            span = span.copy()
            span[: n.max_half_window_px] = np.inf
        s.has_normal, s.span = has, span
        return int(has.sum())

    def _knn_pixel_normals(self, s: _State) -> int:
        """Normals of an unorganized cloud from its k nearest neighbours (no image grid)."""
        pts = s.points[s.valid].astype(np.float64)
        nrm, _ = normals.knn_normals(pts, self.config.normals.neighbours)
        full = np.full(s.points.shape, np.nan)
        full[s.valid] = nrm
        s.normals_base = full @ s.base_from_camera[:3, :3].T
        s.has_normal = s.valid & np.isfinite(full).all(axis=-1)
        s.span = None
        return int(s.has_normal.sum())

    def _classify_grid(self, s: _State) -> int:
        t = self.config.traversability
        assert s.normals_base is not None and s.has_normal is not None
        s.labels = traversability.classify(
            s.base[..., 2],
            s.normals_base,
            s.has_normal,
            s.span,
            self._slope(s.base_from_camera),
            t.max_step_m,
            t.robot_height_m,
            t.ground_tolerance_m,
            t.min_face_height_m,
        )
        s.labels[~s.valid] = NONE
        return int((s.labels == OBSTACLE).sum())

    def _voxel_classified(self, s: _State) -> int:
        """Voxel grid of the classified cloud, one set of voxels per class (obstacle, ground)."""
        s.voxel_cloud, s.voxel_labels, s.pixel_voxel = voxel.voxel_downsample_classes(
            s.base, s.labels, (OBSTACLE, GROUND), self.config.voxel.obstacle_leaf_m
        )
        self._split(s)
        return int(s.voxel_cloud.shape[0])

    def _voxel_cloud(self, s: _State) -> int:
        """The thesis voxel grid on the filtered cloud (camera frame, as PCL on the camera's cloud)."""
        cam = s.points[s.valid].astype(np.float64)
        cents, inverse, _ = voxel.voxel_downsample(cam, self.config.voxel.obstacle_leaf_m)
        s.pixel_voxel = np.full(s.valid.shape, -1, np.intp)
        s.pixel_voxel[s.valid] = inverse
        s.voxel_cloud = cents @ s.base_from_camera[:3, :3].T + s.base_from_camera[:3, 3]
        s.voxel_labels = np.full(cents.shape[0], GROUND, np.uint8)
        return int(cents.shape[0])

    def _outliers(self, s: _State) -> int:
        o = self.config.outliers
        keep = outliers.statistical_outliers(s.voxel_cloud, o.neighbours, o.std_multiplier)
        remap = np.full(keep.size + 1, -1, np.intp)
        remap[:-1][keep] = np.arange(int(keep.sum()))
        s.pixel_voxel = remap[s.pixel_voxel]
        s.voxel_cloud, s.voxel_labels = s.voxel_cloud[keep], s.voxel_labels[keep]
        if s.labels.size and self.config.normals.method != "grid":
            s.labels[(s.pixel_voxel < 0) & np.isin(s.labels, (OBSTACLE, GROUND))] = NONE
        self._split(s)
        return int(keep.sum())

    def _knn_normals(self, s: _State) -> int:
        cam = (s.voxel_cloud - s.base_from_camera[:3, 3]) @ s.base_from_camera[:3, :3]
        nrm, _ = normals.knn_normals(cam, self.config.normals.neighbours)
        s.normals_base = nrm @ s.base_from_camera[:3, :3].T
        has: npt.NDArray[np.bool_] = np.asarray(np.isfinite(nrm).all(axis=1))
        s.has_normal = has
        return int(has.sum())

    def _classify_knn(self, s: _State) -> int:
        t = self.config.traversability
        assert s.normals_base is not None and s.has_normal is not None
        s.voxel_labels = traversability.classify(
            s.voxel_cloud[:, 2],
            s.normals_base,
            s.has_normal,
            None,
            self._slope(s.base_from_camera),
            t.max_step_m,
            t.robot_height_m,
            t.ground_tolerance_m,
            t.min_face_height_m,
        )
        table = np.concatenate([s.voxel_labels, [NONE]]).astype(np.uint8)
        s.labels = table[s.pixel_voxel]
        with np.errstate(invalid="ignore"):
            below = s.valid & (s.base[..., 2] < -t.ground_tolerance_m)
        s.labels[below & (s.labels != OBSTACLE)] = HOLE
        self._split(s)
        return int((s.voxel_labels == OBSTACLE).sum())

    # --- the naive Open3D branch (clouds in the camera frame, as the thesis) ------------------------
    def _camera_cloud(self, s: _State) -> Cloud:
        cam: Cloud = (s.voxel_cloud - s.base_from_camera[:3, 3]) @ s.base_from_camera[:3, :3]
        return cam

    def _o3d_voxel(self, s: _State) -> int:
        cam = open3d_naive.voxel_down_sample(s.points[s.valid].astype(np.float64), self.config.voxel.obstacle_leaf_m)
        s.voxel_cloud = cam @ s.base_from_camera[:3, :3].T + s.base_from_camera[:3, 3]
        s.voxel_labels = np.full(cam.shape[0], GROUND, np.uint8)
        return int(cam.shape[0])

    def _o3d_outliers(self, s: _State) -> int:
        o = self.config.outliers
        keep = open3d_naive.remove_statistical_outlier(self._camera_cloud(s), o.neighbours, o.std_multiplier)
        s.voxel_cloud, s.voxel_labels = s.voxel_cloud[keep], s.voxel_labels[keep]
        return int(keep.sum())

    def _o3d_normals(self, s: _State) -> int:
        nrm = open3d_naive.estimate_normals(self._camera_cloud(s), self.config.normals.neighbours)
        s.normals_base = nrm @ s.base_from_camera[:3, :3].T
        s.has_normal = np.ones(nrm.shape[0], np.bool_)
        return int(nrm.shape[0])

    def _o3d_classify(self, s: _State) -> int:
        t = self.config.traversability
        assert s.normals_base is not None
        s.voxel_labels = open3d_naive.classify(s.normals_base @ s.base_from_camera[:3, :3], t.normal_limit_camera)
        s.labels = np.full(s.valid.shape, NONE, np.uint8)
        s.labels[s.valid] = open3d_naive.pixel_labels(
            s.points[s.valid].astype(np.float64),
            self._camera_cloud(s),
            s.voxel_labels,
            self.config.voxel.obstacle_leaf_m,
        )
        # tofnav's hole branch reads pixels below the ground plane as seeing into a hole (as for knn)
        with np.errstate(invalid="ignore"):
            below = s.valid & (s.base[..., 2] < -t.ground_tolerance_m)
        s.labels[below & (s.labels != OBSTACLE)] = HOLE
        self._split(s)
        return int((s.voxel_labels == OBSTACLE).sum())

    def _split(self, s: _State) -> None:
        s.obstacles = s.voxel_cloud[s.voxel_labels == OBSTACLE]
        s.traversable = s.voxel_cloud[s.voxel_labels == GROUND]

    def _holes(self, s: _State) -> int:
        h = self.config.holes
        model = self._ground(s)
        zones = self._zones(s.base_from_camera)
        holes.check_zones(
            zones,
            s.base,
            s.labels,
            model,
            self.config.voxel.hole_leaf_m,
            h.min_points,
            h.zone_min_expected,
            h.zone_max_occluded,
        )
        cells: list[Cloud] = [holes.zone_cells(z, model, s.labels, h.cell_m) for z in zones if z.hole]
        evidence = np.zeros(s.valid.shape, np.bool_)
        if h.missing_ground and model is not None:
            far_reach = min(h.far_check_range_m, self.config.pass_through.max_m)
            far_model = self._ground(s, far_reach) if far_reach > h.check_range_m else None
            a = self.config.average_filter
            raw = holes.raw_tests(
                s.frame.points,
                s.returned,
                s.frame.amplitude,
                model,
                h.gap_range_margin_m,
                far_model,
                h.check_range_m,
                h.far_margin_m,
                h.far_noise_sigmas,
                a.noise_scale,
                a.noise_floor_m,
            )
            evidence = holes.missing_ground_evidence(s.labels, model, h.edge_margin_px, raw.usable_gap)
            cells.append(
                holes.hole_cells(
                    evidence, model, h.cell_m, h.min_cell_pixels, h.min_cell_fraction, h.min_hole_cells
                )
            )
            if far_model is not None:
                far = holes.keep_groups(raw.far, h.far_min_pixels)
                evidence |= far
                cells.append(holes.evidence_cells(far, far_model, h.cell_m))
        elif h.missing_ground:
            s.skipped.append("missing_ground")
        all_cells = (
            np.unique(np.round(np.concatenate(cells) / h.cell_m - 0.5).astype(np.int64), axis=0)
            if cells
            else np.zeros((0, 2), np.int64)
        )
        cells_xy: Cloud = (
            ((all_cells + 0.5) * h.cell_m).astype(np.float64) if all_cells.size else np.zeros((0, 2))
        )
        s.hole_result = holes.HoleResult(zones, cells_xy, h.cell_m, evidence)
        s.hole_points = holes.marker_points(cells_xy, h.cell_m, h.marker_spacing_m, HOLE_MARK_HEIGHT_M)
        return int(cells_xy.shape[0])

    def _costmap(self, s: _State) -> int:
        odom_from_base = s.odom_from_camera @ invert(s.base_from_camera)

        def to_odom(p: Cloud) -> Cloud:
            out: Cloud = p @ odom_from_base[:3, :3].T + odom_from_base[:3, 3]
            return out

        origin = s.odom_from_camera[:3, 3]
        marks = s.obstacles
        if (
            self.config.costmap.mark_full_resolution
            and self.config.normals.method == "grid"
            and s.labels.size
        ):
            marks = s.base[s.labels == OBSTACLE]
        clearing = np.concatenate([s.obstacles, s.traversable])
        s.costmap = self.costmap.update(
            origin,
            odom_from_base[:3, 3],
            to_odom(marks),
            to_odom(clearing),
            to_odom(s.traversable),
            to_odom(s.hole_points),
        )
        return int(s.costmap.lethal.sum())

    # --- running ------------------------------------------------------------------------------------
    def process(self, frame: ToFFrame, base_from_camera: Matrix, odom_from_base: Matrix) -> FrameResult:
        """Run every stage on one frame with its transforms (camera -> base, base -> odom at its stamp)."""
        if frame.camera is None and self.camera is not None and frame.organized:
            frame.camera = self.camera
        valid = frame.valid & np.isfinite(frame.points).all(axis=-1)
        state = _State(
            frame,
            frame.points.astype(np.float32),
            valid,
            base_from_camera,
            odom_from_base @ base_from_camera,
            valid.copy(),
        )
        counts: dict[str, int] = {"input": int(valid.sum())}
        ms: dict[str, float] = {}
        for name, stage in self.stages:
            start = time.perf_counter()
            counts[name] = stage(state)
            ms[name] = (time.perf_counter() - start) * 1e3
        assert state.hole_result is not None and state.costmap is not None
        counts["obstacle_points"] = int(state.obstacles.shape[0])
        counts["traversable_points"] = int(state.traversable.shape[0])
        for zone in state.hole_result.zones:
            counts[f"hole_{zone.name}"] = int(zone.hole)
        counts["hole_cells"] = int(state.hole_result.cells_xy.shape[0])
        labels = state.labels if state.labels.shape == valid.shape else np.zeros(valid.shape, np.uint8)
        return FrameResult(
            index=frame.index,
            stamp_ns=frame.stamp_ns,
            frame_id=frame.frame_id,
            filtered=np.where(state.valid[..., None], state.points, np.nan).astype(np.float32),
            labels=labels,
            obstacles=state.obstacles,
            traversable=state.traversable,
            hole_points=state.hole_points,
            holes=state.hole_result,
            costmap=state.costmap,
            base_from_camera=base_from_camera,
            odom_from_base=odom_from_base,
            counts=counts,
            ms=ms,
            skipped=sorted(set(state.skipped)),
        )


def frame_transforms(tf: TransformBuffer, frame: ToFFrame, config: Config) -> tuple[Matrix, Matrix]:
    """(base <- camera, odom <- base) at the frame's stamp; one InputError naming the frames if missing."""
    base, odom = config.frames.base_frame, config.frames.odom_frame
    camera_frame = frame.frame_id or config.camera.frame_id
    try:
        base_from_camera = tf.lookup(base, camera_frame, frame.stamp_ns)
        odom_from_base = tf.lookup(odom, base, frame.stamp_ns)
    except InputError as error:
        raise InputError(
            f"frame {frame.index} (t={frame.stamp_ns / 1e9:.3f} s): "
            f"no transform {odom} <- {base} <- {camera_frame}: {error}"
        ) from None
    return base_from_camera, odom_from_base


def run_chain(
    frames: Iterable[ToFFrame], tf: TransformBuffer, config: Config, camera: CameraModel | None = None
) -> Iterator[FrameResult]:
    """Process frames one by one (streamed: memory does not grow with the number of frames)."""
    chain = Chain(config, camera)
    for frame in frames:
        base_from_camera, odom_from_base = frame_transforms(tf, frame, config)
        yield chain.process(frame, base_from_camera, odom_from_base)
