"""The resolved configuration: thesis defaults < ``--config FILE.toml`` < flags.

Every parameter of the method lives here once, with its unit and the thesis section it comes from
("Outdoor Mobile Robot Navigation using a ToF camera", UPC 2012). Stages take the section of this
configuration they need; nothing else in the package holds a thesis value.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TypeGuard, TypeVar, cast

import tomli_w

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

from tofnav_cli.errors import InputError, read_input


@dataclass(frozen=True)
class Range:
    """The values a numeric parameter accepts (for a list: every number in it, and how many it holds).

    Every number must be finite; bounds keep sizes and counts within what the machine can hold.
    """

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    whole: bool = False
    items: tuple[int, int] | None = None

    def admits(self, value: float) -> bool:
        if not math.isfinite(value) or (self.whole and not float(value).is_integer()):
            return False
        return (value > self.low if self.low_open else value >= self.low) and value <= self.high

    def __str__(self) -> str:
        kind = "a whole number" if self.whole else "a finite number"
        low = f"{'>' if self.low_open else '>='} {self.low:g}"
        if self.low == -math.inf:
            return kind if self.high == math.inf else f"{kind} <= {self.high:g}"
        if self.high == math.inf:
            return f"{kind} {low}"
        if self.low_open:
            return f"{kind} {low} and <= {self.high:g}"
        return f"{kind} from {self.low:g} to {self.high:g}"


FINITE = Range()
POSITIVE = Range(0.0, low_open=True)
NON_NEGATIVE = Range(0.0)
FRACTION = Range(0.0, 1.0)
MAX_COSTMAP_VOXELS = 2**27


def whole(low: int, high: float = math.inf) -> Range:
    return Range(low, high, whole=True)


def within(low: float, high: float) -> Range:
    return Range(low, high)


def above(low: float, high: float) -> Range:
    return Range(low, high, low_open=True)


T = TypeVar("T")


def param(default: T, unit: str, section: str, doc: str, accepts: Range | None = None) -> T:
    """A configuration field with its unit, its thesis section, a one-line meaning and its range.

    It returns the dataclass field, typed as its value, as ``dataclasses.field`` itself is typed."""
    metadata = {"unit": unit, "section": section, "doc": doc, "range": accepts}
    if isinstance(default, list | tuple):
        value = copy.deepcopy(list(default))
        return cast(T, field(default_factory=lambda: copy.deepcopy(value), metadata=metadata))
    return field(default=default, metadata=metadata)


@dataclass
class CameraConfig:
    width: int = param(204, "px", "4.2", "image width of the PMD CamCube 3.0", whole(1, 4096))
    height: int = param(204, "px", "4.2", "image height of the PMD CamCube 3.0", whole(1, 4096))
    modulation_frequency_hz: float = param(
        20e6, "Hz", "3.1.1, 4.2", "modulation frequency (unambiguous range c / 2f)", above(0.0, 1e10)
    )
    integration_time_us: float = param(800.0, "us", "4.2", "integration time", above(0.0, 1e7))
    frame_id: str = param("camera", "", "4.1", "frame of the ToF camera's optical axes")
    uncorrected_depth_error_m: float = param(
        0.022,
        "m",
        "3.1.2",
        "RMS systematic range error without a depth correction (the uncertainty of an uncorrected calibration)",
        Range(0.0, 1.0),
    )

    @property
    def unambiguous_range_m(self) -> float:
        from tofnav_cli.core.tof import unambiguous_range_m

        return unambiguous_range_m(self.modulation_frequency_hz)


@dataclass
class IntrinsicsConfig:
    fx: float = param(280.359, "px", "4.1", "focal length x", above(0.0, 1e6))
    fy: float = param(282.251, "px", "4.1", "focal length y", above(0.0, 1e6))
    cx: float = param(94.8891, "px", "4.1", "principal point x", FINITE)
    cy: float = param(115.451, "px", "4.1", "principal point y", FINITE)
    distortion: list[float] = param(
        [-0.428663, 0.221012, -0.000661, 0.000732, 0.0],
        "",
        "4.1",
        "plumb_bob k1 k2 p1 p2 k3",
        Range(items=(0, 5)),
    )


@dataclass
class TransformConfig:
    """One rigid transform parent -> child: translation in metres, roll pitch yaw in radians."""

    parent: str = ""
    child: str = ""
    translation: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


# Teo's camera orientation (roll pitch yaw, rad): front_laser -> camera; base_footprint and front_laser
# are parallel, so it is also base_footprint -> camera (section 4.1)
THESIS_CAMERA_RPY = (-2.090, 0.0, -1.5707)


def _thesis_tf_chain() -> list[TransformConfig]:
    return [
        TransformConfig("base_footprint", "base_link", [0.0, 0.0, 0.2667], [0.0, 0.0, 0.0]),
        TransformConfig("base_link", "front_laser", [-0.590, 0.0, 0.050], [0.0, 0.0, 0.0]),
        TransformConfig("front_laser", "camera", [0.130, 0.0, 0.0], list(THESIS_CAMERA_RPY)),
    ]


@dataclass
class FramesConfig:
    odom_frame: str = param("odom", "", "3.4.1", "fixed frame of the wheel odometry")
    base_frame: str = param("base_footprint", "", "4.1", "gravity-aligned robot frame on the ground")
    laser_frame: str = param("front_laser", "", "4.1", "frame of the front 2D laser")
    static_sensor: bool = param(
        False,
        "",
        "4.1",
        "a sensor that does not move: odom = base_footprint, and the camera transform from tf_chain "
        "when the recording has none",
    )
    tf_chain: list[TransformConfig] = field(
        default_factory=_thesis_tf_chain,
        metadata={"unit": "m, rad", "section": "4.1", "doc": "static TF chain of Teo, parent -> child"},
    )


AMPLITUDE_MODES = ("threshold", "noise")
AMPLITUDE_APPLIES = ("auto", "always", "never")


@dataclass
class AmplitudeFilterConfig:
    enabled: bool = param(True, "", "3.2.1", "drop pixels of low amplitude")
    threshold: float = param(
        200.0,
        "camera units",
        "3.2.1, 4.2",
        "minimum amplitude kept (mode threshold); also the calibrations' limit of a ToF pixel",
        NON_NEGATIVE,
    )
    mode: str = param(
        "threshold",
        "",
        "3.2.1, 3.1.2",
        "threshold: the fixed threshold | noise: the amplitude at which the range noise fitted to the "
        "recording reaches noise_limit_m",
    )
    noise_limit_m: float = param(
        0.063,
        "m",
        "3.1.2, 4.2",
        "mode noise: largest range noise std kept; the noise model at the thesis threshold 200, "
        "hypot(12.5 / 200, 0.008)",
        above(0.0, 10.0),
    )
    noise_frames: int = param(
        10, "frames", "3.2.1", "mode noise: first frames the noise model is fitted on", whole(1, 10_000)
    )
    applies: str = param(
        "auto",
        "",
        "3.2.1",
        "auto: only on a ToF amplitude (a channel named amplitude, or a --calib depth correction) | always | never",
    )

    def joint_problem(self) -> str | None:
        if self.mode not in AMPLITUDE_MODES:
            return f"mode = {self.mode!r}: expected one of {', '.join(AMPLITUDE_MODES)}"
        if self.applies not in AMPLITUDE_APPLIES:
            return f"applies = {self.applies!r}: expected one of {', '.join(AMPLITUDE_APPLIES)}"
        return None


@dataclass
class AverageFilterConfig:
    enabled: bool = param(True, "", "3.2.2", "temporal average filter")
    buffer_frames: int = param(
        10, "frames", "3.2.2, 4.2", "a pixel is kept only if valid in all of them", whole(1, 1000)
    )
    max_disagreement_m: float = param(0.05, "m", "3.2.2", "largest spread of a pixel's buffered points kept", POSITIVE)
    min_frames: int = param(
        3,
        "frames",
        "3.2.2",
        "after motion: frames (current included) that must confirm a pixel seen in fewer than all",
        whole(1, 1000),
    )
    noise_scale: float = param(
        12.5,
        "m x camera units",
        "3.1.2",
        "range noise std x amplitude at low amplitude: noise = hypot(scale / amplitude, floor); 0 = fixed tolerance",
        NON_NEGATIVE,
    )
    noise_floor_m: float = param(0.008, "m", "3.1.2", "range noise std that remains at high amplitude", NON_NEGATIVE)
    noise_sigmas: float = param(
        3.0,
        "",
        "3.2.2",
        "two points agree within this many std of their difference (at least max_disagreement_m)",
        POSITIVE,
    )
    systematic_m: float = param(
        0.06,
        "m",
        "3.1.2",
        "after motion: systematic range error between two ranges, no depth calibration (cyclic error, peak to peak)",
        NON_NEGATIVE,
    )


@dataclass
class JumpEdgeConfig:
    enabled: bool = param(True, "", "3.1.2", "jump-edge / flying-pixel filter (named in 3.1.2, left out by the thesis)")
    max_angle_deg: float = param(
        8.0, "deg", "3.1.2", "smallest angle at the point between ray and neighbour kept", within(0.0, 180.0)
    )
    min_jump_m: float = param(
        0.05, "m", "3.1.2", "range steps shorter than this are noise, not jump edges", NON_NEGATIVE
    )
    smooth_tolerance: float = param(
        0.5,
        "",
        "beyond 3.1.2",
        "a pixel whose steps to its neighbours above and below differ by at most this fraction of the longer"
        " is on a smooth surface at grazing incidence and kept; 0: off",
        within(0.0, 1.0),
    )
    keep_slivers: bool = param(
        False,
        "",
        "beyond 3.1.2",
        "a pixel nearer than both its neighbours along an image axis (a thin upright) is kept; off: under"
        " constant range noise it keeps noisy pixels too",
    )


@dataclass
class PassThroughConfig:
    min_m: float = param(0.0, "m", "4.2", "filter limit minimum", NON_NEGATIVE)
    max_m: float = param(5.0, "m", "4.2", "filter limit maximum", POSITIVE)

    def joint_problem(self) -> str | None:
        return None if self.min_m < self.max_m else f"min_m {self.min_m} must be below max_m {self.max_m}"


@dataclass
class VoxelConfig:
    obstacle_leaf_m: float = param(0.08, "m", "3.2.3, 4.2", "leaf size, obstacle branch", within(0.001, 10.0))
    hole_leaf_m: float = param(0.02, "m", "3.2.3, 4.2", "leaf size, hole branch", within(0.001, 10.0))


@dataclass
class OutlierConfig:
    enabled: bool = param(True, "", "3.2.4", "statistical outlier removal")
    neighbours: int = param(20, "points", "3.2.4, 4.2", "neighbours for the mean distance", whole(1, 1000))
    std_multiplier: float = param(1.0, "sigma", "3.2.4, 4.2", "points beyond mean + k sigma are removed", NON_NEGATIVE)


@dataclass
class NormalsConfig:
    neighbours: int = param(
        100, "points", "3.2.5, 4.3", "neighbours for the PCA plane fit (methods knn, open3d)", whole(3, 1000)
    )
    method: str = param(
        "grid",
        "",
        "3.2.5",
        "grid: PCA over image-grid neighbours within a metric radius, full resolution; knn: the thesis"
        " order on a k-d tree; open3d: the thesis order called naively through Open3D",
    )
    radius_m: float = param(0.06, "m", "3.2.5", "metric radius of the grid neighbourhood (method grid)", POSITIVE)
    max_half_window_px: int = param(
        4, "px", "3.2.5", "largest half size of the grid window (method grid)", whole(1, 32)
    )
    min_neighbours: int = param(
        6, "points", "3.2.5", "fewer grid neighbours than this: no normal (method grid)", whole(3, 4225)
    )
    open_top_edge: bool = param(
        True,
        "",
        "3.3",
        "grid method: steep faces in the top rows may rise above the view, so they are obstacles",
    )


@dataclass
class TraversabilityConfig:
    normal_limit_camera: list[float] = param(
        [1.0, -0.2, 1.0],
        "",
        "4.3",
        "thesis limits of the normal in the camera frame (x, y, z)",
        Range(items=(3, 3)),
    )
    max_slope_deg: float = param(
        -1.0,
        "deg",
        "4.3",
        "steepest traversable surface in the robot frame; < 0 derives it from the camera-frame limits",
        Range(high=90.0),
    )
    limit_camera_rpy: list[float] = param(
        list(THESIS_CAMERA_RPY),
        "rad",
        "4.1, 4.3",
        "base_footprint -> camera roll pitch yaw that normal_limit_camera was stated for (Teo's camera): the "
        "derived slope limit is the robot's, the same for every mounting of the camera",
        Range(-2 * math.pi, 2 * math.pi, items=(3, 3)),
    )
    max_step_m: float = param(0.05, "m", "robot", "highest step the 0.53 m tyres climb", NON_NEGATIVE)
    robot_height_m: float = param(1.0, "m", "robot", "overhangs below this height are obstacles", POSITIVE)
    ground_tolerance_m: float = param(
        0.05,
        "m",
        "3.3",
        "points within this height of the ground plane are ground; lower ones see into a hole",
        NON_NEGATIVE,
    )
    min_face_height_m: float = param(
        0.0,
        "m",
        "beyond 4.3",
        "a steep point lower than this above the ground plane is the wall of a hole, not an obstacle face",
        NON_NEGATIVE,
    )
    drivable_slopes: bool = param(
        True,
        "",
        "3.3 (figure 6)",
        "a point above the step that the ground reaches over traversable surface, pixel by pixel up the image, "
        "is on a drivable slope, not an obstacle (organized frames, method grid; it can also climb the face "
        "of a kerb just above the step through the face's smoothed edge normals; false: the thesis's height rule)",
    )
    slope_rise_tolerance_m: float = param(
        0.02,
        "m",
        "3.3",
        "drivable slopes: rise allowed between neighbouring pixels beyond the slope limit's (height noise)",
        Range(0.0, 1.0),
    )
    step_range_error_m: float = param(
        0.03,
        "m",
        "beyond 3.3",
        "range error along the line of sight that the step test allows for: a point stands higher than"
        " max_step_m only by more than this error's vertical part (0: the thesis test)",
        NON_NEGATIVE,
    )
    dim_obstacle_sigmas: float = param(
        1.0,
        "std",
        "beyond 3.3",
        "method grid: a return the amplitude filter removed is obstacle evidence when it stands above max_step_m"
        " by this many std of its height noise (the range noise model of [average_filter] for its amplitude, times"
        " the vertical part of its ray) and below robot_height_m (0: dim returns are dropped, as in the thesis)",
        NON_NEGATIVE,
    )
    dim_obstacle_support: int = param(
        3,
        "pixels",
        "beyond 3.3",
        "dim obstacle evidence counts only where this many of the 3 x 3 pixels around it are evidence"
        " (an isolated outlier is one)",
        whole(1, 9),
    )


@dataclass
class HoleConfig:
    min_points: int = param(50, "points", "3.3.1, 4.3", "fewer ground points in a zone than this is a hole", whole(1))
    zone_width_m: float = param(
        0.6, "m", "3.3.1, 4.3", "width of each of the left / centre / right zones (x)", POSITIVE
    )
    zone_y_m: list[float] = param([-0.05, 0.05], "m", "4.3", "zone limits in camera y", Range(items=(2, 2)))
    zone_z_m: list[float] = param(
        [0.8, 1.0], "m", "4.3", "zone limits in camera z (distance ahead)", Range(items=(2, 2))
    )
    marker_spacing_m: float = param(
        0.05, "m", "3.3.1", "spacing of the obstacle points that mark a hole", within(0.001, 10.0)
    )
    zone_base_x_m: list[float] = param(
        [],
        "m",
        "3.3.1",
        "zone limits ahead in base_footprint x; empty derives them from zone_z_m and the mounting",
        Range(items=(0, 2)),
    )
    zone_min_expected: int = param(
        100,
        "voxels",
        "3.3.1",
        "a zone is checked only when this many ground voxels of it are in the field of view",
        whole(0),
    )
    zone_max_occluded: float = param(
        0.3,
        "",
        "3.3.1",
        "a zone whose rays hit something above ground this often is occluded",
        FRACTION,
    )
    missing_ground: bool = param(True, "", "beyond 3.3.1", "look for missing ground anywhere in the field of view")
    check_range_m: float = param(
        1.5, "m", "beyond 3.3.1", "largest ground distance from the camera checked for holes", above(0.0, 100.0)
    )
    cell_m: float = param(0.05, "m", "beyond 3.3.1", "cell of the missing-ground statistics", within(0.001, 10.0))
    min_cell_pixels: int = param(3, "px", "beyond 3.3.1", "fewer hole pixels than this in a cell: no hole", whole(1))
    min_cell_fraction: float = param(
        0.6,
        "",
        "beyond 3.3.1",
        "share of a cell's expected ground pixels that must be missing",
        FRACTION,
    )
    min_hole_cells: int = param(
        3, "cells", "beyond 3.3.1", "smaller connected groups of hole cells are dropped", whole(1)
    )
    return_cell_points: int = param(
        3,
        "points",
        "beyond 3.3.1",
        "a cell holding this many returns from below the ground (a hole's wall or floor) is a hole cell (0 = off)",
        whole(0),
    )
    gap_range_margin_m: float = param(
        0.1,
        "m",
        "beyond 3.3.1",
        "a pixel the filters removed is hole evidence only if its raw range exceeds the ground's by this",
        NON_NEGATIVE,
    )
    edge_margin_px: int = param(
        2,
        "px",
        "beyond 3.3.1",
        "missing pixels this close to an object say nothing about ground",
        whole(0, 64),
    )
    far_check_range_m: float = param(
        5.0,
        "m",
        "beyond 3.3.1",
        "beyond check_range_m and up to this: a raw return clearly farther than the ground is hole evidence (0 = off)",
        within(0.0, 100.0),
    )
    far_margin_m: float = param(
        0.3, "m", "beyond 3.3.1", "far test: a raw return must lie this much beyond the ground", NON_NEGATIVE
    )
    far_noise_sigmas: float = param(
        5.0,
        "",
        "beyond 3.3.1",
        "far test: and this many std of its range noise (average_filter noise model)",
        NON_NEGATIVE,
    )
    far_min_pixels: int = param(
        4,
        "px",
        "beyond 3.3.1",
        "far test: smaller image-connected groups of evidence are dropped",
        whole(1),
    )
    far_window_px: int = param(
        5,
        "px",
        "beyond 3.3.1",
        "far test: run of pixels along the image row whose evidence share is tested (1 = each pixel alone)",
        whole(1, 31),
    )
    far_min_share: float = param(
        0.8,
        "",
        "beyond 3.3.1",
        "far test: share of the window's pixels with far ground that must be evidence: a hole's mouth is "
        "coherent, range noise and outliers beyond the ground are scattered",
        FRACTION,
    )
    far_ray_cell_rays: int = param(
        2,
        "rays",
        "beyond 3.3.1",
        "far test: a cell that this many evidence rays passed over below the ground, from the ground plane to "
        "their return, is a hole cell: the hole up to its far wall (0 = only the cells where they cross the plane)",
        whole(0),
    )
    far_ray_end_sigmas: float = param(
        0.5,
        "",
        "beyond 3.3.1",
        "far test: such a ray's stretch below the ground ends this many std of its range noise before its return",
        NON_NEGATIVE,
    )
    far_ray_min_share: float = param(
        0.6,
        "",
        "beyond 3.3.1",
        "far test: share of the evidence rays headed over a cell that must pass over it; a ray whose stretch "
        "ended at most far_ray_stop_reach_m short of the cell stopped before it (0 = off)",
        FRACTION,
    )
    far_ray_stop_reach_m: float = param(
        1.0,
        "m",
        "beyond 3.3.1",
        "far test: how far past its stretch's end a ray counts as stopped short of a cell",
        within(0.0, 10.0),
    )
    saturated_occludes: bool = param(
        True,
        "",
        "3.1.2, beyond 3.3.1",
        "a pixel without a range whose amplitude reaches the amplitude threshold is saturated (a near, bright "
        "surface): it is neither missing ground nor a hole zone's evidence",
    )
    dim_ground_sigmas: float = param(
        3.0,
        "",
        "3.1.1, beyond 3.3.1",
        "a pixel that the amplitude filter removed but whose range lies on the ground plane within this many "
        "std of its range noise (average_filter noise model) saw ground too dim to keep: it blocks a hole "
        "zone's view and is not missing ground (0 = off, the thesis)",
        NON_NEGATIVE,
    )


@dataclass
class CostmapConfig:
    resolution_m: float = param(0.05, "m/cell", "3.4.2", "cell size", within(0.001, 10.0))
    width_m: float = param(10.0, "m", "3.4.2", "side of the rolling window", above(0.0, 1000.0))
    z_resolution_m: float = param(0.1, "m", "3.4.2", "voxel height of the 3D grid", within(0.001, 10.0))
    max_obstacle_height_m: float = param(1.0, "m", "3.4.2", "points above are ignored", above(0.0, 100.0))
    inflation_radius_m: float = param(0.8, "m", "3.4.2", "costs decay out to this distance", within(0.0, 100.0))
    cost_scaling_factor: float = param(10.0, "1/m", "3.4.2", "exponential decay of inflation cost", NON_NEGATIVE)
    raytrace_range_m: float = param(5.0, "m", "3.4.2", "clearing range", NON_NEGATIVE)
    obstacle_range_m: float = param(5.0, "m", "3.4.2", "marking range", NON_NEGATIVE)
    mark_full_resolution: bool = param(
        True, "", "3.4.2", "grid method: mark the costmap from every obstacle pixel, not from the 0.08 m voxels"
    )
    min_points_per_cell: int = param(
        4, "points", "3.4.2", "obstacle points a voxel needs to be marked, counted over evidence_frames", whole(1)
    )
    evidence_frames: int = param(
        5,
        "frames",
        "beyond 3.4.2",
        "a voxel's obstacle points are counted over this many frames, its last among them (1: in one frame)",
        whole(1),
    )
    publish_every_frames: int = param(
        5,
        "frames",
        "3.4.2",
        "the OccupancyGrid is written every N frames and always on the last one",
        whole(1),
    )

    def voxels(self) -> tuple[int, int]:
        """Cells a side and height levels of the rolling 3D grid."""
        return max(1, round(self.width_m / self.resolution_m)), max(
            1, math.ceil(self.max_obstacle_height_m / self.z_resolution_m)
        )

    def joint_problem(self) -> str | None:
        cells, levels = self.voxels()
        if cells * cells * levels <= MAX_COSTMAP_VOXELS:
            return None
        return (
            f"width_m {self.width_m:g} / resolution_m {self.resolution_m:g} and max_obstacle_height_m "
            f"{self.max_obstacle_height_m:g} / z_resolution_m {self.z_resolution_m:g} give {cells} x {cells} x "
            f"{levels} voxels; at most {MAX_COSTMAP_VOXELS} (128 MiB)"
        )


@dataclass
class RobotConfig:
    name: str = param("Teo (Segway RMP400)", "", "appendix", "robot")
    mass_kg: float = param(109.0, "kg", "appendix", "mass", POSITIVE)
    top_speed_mps: float = param(8.1, "m/s", "appendix", "top speed", POSITIVE)
    tyre_diameter_m: float = param(0.53, "m", "appendix", "tyre diameter", POSITIVE)
    footprint: list[list[float]] = param(
        [[0.56, 0.38], [0.56, -0.38], [-0.56, -0.38], [-0.56, 0.38]],
        "m",
        "3.4.2",
        "footprint polygon in base_footprint (RMP400, about 1.12 x 0.76 m)",
        Range(-100.0, 100.0, items=(3, 1000)),
    )
    max_vel_x: float = param(1.0, "m/s", "3.4.4", "forward speed limit used by the local planner", POSITIVE)
    min_vel_x: float = param(0.0, "m/s", "3.4.4", "slowest forward speed", NON_NEGATIVE)
    max_vel_theta: float = param(1.0, "rad/s", "3.4.4", "turn-rate limit", POSITIVE)
    acc_lim_x: float = param(2.5, "m/s^2", "3.4.4", "linear acceleration limit", POSITIVE)
    acc_lim_theta: float = param(3.2, "rad/s^2", "3.4.4", "angular acceleration limit", POSITIVE)
    min_turning_radius_m: float = param(
        0.0, "m", "5.1", "smallest turning radius (0: turns in place)", within(0.0, 100.0)
    )

    def joint_problem(self) -> str | None:
        bad = next((point for point in self.footprint if not isinstance(point, list) or len(point) != 2), None)
        return None if bad is None else f"footprint: a point is {_shown(bad)}, expected [x, y]"


@dataclass
class GlobalPlannerConfig:
    planner: str = param("dijkstra", "", "3.4.3", "dijkstra | astar | lattice")
    neutral_cost: float = param(50.0, "", "3.4.3", "cost of a free cell step (navfn)", POSITIVE)
    cost_factor: float = param(0.8, "", "3.4.3", "weight of the cell cost (navfn)", NON_NEGATIVE)
    bspline_dt_s: float = param(0.5, "s", "3.4.3, 4.4", "kinematic B-spline control-point time", POSITIVE)
    bspline_speed_mps: float = param(1.0, "m/s", "3.4.3", "speed that places P1 and P2", POSITIVE)
    bspline_discount: float = param(0.5, "", "3.4.3", "cost multiplier of cells on the B-spline", FRACTION)
    allow_unknown: bool = param(False, "", "3.4.3", "plan through unknown cells")
    tolerance_m: float = param(0.0, "m", "3.4.3", "goal tolerance for a goal inside an obstacle", NON_NEGATIVE)
    unknown_cost: int = param(
        0,
        "costmap value",
        "3.4.1",
        "cost of an allowed unknown cell (0: optimistic plans through unseen space)",
        whole(0, 254),
    )
    lattice_turning_radius_m: float = param(
        0.6,
        "m",
        "5.1",
        "turning radius of the lattice primitives when robot.min_turning_radius_m is 0",
        above(0.0, 100.0),
    )
    lattice_headings: int = param(16, "", "5.1", "heading bins of the lattice search", whole(4, 360))


@dataclass
class LocalPlannerConfig:
    planner: str = param("dwa", "", "3.4.4", "dwa | rollout")
    sim_time_s: float = param(1.7, "s", "3.4.4", "forward simulation time", above(0.0, 60.0))
    sim_granularity_m: float = param(0.025, "m", "3.4.4", "step along a simulated trajectory", within(0.001, 10.0))
    vx_samples: int = param(6, "", "3.4.4", "linear velocity samples", whole(1, 1000))
    vtheta_samples: int = param(20, "", "3.4.4", "angular velocity samples", whole(1, 1000))
    path_distance_bias: float = param(32.0, "", "3.4.4", "weight of distance to the global path", NON_NEGATIVE)
    goal_distance_bias: float = param(24.0, "", "3.4.4", "weight of distance to the local goal", NON_NEGATIVE)
    occdist_scale: float = param(0.01, "", "3.4.4", "weight of obstacle cost", NON_NEGATIVE)
    controller_frequency_hz: float = param(10.0, "Hz", "3.4.4", "rate of velocity commands", above(0.0, 1000.0))
    xy_goal_tolerance_m: float = param(0.2, "m", "3.4.4", "goal reached within this distance", POSITIVE)
    yaw_goal_tolerance_rad: float = param(0.2, "rad", "3.4.4", "goal heading tolerance", within(0.0, 6.3))
    window_m: float = param(
        4.0, "m", "3.4.4", "side of the local window (local costmap) around the robot", above(0.0, 100.0)
    )
    max_sim_time_s: float = param(
        120.0, "s", "3.4.4", "simulated time after which the drive gives up", above(0.0, 86400.0)
    )
    stall_time_s: float = param(5.0, "s", "3.4.4", "give up when the goal came no 0.1 m closer for this long", POSITIVE)


@dataclass
class TargetFreeConfig:
    # ToF pixels below amplitude_filter.threshold (3.2.1) are left out, as in the chain
    max_range_m: float = param(5.0, "m", "3.2.3", "farthest ToF pixel and laser return used", POSITIVE)
    normal_step_px: int = param(4, "px", "4.1", "pixel step of the grid normals", whole(1, 64))
    max_jump_m: float = param(0.15, "m", "4.1", "largest step between grid neighbours of a normal", POSITIVE)
    max_normal_z: float = param(
        0.35,
        "",
        "4.1",
        "steep surface = |normal . scan-plane normal| below this",
        FRACTION,
    )
    max_height_m: float = param(
        0.6,
        "m",
        "4.1",
        "farthest ToF point from the scan plane (surfaces followed upright)",
        POSITIVE,
    )
    max_points_per_frame: int = param(6000, "", "4.1", "steep ToF points kept per frame", whole(1, 1_000_000))
    radius_m: float = param(0.08, "m", "4.1", "horizontal radius of a local plane", POSITIVE)
    anchor_radius_m: float = param(0.03, "m", "4.1", "radius of a local plane's anchor", POSITIVE)
    min_plane_points: int = param(12, "", "4.1", "fewest ToF points of a local plane", whole(3))
    max_thickness_m: float = param(0.03, "m", "4.1", "RMS thickness of a local plane accepted", POSITIVE)
    min_extent_m: float = param(0.02, "m", "4.1", "RMS extent of a local plane along its shorter side", NON_NEGATIVE)
    gates_m: list[float] = param(
        [0.10, 0.05, 0.03],
        "m",
        "4.1",
        "correspondence gates of the ICP rounds",
        Range(0.0, low_open=True, items=(1, 20)),
    )
    iterations_per_gate: int = param(3, "", "4.1", "ICP iterations per gate", whole(1, 1000))
    huber_sigmas: float = param(2.5, "", "4.1", "Huber threshold in robust sigmas", POSITIVE)
    sigma_min_m: float = param(0.003, "m", "4.1", "smallest residual scale", POSITIVE)
    min_correspondences: int = param(60, "", "4.1", "fewest correspondences accepted", whole(1))
    prior_rotation_deg: float = param(3.0, "deg", "4.1", "prior std of the initial rotation", POSITIVE)
    prior_translation_m: float = param(
        0.05,
        "m",
        "4.1",
        "prior std of the initial translation",
        POSITIVE,
    )
    determined_fraction: float = param(
        0.2,
        "",
        "4.1",
        "an axis is determined when its std is below this part of its prior",
        FRACTION,
    )
    max_frames: int = param(60, "frames", "4.1", "frames used (spread over the recording)", whole(1, 100_000))
    std_inflation: float = param(
        1.0,
        "",
        "4.1",
        "factor on the model's standard deviations, measured by repeated trials (docs/calibration.md)",
        Range(1.0, 100.0),
    )
    min_normal_spread: float = param(
        0.2,
        "",
        "4.1",
        "surfaces parallel below this ratio of the level normals' spreads (x, y merged)",
        NON_NEGATIVE,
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

    def to_dict(self) -> dict[str, dict[str, object]]:
        """Section -> parameter -> value, as JSON and TOML take them."""
        return dataclasses.asdict(self)


def _merge(target: DataclassInstance, values: Mapping[str, object], where: str) -> None:
    known = {f.name: f for f in dataclasses.fields(target)}
    for key, value in values.items():
        if key not in known:
            msg = f"{where}: unknown parameter '{key}' (expected one of: {', '.join(sorted(known))})"
            raise InputError(msg)
        current = getattr(target, key)
        if dataclasses.is_dataclass(current) and not isinstance(current, type) and isinstance(value, dict):
            _merge(current, value, f"{where} [{key}]" if "[" not in where else f"{where[:-1]}.{key}]")
        elif key == "tf_chain":
            setattr(target, key, _transforms(value, f"{where} tf_chain"))
        else:
            setattr(target, key, _coerce(current, value, f"{where} {key}"))


def _transforms(value: object, where: str) -> list[TransformConfig]:
    keys = [f.name for f in dataclasses.fields(TransformConfig)]
    if not isinstance(value, list):
        raise InputError(f"{where}: expected a list of tables with {', '.join(keys)}, got {_shown(value)}")
    chain = []
    for index, item in enumerate(value):
        at = f"{where}[{index}]"
        if not isinstance(item, dict):
            raise InputError(f"{at}: expected a table with {', '.join(keys)}, got {_shown(item)}")
        unknown = sorted(set(item) - set(keys))
        if unknown:
            raise InputError(f"{at}: unknown key '{unknown[0]}' (expected one of: {', '.join(keys)})")
        transform = TransformConfig()
        for key, entry in item.items():
            setattr(transform, key, _coerce(getattr(transform, key), entry, f"{at} {key}"))
        if not transform.parent or not transform.child:
            raise InputError(f"{at}: expected a parent and a child frame name")
        for key in ("translation", "rpy"):
            vector = getattr(transform, key)
            if len(vector) != 3 or not all(_is_number(v) and math.isfinite(v) for v in vector):
                raise InputError(f"{at} {key} = {_shown(vector)}: expected 3 finite numbers")
        chain.append(transform)
    return chain


def _is_number(value: object) -> TypeGuard[int | float]:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _shown(value: object, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _coerce(current: object, value: object, where: str) -> object:
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise InputError(f"{where}: expected true or false, got {_shown(value)}")
        return value
    if isinstance(current, int | float) and _is_number(value):
        try:
            return type(current)(value) if isinstance(current, float) or float(value).is_integer() else value
        except OverflowError:
            raise InputError(f"{where} = {_shown(value)}: expected a finite number") from None
    if isinstance(current, str) and isinstance(value, str):
        return value
    if isinstance(current, list) and isinstance(value, list):
        return value
    raise InputError(f"{where}: expected {type(current).__name__}, got {_shown(value)}")


def _check_value(value: object, accepts: Range, where: str, unit: str) -> None:
    expected = f"{accepts}{f' ({unit})' if unit else ''}"
    if isinstance(value, list):
        if accepts.items is not None and not accepts.items[0] <= len(value) <= accepts.items[1]:
            low, high = accepts.items
            count = str(low) if low == high else f"{low} to {high}"
            raise InputError(f"{where} = {_shown(value)}: expected {count} entries, each {expected}")
        each = dataclasses.replace(accepts, items=None)
        for index, item in enumerate(value):
            _check_value(item, each, f"{where}[{index}]", unit)
    elif not _is_number(value) or not accepts.admits(value):
        raise InputError(f"{where} = {_shown(value)}: expected {expected}")


def check_parameter(section: type[DataclassInstance], name: str, value: object, where: str) -> None:
    """Refuse ``value`` read from elsewhere (a calibration file) when it is outside the range of ``section.name``."""
    f = next(f for f in dataclasses.fields(section) if f.name == name)
    _check_value(value, f.metadata["range"], where, f.metadata["unit"])


def check_config(config: Config, where: str) -> None:
    """Refuse a value out of its range, in one line naming the key, the value and the range."""
    for section in dataclasses.fields(config):
        group = getattr(config, section.name)
        for f in dataclasses.fields(group):
            accepts = f.metadata.get("range")
            if accepts is not None:
                _check_value(getattr(group, f.name), accepts, f"{where} [{section.name}] {f.name}", f.metadata["unit"])
        joint = getattr(group, "joint_problem", None)
        problem = joint() if joint is not None else None
        if problem:
            raise InputError(f"{where} [{section.name}] {problem}")


def load_config(path: Path | None = None, overrides: Mapping[str, object] | None = None) -> Config:
    """Thesis defaults, then the TOML file, then flag overrides (dotted keys: ``voxel.obstacle_leaf_m``).

    Every value is checked against its range before anything uses it.
    """
    config = Config()
    if path is not None:
        raw = read_input(path, "configuration file", "TOML")
        try:
            values = tomllib.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: not a valid TOML file ({exc})") from exc
        _merge(config, values, f"{path}:")
        check_config(config, f"{path}:")
    if overrides:
        for dotted, value in overrides.items():
            *parents, leaf = dotted.split(".")
            nested: dict[str, object] = {leaf: value}
            for parent in reversed(parents):
                nested = {parent: nested}
            _merge(config, nested, "option:")
        check_config(config, "option:")
    return config


def _printable_toml(text: str) -> str:
    """TOML from tomli-w with what does not print (separators, bidi marks) escaped as well.

    tomli-w escapes only the control characters; every other character outside its strings prints, so
    what is left can only stand inside a basic string, where its escaped code point reads back as the
    same character.
    """
    return "".join(
        c if c == "\n" or c.isprintable() else (f"\\u{ord(c):04x}" if ord(c) < 0x10000 else f"\\U{ord(c):08x}")
        for c in text
    )


def _comment(meta: Mapping[str, object]) -> str:
    unit = f" [{meta['unit']}]" if meta.get("unit") else ""
    accepts = f"; {meta['range']}" if meta.get("range") else ""
    return f"# {meta['doc']}{unit} (section {meta['section']}{accepts})\n"


def dump_config(config: Config) -> str:
    """The configuration as TOML, each parameter under a comment with its unit and thesis section."""
    parts = [
        "# tofnav configuration. Defaults are the values of the thesis\n"
        "# 'Outdoor Mobile Robot Navigation using a ToF camera' (UPC 2012); sections in brackets.\n"
    ]
    for section in dataclasses.fields(config):
        group = getattr(config, section.name)
        parts.append(f"\n[{section.name}]\n")
        tables: list[str] = []
        for f in dataclasses.fields(group):
            value = getattr(group, f.name)
            comment = _comment(f.metadata) if f.metadata else ""
            if f.name == "tf_chain":
                rows = [dataclasses.asdict(tf) for tf in value]
                tables.append("\n" + comment + tomli_w.dumps({section.name: {f.name: rows}}))
            else:
                parts.append(comment + tomli_w.dumps({f.name: value}))
        parts.extend(tables)
    return _printable_toml("".join(parts))
