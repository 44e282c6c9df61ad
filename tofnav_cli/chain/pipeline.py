"""The chain of figure 14, built from the configuration as a list of stages, run frame by frame.

Grid variant (``normals.method = "grid"``, default): amplitude -> average -> jump edges -> pass-through
-> normals and classification on the image grid at full resolution -> voxel grid 0.08 m -> outlier
removal -> hole branch -> costmap. Thesis variant (``"knn"``): ... pass-through -> voxel grid -> outlier
removal -> normals from the k nearest neighbours -> classification -> hole branch -> costmap. Naive
Open3D variant (``"open3d"``): ... pass-through -> Open3D's voxel_down_sample, remove_statistical_outlier,
estimate_normals (KNN) and the thesis's camera-frame normal limit (chain/open3d_naive.py) -> hole branch
-> costmap.
Every frame reports the points left after each stage and the milliseconds each stage took.

The stages are the typed functions of ``chain/stages.py``; :class:`StageList` composes them so that
each stage's output type is the next one's input type, and one factory per variant builds the list.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from typing import Generic, TypeVar

import numpy as np
import numpy.typing as npt

from tofnav_cli.chain import holes
from tofnav_cli.chain import stages as st
from tofnav_cli.chain.average import TemporalAverage
from tofnav_cli.config import Config, OutlierConfig
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.core.recording_time import since_start
from tofnav_cli.core.transforms import TransformBuffer
from tofnav_cli.errors import InputError
from tofnav_cli.mapping.costmap import CostmapGrid, RollingCostmap

Matrix = npt.NDArray[np.float64]
Cloud = npt.NDArray[np.float64]
In = TypeVar("In")
Out = TypeVar("Out")
Next = TypeVar("Next")
WithVoxels = TypeVar("WithVoxels", st.Oriented, st.Classified)


@dataclass
class FrameResult:
    """What the chain produced for one frame. Clouds are in base_footprint unless named otherwise."""

    index: int
    stamp_ns: int
    frame_id: str
    filtered: npt.NDArray[np.float32]  # H x W x 3 camera frame, NaN where removed
    labels: npt.NDArray[np.uint8]  # H x W, io.labels.Label values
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


@dataclass(frozen=True)
class Stage(Generic[In, Out]):
    """One named stage; ``count`` gives the points it leaves; an unorganized frame reports
    ``unorganized_skip`` as the part of the stage it skipped."""

    name: str
    run: Callable[[st.FrameView, In], Out]
    count: Callable[[Out], int]
    unorganized_skip: str | None = None


class StageLog:
    """The points left after each stage of one frame and the milliseconds each took."""

    def __init__(self, counts: dict[str, int]) -> None:
        self.counts = counts
        self.ms: dict[str, float] = {}

    def run(self, stage: Stage[In, Out], view: st.FrameView, value: In) -> Out:
        start = time.perf_counter()
        out = stage.run(view, value)
        self.counts[stage.name] = stage.count(out)
        self.ms[stage.name] = (time.perf_counter() - start) * 1e3
        return out


@dataclass(frozen=True)
class StageList(Generic[Out]):
    """Stages composed in order from a frame's pixels to ``Out``."""

    names: tuple[str, ...]
    unorganized_skips: tuple[str, ...]
    run: Callable[[st.FrameView, st.Pixels, StageLog], Out]

    @staticmethod
    def start() -> StageList[st.Pixels]:
        return StageList((), (), lambda _view, pixels, _log: pixels)

    def then(self, stage: Stage[Out, Next]) -> StageList[Next]:
        before = self.run

        def run(view: st.FrameView, pixels: st.Pixels, log: StageLog) -> Next:
            return log.run(stage, view, before(view, pixels, log))

        skips = (*self.unorganized_skips, stage.unorganized_skip) if stage.unorganized_skip else self.unorganized_skips
        return StageList((*self.names, stage.name), skips, run)

    def then_if(self, enabled: bool, stage: Stage[Out, Out]) -> StageList[Out]:
        return self.then(stage) if enabled else self


@dataclass
class RunState:
    """What the stages keep from frame to frame."""

    average: TemporalAverage
    costmap: RollingCostmap
    geometry: st.Geometry

    @staticmethod
    def from_config(config: Config, geometry: st.Geometry | None = None) -> RunState:
        """Fresh state; ``geometry`` (its caches depend only on the configuration) may be another run's."""
        return RunState(
            st.temporal_average(config.average_filter),
            st.rolling_costmap(config.costmap, config.robot.footprint),
            geometry or st.Geometry(config.traversability, config.holes, config.pass_through),
        )


def outlier_stage(config: OutlierConfig) -> Stage[WithVoxels, WithVoxels]:
    """Statistical outlier removal on the voxels (tofnav's own, PCL's semantics)."""
    return Stage(
        "outliers", lambda _v, x: replace(x, voxels=st.remove_outliers(x.voxels, config)), lambda x: x.voxels.count()
    )


