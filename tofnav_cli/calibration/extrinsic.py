"""Laser -> ToF camera transform from a planar board at many poses (thesis 3.1.3; Zhang and Pless, 2004).

For every ToF frame: the board plane from the ToF points (RANSAC, then a robust fit of the ranges
along the pixel rays, where the ToF noise lies), the laser points on it (the longest run of
consecutive beams within a tolerance of the plane and near the board's points, through the current
estimate, bridging single noisy beams), and the range residuals of those laser points along their
beams. One robust (Huber) least-squares fit of the six parameters over all poses, repeated with a
tighter segmentation and without the poses that disagree. The conditioning of the problem is the
spread of the board normals (singular values of the stacked unit normals, a hard limit) and the
observability of each axis (the covariance from the Jacobian at the solution, about and along the
laser's axes: a warning names the directions that the poses leave weakly determined)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tofnav_cli.calibration.uncertainty import CORRECTED_DEPTH_ERROR_M, CovarianceTerms, covariance_terms
from tofnav_cli.core.frames import LaserScan, ToFFrame
from tofnav_cli.core.transforms import invert
from tofnav_cli.errors import InputError

Array = npt.NDArray[np.float64]
MIN_PLANE_POINTS = 300
MIN_LASER_POINTS = 10
MIN_POSES = 5
PLANE_TOLERANCE_M = 0.03
SEGMENT_TOLERANCES_M = (0.15, 0.05, 0.03)
NEAR_BOARD_M = 0.8
CONDITION_MIN = 0.05
SIGMA_MIN_M = 0.002
SIGMA_MAX_M = 0.05
HUBER_SIGMAS = 2.5
GAP_BEAMS = 3
BIAS_STEP_M = 1e-4
# what the model terms of calibration/uncertainty.py leave out, measured against repeated synthetic
# trials (scripts/calibration_coverage.py, docs/calibration.md "Coverage of the reported uncertainty")
STD_INFLATION = 1.0
# an axis is weakly observed when its standard deviation exceeds these (half the 0.2 deg / 5 mm target)
WEAK_ROTATION_STD_DEG = 0.1
WEAK_TRANSLATION_STD_M = 0.0025
AXES = ("roll", "pitch", "yaw", "x", "y", "z")
AXIS_NAMES = {
    "roll": "rotation about the laser's x axis (roll)",
    "pitch": "rotation about the laser's y axis (pitch)",
    "yaw": "rotation about the laser's z axis (yaw)",
    "x": "translation along the laser's x axis",
    "y": "translation along the laser's y axis",
    "z": "translation along the laser's z axis (height)",
}
ADVICE = {
    "roll": "tilt the board forward and back by 20 - 30 deg, near and far, on both sides of the view",
    "pitch": "tilt the board forward and back by 20 - 30 deg, near and far, on both sides of the view",
    "z": "tilt the board forward and back by 20 - 30 deg, near and far, on both sides of the view",
    "yaw": "turn the board left and right and place it across the view",
    "x": "place the board near and far",
    "y": "turn the board left and right",
}


@dataclass
class BoardObservation:
    stamp_ns: int
    normal: Array  # unit normal in the camera frame, pointing away from the camera
    offset: float  # n . x = offset for board points x in the camera frame
    board_points: Array  # N x 3 inliers, camera frame (subsampled)
    laser_points: Array  # M x 3 all valid laser returns, laser frame (z = 0)
    on_board: npt.NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    reason: str = ""
    used: bool = True


@dataclass
class ExtrinsicResult:
    laser_to_camera: Array  # maps camera points into the laser frame (parent laser, child camera)
    initial: Array
    observations: list[BoardObservation]
    rms_m: float
    per_pose_rms_m: list[float]
    singular_values: list[float]
    translation_std_m: list[float]  # along the laser's x, y, z
    rotation_std_deg: list[float]  # about the laser's x, y, z (through the camera origin)
    observability: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    terms: CovarianceTerms | None = None

    def summary(self) -> dict[str, Any]:
        from tofnav_cli.core.transforms import quaternion_from_matrix, rpy_from_matrix

        m = self.laser_to_camera
        return {
            "translation": [float(v) for v in m[:3, 3]],
            "rotation_rpy": [float(v) for v in rpy_from_matrix(m)],
            "rotation_quaternion": [float(v) for v in quaternion_from_matrix(m)],
            "rms_m": self.rms_m,
            "poses_used": sum(o.used for o in self.observations),
            "poses_rejected": sum(not o.used for o in self.observations),
            "conditioning": {
                "normal_singular_values": self.singular_values,
                "ratio": self.singular_values[-1] / self.singular_values[0],
                **self.observability,
            },
            "warnings": self.warnings,
            "uncertainty": {
                "translation_std_m": self.translation_std_m,
                "rotation_std_deg": self.rotation_std_deg,
                **({"terms": self.terms.summary()} if self.terms is not None else {}),
            },
            "change_from_initial": {
                "translation_m": float(np.linalg.norm(m[:3, 3] - self.initial[:3, 3])),
                "rotation_deg": rotation_angle_deg(m, self.initial),
            },
            "poses": [
                {
                    "stamp_ns": o.stamp_ns,
                    "used": o.used,
                    "reason": o.reason,
                    "laser_points": int(o.on_board.sum()),
                    "rms_m": e,
                }
                for o, e in zip(self.observations, self.per_pose_rms_m, strict=True)
            ],
        }


def rotation_angle_deg(a: Array, b: Array) -> float:
    return float(np.degrees(Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).magnitude()))


def fit_plane(points: Array) -> tuple[Array, float]:
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    normal = vt[2]
    if normal @ centre < 0:
        normal = -normal
    return normal, float(normal @ centre)


def ransac_plane(
    points: Array, rng: np.random.Generator, tolerance: float, iterations: int = 300
) -> npt.NDArray[np.bool_]:
    """Inlier mask of the plane with most support, refined by least squares on its inliers."""
    n = len(points)
    idx = rng.integers(0, n, (iterations, 3))
    a, b, c = points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    good = norms > 1e-9
    normals = normals[good] / norms[good, None]
    offsets = np.einsum("ij,ij->i", normals, a[good])
    sample = points[rng.integers(0, n, min(n, 2000))]
    support = (np.abs(sample @ normals.T - offsets) < tolerance).sum(axis=0)
    best = int(np.argmax(support))
    inliers: npt.NDArray[np.bool_] = np.abs(points @ normals[best] - offsets[best]) < tolerance
    for _ in range(3):
        normal, offset = fit_plane(points[inliers])
        inliers = np.abs(points @ normal - offset) < tolerance
    return inliers


def fit_plane_along_rays(points: Array, normal: Array, offset: float) -> tuple[Array, float, Array]:
    """Plane fit minimising range residuals along the pixel rays, robustly (Huber).

    ToF noise lies along the rays, not across the plane; a total least squares fit then tilts the
    plane towards the mean ray direction by a few tenths of a degree at oblique incidence. With the
    plane written as p . u = 1 / r (p = n / d, u the unit ray, r the range) the ray directions are
    exact and only r carries noise. Returns the normal (away from the camera), offset and the range
    residuals.
    """
    ranges = np.linalg.norm(points, axis=1)
    rays = points / ranges[:, None]
    p0 = normal / offset

    def residuals(p: Array) -> Array:
        out: Array = ranges - 1.0 / (rays @ p)
        return out

    start = residuals(p0)
    scale = max(1.4826 * float(np.median(np.abs(start - np.median(start)))), 1e-3)
    fit = least_squares(residuals, p0, loss="huber", f_scale=1.5 * scale, x_scale="jac")
    norm = float(np.linalg.norm(fit.x))
    return fit.x / norm, 1.0 / norm, residuals(fit.x)


def refine_plane_along_rays(
    points: Array, inliers: npt.NDArray[np.bool_]
) -> tuple[Array, float, npt.NDArray[np.bool_]]:
    """The board plane fitted along the rays, its inliers re-chosen at 3.5 robust sigmas of the range residual."""
    normal, offset = fit_plane(points[inliers])
    for _ in range(2):
        normal, offset, res = fit_plane_along_rays(points[inliers], normal, offset)
        sigma = 1.4826 * float(np.median(np.abs(res)))
        ranges = np.linalg.norm(points, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            all_res = ranges - offset * ranges / (points @ normal)
        inliers = np.abs(all_res) < max(3.5 * sigma, 0.005)
        inliers &= points @ normal > 0
        if inliers.sum() < MIN_PLANE_POINTS:
            break
    return normal, offset, inliers


def observe_board(
    frame: ToFFrame, scan: LaserScan, amplitude_min: float, max_range_m: float, seed: int = 0
) -> BoardObservation:
    """The board plane of one ToF frame, and the scan's valid returns in 3D (laser frame)."""
    xy = scan.points_xy()
    laser = np.column_stack([xy, np.zeros(len(xy))])
    keep = frame.valid & (frame.amplitude >= amplitude_min) & (frame.range_m <= max_range_m)
    pts = frame.points[keep].astype(np.float64)
    empty = BoardObservation(frame.stamp_ns, np.zeros(3), 0.0, np.zeros((0, 3)), laser)
    if len(pts) < MIN_PLANE_POINTS:
        empty.reason = f"{len(pts)} ToF points above amplitude {amplitude_min:g} within {max_range_m:g} m"
        empty.used = False
        return empty
    inliers = ransac_plane(pts, np.random.default_rng([seed, frame.index]), PLANE_TOLERANCE_M)
    if inliers.sum() < MIN_PLANE_POINTS:
        empty.reason = f"no plane with {MIN_PLANE_POINTS} ToF points"
        empty.used = False
        return empty
    normal, offset, inliers = refine_plane_along_rays(pts, inliers)
    if inliers.sum() < MIN_PLANE_POINTS:
        empty.reason = f"no plane with {MIN_PLANE_POINTS} ToF points after refinement"
        empty.used = False
        return empty
    board = pts[inliers]
    step = max(1, len(board) // 3000)
    return BoardObservation(frame.stamp_ns, normal, offset, board[::step], laser)


def segment_laser(obs: BoardObservation, camera_from_laser: Array, tolerance: float) -> npt.NDArray[np.bool_]:
    """The longest run of consecutive laser returns on the board plane and near the board's ToF points."""
    if len(obs.laser_points) == 0 or len(obs.board_points) == 0:
        return np.zeros(len(obs.laser_points), bool)
    pts = obs.laser_points @ camera_from_laser[:3, :3].T + camera_from_laser[:3, 3]
    near_plane = np.abs(pts @ obs.normal - obs.offset) < tolerance
    dist, _ = cKDTree(obs.board_points).query(pts, distance_upper_bound=NEAR_BOARD_M)
    candidate = near_plane & np.isfinite(dist)
    # a lone noisy return must not split the board's run in two: bridge gaps of a few beams
    runs: list[list[int]] = []
    for i in np.flatnonzero(candidate).tolist():
        if runs and i - runs[-1][1] <= GAP_BEAMS + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    out = np.zeros(len(pts), bool)
    if runs:
        first, last = max(runs, key=lambda r: int(candidate[r[0] : r[1] + 1].sum()))
        out[first : last + 1] = candidate[first : last + 1]
    return out


def _matrix(x: Array) -> Array:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
    m[:3, 3] = x[3:]
    return m


def _residuals(x: Array, observations: list[BoardObservation], range_bias_m: float = 0.0) -> Array:
    """Laser range residuals: measured range minus the range along the beam to the board plane.

    The laser's noise lies along its beams; point-to-plane distances scale it by the cosine of the
    incidence and so weight the poses unevenly. The range residual is the maximum-likelihood form.
    ``range_bias_m`` moves the board points along their rays, as a systematic ToF range error would.
    """
    laser_from_camera = _matrix(x)
    rot, t = laser_from_camera[:3, :3], laser_from_camera[:3, 3]
    out = []
    for obs in observations:
        normal = rot @ obs.normal
        offset = obs.offset + float(normal @ t) + range_bias_m * _ray_cosine(obs)
        pts = obs.laser_points[obs.on_board]
        ranges = np.linalg.norm(pts, axis=1)
        cosines = (pts @ normal) / ranges
        with np.errstate(divide="ignore"):
            predicted = offset / cosines
        out.append(np.where(cosines > 1e-3, ranges - predicted, 1.0))
    return np.concatenate(out)


def range_residuals(laser_from_camera: Array, obs: BoardObservation) -> Array:
    """The laser range residuals (m) of one pose's board returns through the transform ``laser_from_camera``."""
    return _residuals(_vector(laser_from_camera), [obs])


def _ray_cosine(obs: BoardObservation) -> float:
    """Mean cosine between the board's normal and its pixel rays: how far a range bias moves the plane."""
    if not len(obs.board_points):
        return 0.0
    rays = obs.board_points / np.linalg.norm(obs.board_points, axis=1, keepdims=True)
    return float(np.mean(rays @ obs.normal))


def _solve(observations: list[BoardObservation], start: Array) -> Array:
    x0 = _vector(start)
    initial = _residuals(x0, observations)
    sigma = float(np.clip(1.4826 * np.median(np.abs(initial)), SIGMA_MIN_M, SIGMA_MAX_M))
    result = least_squares(
        _residuals, x0, args=(observations,), loss="huber", f_scale=HUBER_SIGMAS * sigma, x_scale="jac"
    )
    return _matrix(result.x)


def calibrate_extrinsic(
    observations: Iterable[BoardObservation],
    initial: Array,
    source: str = "recording",
    depth_error: float = CORRECTED_DEPTH_ERROR_M,
) -> ExtrinsicResult:
    """Fit the laser -> camera transform (maps camera points into the laser frame) from board observations.

    ``depth_error`` is the systematic range error (m) left in the ToF points, for the uncertainty
    (:func:`tofnav_cli.calibration.uncertainty.depth_error_m`)."""
    obs = list(observations)
    with_plane = [o for o in obs if o.used]
    if len(with_plane) < MIN_POSES:
        raise InputError(
            f"{source}: board plane found in {len(with_plane)} of {len(obs)} frames, at least {MIN_POSES} needed"
        )
    _check_conditioning(with_plane, source)
    estimate = initial.copy()
    for tolerance in SEGMENT_TOLERANCES_M:
        camera_from_laser = invert(estimate)
        for o in with_plane:
            o.on_board = segment_laser(o, camera_from_laser, tolerance)
        counts = [int(o.on_board.sum()) for o in with_plane]
        if max(counts) == 0:
            raise InputError(
                f"{source}: the laser never cuts the board: no laser return within {tolerance:g} m of any of "
                f"{len(with_plane)} board planes (check the laser topic and the initial transform)"
            )
        for o, count in zip(with_plane, counts, strict=True):
            o.used = count >= MIN_LASER_POINTS
            o.reason = "" if o.used else f"{count} laser points on the board (at least {MIN_LASER_POINTS})"
        active = [o for o in with_plane if o.used]
        if len(active) < MIN_POSES:
            raise InputError(
                f"{source}: too few laser points on the board: {len(active)} poses with "
                f"{MIN_LASER_POINTS} or more "
                f"(most {max(counts)}), at least {MIN_POSES} poses needed"
            )
        estimate = _solve(active, estimate)
    active = [o for o in with_plane if o.used]
    for _ in range(2):
        per_pose = [float(np.sqrt(np.mean(_residuals(_vector(estimate), [o]) ** 2))) for o in active]
        limit = max(3.0 * float(np.median(per_pose)), 0.01)
        bad = [o for o, e in zip(active, per_pose, strict=True) if e > limit]
        if not bad or len(active) - len(bad) < MIN_POSES:
            break
        for o, e in zip(active, per_pose, strict=True):
            if e > limit:
                o.used = False
                o.reason = f"disagrees with the others: {1000 * e:.1f} mm RMS > {1000 * limit:.1f} mm"
        active = [o for o in active if o.used]
        estimate = _solve(active, estimate)
    singular = _check_conditioning(active, source)
    residuals = _residuals(_vector(estimate), active)
    dof = max(len(residuals) - 6, 1)
    sigma = float(np.sqrt(float(residuals @ residuals) / dof))
    terms = covariance_terms(
        laser_axes_jacobian(estimate, active),
        residuals,
        np.ones(len(residuals)),
        sigma,
        np.concatenate([np.full(int(o.on_board.sum()), i, np.int64) for i, o in enumerate(active)]),
        (_residuals(_vector(estimate), active, BIAS_STEP_M) - residuals) / BIAS_STEP_M,
        depth_error,
        STD_INFLATION,
    )
    cov = terms.total
    std = np.sqrt(np.abs(np.diag(cov)))
    observability, warnings = observability_report(cov, len(active), source)
    per_pose_all = []
    for o in obs:
        if o.on_board.any():
            per_pose_all.append(float(np.sqrt(np.mean(_residuals(_vector(estimate), [o]) ** 2))))
        else:
            per_pose_all.append(float("nan"))
    return ExtrinsicResult(
        laser_to_camera=estimate,
        initial=initial,
        observations=obs,
        rms_m=float(np.sqrt(np.mean(residuals**2))),
        per_pose_rms_m=per_pose_all,
        singular_values=singular,
        translation_std_m=[float(v) for v in std[3:]],
        rotation_std_deg=[float(np.degrees(v)) for v in std[:3]],
        observability=observability,
        warnings=warnings,
        terms=terms,
    )


def laser_axes_jacobian(estimate: Array, observations: list[BoardObservation]) -> Array:
    """Jacobian of the range residuals for rotations about the laser's x, y, z (through the camera origin),
    in radians, and translations along them, in metres, by central differences."""
    rot, t = estimate[:3, :3], estimate[:3, 3]
    step = 1e-6
    columns = []
    for k in range(6):
        shifted = []
        for sign in (1.0, -1.0):
            delta = np.zeros(6)
            delta[k] = sign * step
            m = np.eye(4)
            m[:3, :3] = Rotation.from_rotvec(delta[:3]).as_matrix() @ rot
            m[:3, 3] = t + delta[3:]
            shifted.append(_residuals(_vector(m), observations))
        columns.append((shifted[0] - shifted[1]) / (2.0 * step))
    return np.column_stack(columns)


def observability_report(cov: Array, poses: int, source: str) -> tuple[dict[str, Any], list[str]]:
    """Per-axis standard deviations and the weakest directions of the fit, and a warning per weak direction.

    The covariance is scaled by the weak limits (0.1 deg, 2.5 mm), so that rotations and translations
    compare; its eigenvectors are the directions the data determine least (the smallest singular
    directions of the scaled normal equations), named by the axes that make them up.
    """
    limits = np.array([np.radians(WEAK_ROTATION_STD_DEG)] * 3 + [WEAK_TRANSLATION_STD_M] * 3)
    std = np.sqrt(np.abs(np.diag(cov)))
    axes = {
        name: (float(np.degrees(v)) if i < 3 else float(v)) for i, (name, v) in enumerate(zip(AXES, std, strict=True))
    }
    if not np.isfinite(cov).all():
        return {"axis_std": axes, "weak_axes": list(AXES), "weakest_directions": []}, [
            f"{source}: the {poses} board poses leave the transform undetermined (singular normal equations)"
        ]
    scaled = cov / np.outer(limits, limits)
    values, vectors = np.linalg.eigh(scaled)
    directions = []
    warnings = []
    weak: list[str] = []
    for value, raw in sorted(zip(values, vectors.T, strict=True), key=lambda vv: -vv[0])[:3]:
        vector = raw * np.sign(raw[int(np.argmax(np.abs(raw)))])
        parts = {name: float(c) for name, c in zip(AXES, vector, strict=True) if abs(c) >= 0.3}
        relative = float(np.sqrt(max(value, 0.0)))
        directions.append({"components": parts, "std_over_limit": relative})
        named = [n for n in sorted(parts, key=lambda n: -abs(parts[n])) if n not in weak]
        if relative > 1.0 and named:
            weak.extend(named)
            detail = ", ".join(_axis_std(n, axes[n]) for n in sorted(parts, key=lambda n: -abs(parts[n])))
            advice = "; ".join(dict.fromkeys(ADVICE[n] for n in parts))
            warnings.append(
                f"{source}: weakly observed by the {poses} board poses: {detail} (std; limits "
                f"{WEAK_ROTATION_STD_DEG:g} deg, {1000 * WEAK_TRANSLATION_STD_M:g} mm): {advice}"
            )
    report = {
        "axis_std": axes,
        "axis_std_units": "roll, pitch, yaw: deg about the laser's axes; x, y, z: m along them",
        "weak_axes": weak,
        "weakest_directions": directions,
        "scaled_normal_singular_values": [float(1.0 / v) if v > 0 else float("inf") for v in values[::-1]],
    }
    return report, warnings


def _axis_std(name: str, value: float) -> str:
    if AXES.index(name) < 3:
        return f"{AXIS_NAMES[name]} {value:.3f} deg"
    return f"{AXIS_NAMES[name]} {1000 * value:.1f} mm"


def _check_conditioning(observations: list[BoardObservation], source: str) -> list[float]:
    """Singular values of the stacked board normals; InputError when the poses cannot fix six parameters."""
    normals = np.array([o.normal for o in observations])
    singular = [float(s) for s in np.linalg.svd(normals, compute_uv=False)]
    if singular[-1] / singular[0] < CONDITION_MIN:
        raise InputError(
            f"{source}: the {len(observations)} board poses are too alike (normal singular values "
            f"{', '.join(f'{s:.3f}' for s in singular)}): turn and tilt the board between poses"
        )
    return singular


def _vector(m: Array) -> Array:
    return np.concatenate([Rotation.from_matrix(m[:3, :3]).as_rotvec(), m[:3, 3]])


def snippets(parent: str, child: str, m: Array) -> dict[str, str]:
    """URDF joint and static_transform_publisher lines for the transform parent -> child."""
    from tofnav_cli.core.transforms import rpy_from_matrix

    x, y, z = (float(v) for v in m[:3, 3])
    roll, pitch, yaw = (float(v) for v in rpy_from_matrix(m))
    return {
        "urdf": (
            f'<joint name="{parent}_to_{child}" type="fixed">\n'
            f'  <parent link="{parent}"/>\n  <child link="{child}"/>\n'
            f'  <origin xyz="{x:.6f} {y:.6f} {z:.6f}" rpy="{roll:.6f} {pitch:.6f} {yaw:.6f}"/>\n</joint>'
        ),
        "ros1": (
            f"rosrun tf2_ros static_transform_publisher {x:.6f} {y:.6f} {z:.6f} "
            f"{yaw:.6f} {pitch:.6f} {roll:.6f} {parent} {child}"
        ),
        "ros2": (
            f"ros2 run tf2_ros static_transform_publisher --x {x:.6f} --y {y:.6f} --z {z:.6f} "
            f"--roll {roll:.6f} --pitch {pitch:.6f} --yaw {yaw:.6f} "
            f"--frame-id {parent} --child-frame-id {child}"
        ),
    }
