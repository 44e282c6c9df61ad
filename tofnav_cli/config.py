"""The resolved configuration: thesis defaults < ``--config FILE.toml`` < flags.

Every parameter of the method lives here once, with its unit and the thesis section it comes from
("Outdoor Mobile Robot Navigation using a ToF camera", UPC 2012). Stages take the section of this
configuration they need; nothing else in the package holds a thesis value.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tofnav_cli.errors import InputError


def param(default: Any, unit: str, section: str, doc: str) -> Any:
    """A configuration field with its unit, its thesis section and a one-line meaning."""
    if isinstance(default, list | tuple):
        value = list(default)
        return field(default_factory=lambda: list(value), metadata={"unit": unit, "section": section, "doc": doc})
    return field(default=default, metadata={"unit": unit, "section": section, "doc": doc})


@dataclass
class CameraConfig:
    width: int = param(204, "px", "4.2", "image width of the PMD CamCube 3.0")
    height: int = param(204, "px", "4.2", "image height of the PMD CamCube 3.0")
    modulation_frequency_hz: float = param(20e6, "Hz", "3.1.1, 4.2", "modulation frequency (unambiguous range c / 2f)")
    integration_time_us: float = param(800.0, "us", "4.2", "integration time")
    frame_id: str = param("camera", "", "4.1", "frame of the ToF camera's optical axes")

    @property
    def unambiguous_range_m(self) -> float:
        from tofnav_cli.core.tof import unambiguous_range_m

        return unambiguous_range_m(self.modulation_frequency_hz)


@dataclass
class IntrinsicsConfig:
    fx: float = param(280.359, "px", "4.1", "focal length x")
    fy: float = param(282.251, "px", "4.1", "focal length y")
    cx: float = param(94.8891, "px", "4.1", "principal point x")
    cy: float = param(115.451, "px", "4.1", "principal point y")
    distortion: list[float] = param(
        [-0.428663, 0.221012, -0.000661, 0.000732, 0.0], "", "4.1", "plumb_bob k1 k2 p1 p2 k3"
    )


@dataclass
class TransformConfig:
    """One rigid transform parent -> child: translation in metres, roll pitch yaw in radians."""

    parent: str = ""
    child: str = ""
    translation: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


def _thesis_tf_chain() -> list[TransformConfig]:
    return [
        TransformConfig("base_footprint", "base_link", [0.0, 0.0, 0.2667], [0.0, 0.0, 0.0]),
        TransformConfig("base_link", "front_laser", [-0.590, 0.0, 0.050], [0.0, 0.0, 0.0]),
        TransformConfig("front_laser", "camera", [0.130, 0.0, 0.0], [-2.090, 0.0, -1.5707]),
    ]


@dataclass
class FramesConfig:
    odom_frame: str = param("odom", "", "3.4.1", "fixed frame of the wheel odometry")
    base_frame: str = param("base_footprint", "", "4.1", "gravity-aligned robot frame on the ground")
    laser_frame: str = param("front_laser", "", "4.1", "frame of the front 2D laser")
    tf_chain: list[TransformConfig] = field(
        default_factory=_thesis_tf_chain,
        metadata={"unit": "m, rad", "section": "4.1", "doc": "static TF chain of Teo, parent -> child"},
    )


@dataclass
class AmplitudeFilterConfig:
    enabled: bool = param(True, "", "3.2.1", "drop pixels of low amplitude")
    threshold: float = param(200.0, "camera units", "3.2.1, 4.2", "minimum amplitude kept")


@dataclass
class AverageFilterConfig:
    enabled: bool = param(True, "", "3.2.2", "temporal average filter")
    buffer_frames: int = param(10, "frames", "3.2.2, 4.2", "a pixel is kept only if valid in all of them")
    max_disagreement_m: float = param(0.05, "m", "3.2.2", "largest spread of a pixel's buffered points kept")
    min_frames: int = param(
        3,
        "frames",
        "3.2.2",
        "after motion: frames (current included) that must confirm a pixel seen in fewer than all",
    )
    noise_scale: float = param(
        12.5,
        "m x camera units",
        "3.1.2",
        "range noise std x amplitude at low amplitude: noise = hypot(scale / amplitude, floor); 0 = fixed tolerance",
    )
    noise_floor_m: float = param(0.008, "m", "3.1.2", "range noise std that remains at high amplitude")
    noise_sigmas: float = param(
        3.0, "", "3.2.2", "two points agree within this many std of their difference (at least max_disagreement_m)"
    )
    systematic_m: float = param(
        0.06,
        "m",
        "3.1.2",
        "after motion: systematic range error between two ranges, no depth calibration (cyclic error, peak to peak)",
    )


@dataclass
class JumpEdgeConfig:
    enabled: bool = param(True, "", "3.1.2", "jump-edge / flying-pixel filter (named in 3.1.2, left out by the thesis)")
    max_angle_deg: float = param(8.0, "deg", "3.1.2", "smallest angle at the point between ray and neighbour kept")
    min_jump_m: float = param(0.05, "m", "3.1.2", "range steps shorter than this are noise, not jump edges")


@dataclass
class PassThroughConfig:
    min_m: float = param(0.0, "m", "4.2", "filter limit minimum")
    max_m: float = param(5.0, "m", "4.2", "filter limit maximum")


@dataclass
class VoxelConfig:
    obstacle_leaf_m: float = param(0.08, "m", "3.2.3, 4.2", "leaf size, obstacle branch")
    hole_leaf_m: float = param(0.02, "m", "3.2.3, 4.2", "leaf size, hole branch")


@dataclass
class OutlierConfig:
    enabled: bool = param(True, "", "3.2.4", "statistical outlier removal")
    neighbours: int = param(20, "points", "3.2.4, 4.2", "neighbours for the mean distance")
    std_multiplier: float = param(1.0, "sigma", "3.2.4, 4.2", "points beyond mean + k sigma are removed")


@dataclass
class NormalsConfig:
    neighbours: int = param(100, "points", "3.2.5, 4.3", "neighbours for the PCA plane fit (methods knn, open3d)")
    method: str = param(
        "grid",
        "",
        "3.2.5",
        "grid: PCA over image-grid neighbours within a metric radius, full resolution; knn: the thesis"
        " order on a k-d tree; open3d: the thesis order called naively through Open3D",
    )
    radius_m: float = param(0.06, "m", "3.2.5", "metric radius of the grid neighbourhood (method grid)")
    max_half_window_px: int = param(4, "px", "3.2.5", "largest half size of the grid window (method grid)")
    min_neighbours: int = param(6, "points", "3.2.5", "fewer grid neighbours than this: no normal (method grid)")
    open_top_edge: bool = param(
        True,
        "",
        "3.3",
        "grid method: steep faces in the top rows may rise above the view, so they are obstacles",
    )


@dataclass
class TraversabilityConfig:
    normal_limit_camera: list[float] = param(
        [1.0, -0.2, 1.0], "", "4.3", "thesis limits of the normal in the camera frame (x, y, z)"
    )
    max_slope_deg: float = param(
        -1.0,
        "deg",
        "4.3",
        "steepest traversable surface in the robot frame; < 0 derives it from the camera-frame limits",
    )
    max_step_m: float = param(0.05, "m", "robot", "highest step the 0.53 m tyres climb")
    robot_height_m: float = param(1.0, "m", "robot", "overhangs below this height are obstacles")
    ground_tolerance_m: float = param(
        0.05, "m", "3.3", "points within this height of the ground plane are ground; lower ones see into a hole"
    )
    min_face_height_m: float = param(
        0.0,
        "m",
        "beyond 4.3",
        "a steep point lower than this above the ground plane is the wall of a hole, not an obstacle face",
    )


@dataclass
class HoleConfig:
    min_points: int = param(50, "points", "3.3.1, 4.3", "fewer ground points in a zone than this is a hole")
    zone_width_m: float = param(0.6, "m", "3.3.1, 4.3", "width of each of the left / centre / right zones (x)")
    zone_y_m: list[float] = param([-0.05, 0.05], "m", "4.3", "zone limits in camera y")
    zone_z_m: list[float] = param([0.8, 1.0], "m", "4.3", "zone limits in camera z (distance ahead)")
    marker_spacing_m: float = param(0.05, "m", "3.3.1", "spacing of the obstacle points that mark a hole")
    zone_base_x_m: list[float] = param(
        [], "m", "3.3.1", "zone limits ahead in base_footprint x; empty derives them from zone_z_m and the mounting"
    )
    zone_min_expected: int = param(
        100, "voxels", "3.3.1", "a zone is checked only when this many ground voxels of it are in the field of view"
    )
    zone_max_occluded: float = param(
        0.3, "", "3.3.1", "a zone whose rays hit something above ground this often is occluded"
    )
    missing_ground: bool = param(True, "", "beyond 3.3.1", "look for missing ground anywhere in the field of view")
    check_range_m: float = param(1.5, "m", "beyond 3.3.1", "largest ground distance from the camera checked for holes")
    cell_m: float = param(0.05, "m", "beyond 3.3.1", "cell of the missing-ground statistics")
    min_cell_pixels: int = param(3, "px", "beyond 3.3.1", "fewer hole pixels than this in a cell: no hole")
    min_cell_fraction: float = param(
        0.6, "", "beyond 3.3.1", "share of a cell's expected ground pixels that must be missing"
    )
    min_hole_cells: int = param(3, "cells", "beyond 3.3.1", "smaller connected groups of hole cells are dropped")
    gap_range_margin_m: float = param(
        0.1,
        "m",
        "beyond 3.3.1",
        "a pixel the filters removed is hole evidence only if its raw range exceeds the ground's by this",
    )
    edge_margin_px: int = param(
        2, "px", "beyond 3.3.1", "missing pixels this close to an object say nothing about ground"
    )
    far_check_range_m: float = param(
        5.0,
        "m",
        "beyond 3.3.1",
        "beyond check_range_m and up to this: a raw return clearly farther than the ground is hole evidence (0 = off)",
    )
    far_margin_m: float = param(0.3, "m", "beyond 3.3.1", "far test: a raw return must lie this much beyond the ground")
    far_noise_sigmas: float = param(
        5.0, "", "beyond 3.3.1", "far test: and this many std of its range noise (average_filter noise model)"
    )
    far_min_pixels: int = param(
        4, "px", "beyond 3.3.1", "far test: smaller image-connected groups of evidence are dropped"
    )


@dataclass
class CostmapConfig:
    resolution_m: float = param(0.05, "m/cell", "3.4.2", "cell size")
    width_m: float = param(10.0, "m", "3.4.2", "side of the rolling window")
    z_resolution_m: float = param(0.1, "m", "3.4.2", "voxel height of the 3D grid")
    max_obstacle_height_m: float = param(1.0, "m", "3.4.2", "points above are ignored")
    inflation_radius_m: float = param(0.8, "m", "3.4.2", "costs decay out to this distance")
    cost_scaling_factor: float = param(10.0, "1/m", "3.4.2", "exponential decay of inflation cost")
    raytrace_range_m: float = param(5.0, "m", "3.4.2", "clearing range")
    obstacle_range_m: float = param(5.0, "m", "3.4.2", "marking range")
    mark_full_resolution: bool = param(
        True, "", "3.4.2", "grid method: mark the costmap from every obstacle pixel, not from the 0.08 m voxels"
    )
    min_points_per_cell: int = param(3, "points", "3.4.2", "obstacle points a voxel needs in one frame to be marked")
    publish_every_frames: int = param(
        5, "frames", "3.4.2", "the OccupancyGrid is written every N frames and always on the last one"
    )


@dataclass
class RobotConfig:
    name: str = param("Teo (Segway RMP400)", "", "appendix", "robot")
    mass_kg: float = param(109.0, "kg", "appendix", "mass")
    top_speed_mps: float = param(8.1, "m/s", "appendix", "top speed")
    tyre_diameter_m: float = param(0.53, "m", "appendix", "tyre diameter")
    footprint: list[list[float]] = field(
        default_factory=lambda: [[0.56, 0.38], [0.56, -0.38], [-0.56, -0.38], [-0.56, 0.38]],
        metadata={
            "unit": "m",
            "section": "3.4.2",
            "doc": "footprint polygon in base_footprint (RMP400, about 1.12 x 0.76 m)",
        },
    )
    max_vel_x: float = param(1.0, "m/s", "3.4.4", "forward speed limit used by the local planner")
    min_vel_x: float = param(0.0, "m/s", "3.4.4", "slowest forward speed")
    max_vel_theta: float = param(1.0, "rad/s", "3.4.4", "turn-rate limit")
    acc_lim_x: float = param(2.5, "m/s^2", "3.4.4", "linear acceleration limit")
    acc_lim_theta: float = param(3.2, "rad/s^2", "3.4.4", "angular acceleration limit")
    min_turning_radius_m: float = param(0.0, "m", "5.1", "smallest turning radius (0: turns in place)")


@dataclass
class GlobalPlannerConfig:
    planner: str = param("dijkstra", "", "3.4.3", "dijkstra | astar | lattice")
    neutral_cost: float = param(50.0, "", "3.4.3", "cost of a free cell step (navfn)")
    cost_factor: float = param(0.8, "", "3.4.3", "weight of the cell cost (navfn)")
    bspline_dt_s: float = param(0.5, "s", "3.4.3, 4.4", "kinematic B-spline control-point time")
    bspline_speed_mps: float = param(1.0, "m/s", "3.4.3", "speed that places P1 and P2")
    bspline_discount: float = param(0.5, "", "3.4.3", "cost multiplier of cells on the B-spline")
    allow_unknown: bool = param(False, "", "3.4.3", "plan through unknown cells")
    tolerance_m: float = param(0.0, "m", "3.4.3", "goal tolerance for a goal inside an obstacle")
    unknown_cost: int = param(
        0, "costmap value", "3.4.1", "cost of an allowed unknown cell (0: optimistic plans through unseen space)"
    )
    lattice_turning_radius_m: float = param(
        0.6, "m", "5.1", "turning radius of the lattice primitives when robot.min_turning_radius_m is 0"
    )
    lattice_headings: int = param(16, "", "5.1", "heading bins of the lattice search")


@dataclass
class LocalPlannerConfig:
    planner: str = param("dwa", "", "3.4.4", "dwa | rollout")
    sim_time_s: float = param(1.7, "s", "3.4.4", "forward simulation time")
    sim_granularity_m: float = param(0.025, "m", "3.4.4", "step along a simulated trajectory")
    vx_samples: int = param(6, "", "3.4.4", "linear velocity samples")
    vtheta_samples: int = param(20, "", "3.4.4", "angular velocity samples")
    path_distance_bias: float = param(32.0, "", "3.4.4", "weight of distance to the global path")
    goal_distance_bias: float = param(24.0, "", "3.4.4", "weight of distance to the local goal")
    occdist_scale: float = param(0.01, "", "3.4.4", "weight of obstacle cost")
    controller_frequency_hz: float = param(10.0, "Hz", "3.4.4", "rate of velocity commands")
    xy_goal_tolerance_m: float = param(0.2, "m", "3.4.4", "goal reached within this distance")
    yaw_goal_tolerance_rad: float = param(0.2, "rad", "3.4.4", "goal heading tolerance")
    window_m: float = param(4.0, "m", "3.4.4", "side of the local window (local costmap) around the robot")
    max_sim_time_s: float = param(120.0, "s", "3.4.4", "simulated time after which the drive gives up")
    stall_time_s: float = param(5.0, "s", "3.4.4", "give up when the goal came no 0.1 m closer for this long")


@dataclass
class TargetFreeConfig:
    amplitude_min: float = param(200.0, "camera units", "3.2.1", "minimum amplitude of a ToF pixel")
    max_range_m: float = param(5.0, "m", "3.2.3", "farthest ToF pixel and laser return used")
    normal_step_px: int = param(4, "px", "4.1", "pixel step of the grid normals")
    max_jump_m: float = param(0.15, "m", "4.1", "largest step between grid neighbours of a normal")
    max_normal_z: float = param(
        0.35, "", "4.1", "steep surface = |normal . scan-plane normal| below this"
    )
    max_height_m: float = param(
        0.6, "m", "4.1", "farthest ToF point from the scan plane (surfaces followed upright)"
    )
    max_points_per_frame: int = param(6000, "", "4.1", "steep ToF points kept per frame")
    radius_m: float = param(0.08, "m", "4.1", "horizontal radius of a local plane")
    anchor_radius_m: float = param(0.03, "m", "4.1", "radius of a local plane's anchor")
    min_plane_points: int = param(12, "", "4.1", "fewest ToF points of a local plane")
    max_thickness_m: float = param(0.03, "m", "4.1", "RMS thickness of a local plane accepted")
    min_extent_m: float = param(0.02, "m", "4.1", "RMS extent of a local plane along its shorter side")
    gates_m: list[float] = param(
        [0.10, 0.05, 0.03], "m", "4.1", "correspondence gates of the ICP rounds"
    )
    iterations_per_gate: int = param(3, "", "4.1", "ICP iterations per gate")
    huber_sigmas: float = param(2.5, "", "4.1", "Huber threshold in robust sigmas")
    sigma_min_m: float = param(0.003, "m", "4.1", "smallest residual scale")
    min_correspondences: int = param(60, "", "4.1", "fewest correspondences accepted")
    prior_rotation_deg: float = param(3.0, "deg", "4.1", "prior std of the initial rotation")
    prior_translation_m: float = param(
        0.05, "m", "4.1", "prior std of the initial translation"
    )
    determined_fraction: float = param(
        0.2, "", "4.1", "an axis is determined when its std is below this part of its prior"
    )
    max_frames: int = param(60, "frames", "4.1", "frames used (spread over the recording)")
    min_normal_spread: float = param(
        0.2, "", "4.1", "surfaces parallel below this ratio of the level normals' spreads (x, y merged)"
    )
    axes: list[str] = param(
        ["x", "y", "yaw"],
        "",
        "4.1",
        "axes refined (laser frame); upright surfaces fix x, y, yaw, not z, roll or pitch",
    )


@dataclass
class Config:
    camera: CameraConfig = field(default_factory=CameraConfig)
    intrinsics: IntrinsicsConfig = field(default_factory=IntrinsicsConfig)
    frames: FramesConfig = field(default_factory=FramesConfig)
    amplitude_filter: AmplitudeFilterConfig = field(default_factory=AmplitudeFilterConfig)
    average_filter: AverageFilterConfig = field(default_factory=AverageFilterConfig)
    jump_edge: JumpEdgeConfig = field(default_factory=JumpEdgeConfig)
    pass_through: PassThroughConfig = field(default_factory=PassThroughConfig)
    voxel: VoxelConfig = field(default_factory=VoxelConfig)
    outliers: OutlierConfig = field(default_factory=OutlierConfig)
    normals: NormalsConfig = field(default_factory=NormalsConfig)
    traversability: TraversabilityConfig = field(default_factory=TraversabilityConfig)
    holes: HoleConfig = field(default_factory=HoleConfig)
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    global_planner: GlobalPlannerConfig = field(default_factory=GlobalPlannerConfig)
    local_planner: LocalPlannerConfig = field(default_factory=LocalPlannerConfig)
    target_free: TargetFreeConfig = field(default_factory=TargetFreeConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _merge(target: Any, values: dict[str, Any], where: str) -> None:
    known = {f.name: f for f in dataclasses.fields(target)}
    for key, value in values.items():
        if key not in known:
            msg = f"{where}: unknown parameter '{key}' (expected one of: {', '.join(sorted(known))})"
            raise InputError(msg)
        current = getattr(target, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            _merge(current, value, f"{where} [{key}]" if "[" not in where else f"{where[:-1]}.{key}]")
        elif key == "tf_chain":
            setattr(target, key, [TransformConfig(**item) for item in value])
        else:
            setattr(target, key, _coerce(current, value, f"{where} {key}"))


def _coerce(current: Any, value: Any, where: str) -> Any:
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise InputError(f"{where}: expected true or false, got {value!r}")
        return value
    if isinstance(current, int | float) and not isinstance(value, bool) and isinstance(value, int | float):
        return type(current)(value) if isinstance(current, float) or float(value).is_integer() else value
    if isinstance(current, str) and isinstance(value, str):
        return value
    if isinstance(current, list) and isinstance(value, list):
        return value
    raise InputError(f"{where}: expected {type(current).__name__}, got {value!r}")


def load_config(path: Path | None = None, overrides: dict[str, Any] | None = None) -> Config:
    """Thesis defaults, then the TOML file, then flag overrides (dotted keys: ``voxel.obstacle_leaf_m``)."""
    config = Config()
    if path is not None:
        try:
            values = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise InputError(f"{path}: configuration file not found") from exc
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: not a valid TOML file ({exc})") from exc
        _merge(config, values, f"{path}:")
    for dotted, value in (overrides or {}).items():
        *parents, leaf = dotted.split(".")
        nested: dict[str, Any] = {leaf: value}
        for parent in reversed(parents):
            nested = {parent: nested}
        _merge(config, nested, "option:")
    return config


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return str(value)


def dump_config(config: Config) -> str:
    """The configuration as TOML, each parameter with its unit and thesis section as a comment."""
    lines = [
        "# tofnav configuration. Defaults are the values of the thesis",
        "# 'Outdoor Mobile Robot Navigation using a ToF camera' (UPC 2012); sections in brackets.",
        "",
    ]
    for section in dataclasses.fields(config):
        group = getattr(config, section.name)
        lines.append(f"[{section.name}]")
        tables: list[str] = []
        for f in dataclasses.fields(group):
            value = getattr(group, f.name)
            meta = f.metadata
            comment = ""
            if meta:
                unit = f" [{meta['unit']}]" if meta.get("unit") else ""
                comment = f"  # {meta['doc']}{unit} (section {meta['section']})"
            if f.name == "tf_chain":
                tables.append(f"# {meta['doc']} [{meta['unit']}] (section {meta['section']})")
                for tf in value:
                    tables.append(f"[[{section.name}.tf_chain]]")
                    for key, item in dataclasses.asdict(tf).items():
                        tables.append(f"{key} = {_toml_value(item)}")
                continue
            lines.append(f"{f.name} = {_toml_value(value)}{comment}")
        lines.extend(tables)
        lines.append("")
    return "\n".join(lines)