def pixel_stages(config: Config, state: RunState) -> StageList[st.BasePixels]:
    """The pixel filters and the pass-through, shared by every variant."""
    a, j, p = config.amplitude_filter, config.jump_edge, config.pass_through
    average = state.average
    return (
        StageList.start()
        .then_if(a.enabled, Stage("amplitude", lambda v, x: st.amplitude(v, x, a), st.Pixels.count))
        .then_if(
            config.average_filter.enabled,
            Stage("average", lambda v, x: st.average(v, x, average), st.Pixels.count, "average"),
        )
        .then_if(j.enabled, Stage("jump_edge", lambda v, x: st.jump_edge(v, x, j), st.Pixels.count, "jump_edge"))
        .then(Stage("pass_through", lambda v, x: st.pass_through(v, x, p), st.BasePixels.count))
    )


def grid_stages(config: Config, state: RunState) -> StageList[st.Classified]:
    """Normals and classification on the image grid at full resolution, then voxels per class."""
    n, t, o, leaf = config.normals, config.traversability, config.outliers, config.voxel.obstacle_leaf_m
    noise, reach = config.average_filter, config.pass_through
    min_jump = config.jump_edge.min_jump_m if config.jump_edge.enabled else None
    geometry = state.geometry
    return (
        pixel_stages(config, state)
        .then(Stage("normals", lambda v, x: st.grid_normals(v, x, n), lambda x: x.normals.count(), "normals(grid)"))
        .then(Stage("classify", lambda v, x: st.classify_pixels(v, x, geometry, t), st.Classified.obstacle_pixels))
        .then(Stage("voxel", lambda _v, x: st.voxel_classified(x, leaf), lambda x: x.voxels.count()))
        .then_if(o.enabled, outlier_stage(o))
        .then_if(
            t.dim_obstacle_sigmas > 0.0,
            Stage(
                "dim_obstacles",
                lambda v, x: st.dim_obstacles(v, x, t, noise, reach, min_jump),
                st.Classified.obstacle_pixels,
                "dim_obstacles",
            ),
        )
    )


def knn_stages(config: Config, state: RunState) -> StageList[st.Classified]:
    """The thesis order: voxels of the filtered cloud, outliers, k-NN normals, classification."""
    n, t, o, leaf = config.normals, config.traversability, config.outliers, config.voxel.obstacle_leaf_m
    geometry = state.geometry
    return (
        pixel_stages(config, state)
        .then(Stage("voxel", lambda v, x: st.voxel_cloud(v, x, leaf), lambda x: x.voxels.count()))
        .then_if(o.enabled, outlier_stage(o))
        .then(Stage("normals", lambda v, x: st.knn_normals(v, x, n), lambda x: x.normals.count()))
        .then(
            Stage(
                "classify",
                lambda v, x: st.classify_voxels(v, x, geometry, t),
                lambda x: x.voxels.obstacle_count(),
            )
        )
    )


def open3d_stages(config: Config, state: RunState) -> StageList[st.Classified]:
    """The thesis obstacle branch called naively through Open3D."""
    n, t, o, leaf = config.normals, config.traversability, config.outliers, config.voxel.obstacle_leaf_m
    return (
        pixel_stages(config, state)
        .then(Stage("voxel", lambda v, x: st.o3d_voxel(v, x, leaf), lambda x: x.voxels.count()))
        .then_if(o.enabled, Stage("outliers", lambda v, x: st.o3d_outliers(v, x, o), lambda x: x.voxels.count()))
        .then(Stage("normals", lambda v, x: st.o3d_normals(v, x, n), lambda x: x.normals.count()))
        .then(Stage("classify", lambda v, x: st.o3d_classify(v, x, t, leaf), lambda x: x.voxels.obstacle_count()))
    )


VARIANTS: dict[str, Callable[[Config, RunState], StageList[st.Classified]]] = {
    "grid": grid_stages,
    "knn": knn_stages,
    "open3d": open3d_stages,
}


def chain_stages(config: Config, state: RunState) -> StageList[st.Mapped]:
    """The configured variant followed by the hole branch and the costmap."""
    method = config.normals.method
    if method not in VARIANTS:
        raise InputError(f"configuration normals.method = {method!r}: expected 'grid', 'knn' or 'open3d'")
    h, c = config.holes, config.costmap
    hole_leaf, reach, noise = config.voxel.hole_leaf_m, config.pass_through.max_m, config.average_filter
    a = config.amplitude_filter
    amplitude_threshold = float(a.threshold) if a.enabled else 0.0
    geometry, costmap, grid = state.geometry, state.costmap, method == "grid"
    return (
        VARIANTS[method](config, state)
        .then(
            Stage(
                "holes",
                lambda v, x: st.find_holes(v, x, geometry, h, hole_leaf, reach, noise, amplitude_threshold),
                st.Holes.count,
                "missing_ground" if h.missing_ground else None,
            )
        )
        .then(Stage("costmap", lambda v, x: st.update_costmap(v, x, costmap, c, grid), st.Mapped.count))
    )


class Chain:
    """The configured stages plus the per-run state (average buffer, rolling costmap, cached geometry).

    ``shares_geometry``: a chain of the same configuration whose geometry caches (slope limit, ground
    models) this one uses too, as the kernels' warm-up does with the run's chain.
    """

    def __init__(self, config: Config, camera: CameraModel | None = None, shares_geometry: Chain | None = None) -> None:
        self.config = config
        self.camera = camera
        geometry: st.Geometry | None = None
        if shares_geometry is not None and shares_geometry.config == config:
            geometry = shares_geometry.state.geometry
        self.state: RunState = RunState.from_config(config, geometry)
        self.stages = chain_stages(config, self.state)

    @property
    def stage_names(self) -> list[str]:
        return list(self.stages.names)

    def process(self, frame: ToFFrame, base_from_camera: Matrix, odom_from_base: Matrix) -> FrameResult:
        """Run every stage on one frame with its transforms (camera -> base, base -> odom at its stamp)."""
        camera = frame.camera if frame.camera is not None or not frame.organized else self.camera
        view = st.FrameView(frame, camera, base_from_camera, odom_from_base @ base_from_camera)
        pixels = st.initial_pixels(frame)
        log = StageLog({"input": pixels.count()})
        mapped = self.stages.run(view, pixels, log)
        found, classified = mapped.holes, mapped.holes.classified
        voxels, kept = classified.voxels, classified.pixels
        counts = log.counts
        counts["obstacle_points"] = int(voxels.obstacles.shape[0])
        counts["traversable_points"] = int(voxels.traversable.shape[0])
        for zone in found.result.zones:
            counts[f"hole_{zone.name}"] = int(zone.hole)
        counts["hole_cells"] = int(found.result.cells_xy.shape[0])
        labels = classified.labels
        if labels.shape != pixels.valid.shape:
            labels = np.zeros(pixels.valid.shape, np.uint8)
        filtered = np.array(kept.points, np.float32)  # a copy, NaN where removed
        filtered[~kept.valid] = np.nan
        return FrameResult(
            index=frame.index,
            stamp_ns=frame.stamp_ns,
            frame_id=frame.frame_id,
            filtered=filtered,
            labels=labels,
            obstacles=voxels.obstacles,
            traversable=voxels.traversable,
            hole_points=found.points,
            holes=found.result,
            costmap=mapped.costmap,
            base_from_camera=base_from_camera,
            odom_from_base=odom_from_base,
            counts=counts,
            ms=log.ms,
            skipped=sorted(set(self.stages.unorganized_skips)) if not view.organized else [],
        )


def frame_transforms(
    tf: TransformBuffer, frame: ToFFrame, config: Config, start_ns: int | None = None
) -> tuple[Matrix, Matrix]:
    """(base <- camera, odom <- base) at the frame's stamp; one InputError naming the frames if missing,
    its time in seconds since the recording's start ``start_ns`` (as every time flag counts)."""
    base, odom = config.frames.base_frame, config.frames.odom_frame
    camera_frame = frame.frame_id or config.camera.frame_id
    try:
        base_from_camera = tf.lookup(base, camera_frame, frame.stamp_ns)
        odom_from_base = tf.lookup(odom, base, frame.stamp_ns)
    except InputError as error:
        raise InputError(
            f"frame {frame.index} ({_frame_time(frame.stamp_ns, start_ns)}): "
            f"no transform {odom} <- {base} <- {camera_frame}: {error}; {_transform_hint(tf, frame, config)}"
        ) from None
    return base_from_camera, odom_from_base


def _frame_time(stamp_ns: int, start_ns: int | None) -> str:
    absolute = f"@{stamp_ns / 1e9:.3f}"
    return absolute if start_ns is None else f"{since_start(stamp_ns, start_ns)} since the start, {absolute}"


def _transform_hint(tf: TransformBuffer, frame: ToFFrame, config: Config) -> str:
    """What to pass for the part of the transforms the recording lacks."""
    base, odom = config.frames.base_frame, config.frames.odom_frame
    camera_frame = frame.frame_id or config.camera.frame_id
    hints = []
    if not tf.can_lookup(base, camera_frame):
        hints.append(
            f"for the camera transform pass --calib DIR with an extrinsics file (parent_frame {base}, "
            f"child_frame {camera_frame}), or set frames.static_sensor = true and a frames.tf_chain ending in "
            f"{camera_frame}"
        )
    if not tf.can_lookup(odom, base):
        hints.append(f"for a sensor that does not move set frames.static_sensor = true ({odom} = {base})")
    return "; ".join(hints) if hints else "the transform is missing at this stamp"


def run_chain(
    frames: Iterable[ToFFrame], tf: TransformBuffer, config: Config, camera: CameraModel | None = None
) -> Iterator[FrameResult]:
    """Process frames one by one (streamed: memory does not grow with the number of frames)."""
    chain = Chain(config, camera)
    for frame in frames:
        base_from_camera, odom_from_base = frame_transforms(tf, frame, config)
        yield chain.process(frame, base_from_camera, odom_from_base)
