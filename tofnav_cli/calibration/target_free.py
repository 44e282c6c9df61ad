"""Target-free refinement of the laser -> ToF camera transform: the laser scan against ToF surfaces.

No board: every laser return that hits a surface the ToF camera also sees is a point-to-plane
correspondence. The surfaces are steep ones (walls, trunks, boxes): the camera of Teo looks down and
sees them only below the scan plane, so a surface is followed upwards to the scan plane as an upright
one (its local normal made level). For every laser return, the steep ToF pixels within a horizontal
radius of it (through the current estimate) give a local plane (principal components, checked for
thickness and extent); the return's distance to that plane is the residual. A robust (Huber) point-to-plane ICP
over several frames: the transform is solved with the correspondences held, the correspondences are
chosen again, with a gate that tightens. A weak prior on the initial transform keeps what the scene
cannot determine where it was; the posterior standard deviation of each axis against its prior says
which axes the data determined (upright surfaces fix x, y and yaw of the laser, not its height, roll
or pitch).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tofnav_cli.calibration.uncertainty import CORRECTED_DEPTH_ERROR_M, CovarianceTerms, covariance_terms
from tofnav_cli.config import TargetFreeConfig
from tofnav_cli.core.frames import LaserScan, ToFFrame
from tofnav_cli.core.transforms import invert, quaternion_from_matrix, rpy_from_matrix
from tofnav_cli.errors import InputError

Array = npt.NDArray[np.float64]
AXES = ("roll", "pitch", "yaw", "x", "y", "z")
BIAS_STEP_M = 1e-4


@dataclass
class SurfaceFrame:
    """What one frame contributes: its steep ToF points (camera frame) and its laser returns (laser frame)."""

    stamp_ns: int
    tof_points: Array  # N x 3 camera frame, steep surfaces only
    laser_points: Array  # M x 3 laser frame (z = 0)


@dataclass
class Correspondences:
    """Laser returns matched to local ToF planes (the planes in the camera frame)."""

    frame: npt.NDArray[np.int64]
    laser_points: Array  # K x 3 laser frame
    normals: Array  # K x 3 camera frame, unit
    anchors: Array  # K x 3 camera frame, a point of each plane

    def __len__(self) -> int:
        return len(self.laser_points)


@dataclass
class TargetFreeResult:
    laser_to_camera: Array  # maps camera points into the laser frame (parent laser, child camera)
    initial: Array
    frames: list[SurfaceFrame]
    correspondences: int
    frames_used: int
    rms_m: float
    median_abs_m: float
    std: list[float]  # posterior standard deviation per axis (rad, rad, rad, m, m, m), laser frame
    prior_std: list[float]
    determined: list[bool]
    refined: list[bool]
    undetermined_xy: list[float] | None
    iterations: list[dict[str, Any]] = field(default_factory=list)
    terms: CovarianceTerms | None = None

    def summary(self) -> dict[str, Any]:
        from tofnav_cli.calibration.extrinsic import rotation_angle_deg

        m = self.laser_to_camera
        return {
            "method": "target-free (laser returns against steep ToF surfaces, robust point-to-plane ICP)",
            "translation": [float(v) for v in m[:3, 3]],
            "rotation_rpy": [float(v) for v in rpy_from_matrix(m)],
            "rotation_quaternion": [float(v) for v in quaternion_from_matrix(m)],
            "rms_m": self.rms_m,
            "median_abs_residual_m": self.median_abs_m,
            "correspondences": self.correspondences,
            "frames_used": self.frames_used,
            "frames": len(self.frames),
            "uncertainty": {
                "axes": "rotation about and translation along the laser's axes, at the laser origin",
                "translation_std_m": self.std[3:],
                "rotation_std_deg": [float(np.degrees(v)) for v in self.std[:3]],
                "refined": [a for a, r in zip(AXES, self.refined, strict=True) if r],
                "held_at_initial": [a for a, r in zip(AXES, self.refined, strict=True) if not r],
                "determined_by_the_data": dict(zip(AXES, self.determined, strict=True)),
                "undetermined_direction_xy": self.undetermined_xy,
                **({"terms": self.terms.summary()} if self.terms is not None else {}),
            },
            "change_from_initial": {
                "translation_m": float(np.linalg.norm(m[:3, 3] - self.initial[:3, 3])),
                "rotation_deg": rotation_angle_deg(m, self.initial),
            },
            "iterations": self.iterations,
        }


def steep_points(frame: ToFFrame, laser_from_camera: Array, cfg: TargetFreeConfig, amplitude_min: float) -> Array:
    """Valid pixels of at least ``amplitude_min`` on steep surfaces (normal within ``cfg.max_normal_z``
    of the scan plane), camera frame.

    Normals come from the organized grid (differences over a few pixels), so that the ground, which
    the laser never sees, drops out before any neighbourhood is formed.
    """
    pts = frame.points.astype(np.float64)
    k = cfg.normal_step_px
    du = pts[k:-k, 2 * k :] - pts[k:-k, : -2 * k]
    dv = pts[2 * k :, k:-k] - pts[: -2 * k, k:-k]
    normals = np.cross(du, dv)
    norm = np.linalg.norm(normals, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        normals = normals / norm[..., None]
    centre = pts[k:-k, k:-k]
    ok = frame.valid[k:-k, k:-k] & np.isfinite(norm) & (norm > 0)
    ok &= frame.amplitude[k:-k, k:-k] >= amplitude_min
    ok &= np.linalg.norm(np.nan_to_num(centre), axis=-1) <= cfg.max_range_m
    # a normal across a depth jump is not a surface's
    span = np.maximum(np.linalg.norm(du, axis=-1), np.linalg.norm(dv, axis=-1))
    with np.errstate(invalid="ignore"):
        ok &= span < cfg.max_jump_m
    normals_l = normals[ok] @ laser_from_camera[:3, :3].T
    steep = np.abs(normals_l[:, 2]) < cfg.max_normal_z
    out: Array = centre[ok][steep]
    height = out @ laser_from_camera[:3, :3].T[:, 2] + laser_from_camera[2, 3]
    out = out[np.abs(height) <= cfg.max_height_m]
    step = max(1, len(out) // cfg.max_points_per_frame)
    return out[::step]


def surface_frame(
    frame: ToFFrame, scan: LaserScan, laser_from_camera: Array, cfg: TargetFreeConfig, amplitude_min: float
) -> SurfaceFrame:
    xy = scan.points_xy()
    keep = np.hypot(xy[:, 0], xy[:, 1]) <= cfg.max_range_m
    laser = np.column_stack([xy[keep], np.zeros(int(keep.sum()))])
    return SurfaceFrame(frame.stamp_ns, steep_points(frame, laser_from_camera, cfg, amplitude_min), laser)


def match(
    frames: list[SurfaceFrame], laser_from_camera: Array, gate_m: float, cfg: TargetFreeConfig
) -> Correspondences:
    """Local ToF planes for the laser returns, through the transform ``laser_from_camera``."""
    rot, t = laser_from_camera[:3, :3], laser_from_camera[:3, 3]
    idx_out, laser_out, normal_out, anchor_out = [], [], [], []
    for i, f in enumerate(frames):
        if len(f.tof_points) < cfg.min_plane_points or len(f.laser_points) == 0:
            continue
        tof_l = f.tof_points @ rot.T + t
        tree = cKDTree(tof_l[:, :2])
        neighbours = tree.query_ball_point(f.laser_points[:, :2], cfg.radius_m)
        for j, near in enumerate(neighbours):
            if len(near) < cfg.min_plane_points:
                continue
            local = f.tof_points[near]
            centre = local.mean(axis=0)
            _, s, vt = np.linalg.svd(local - centre, full_matrices=False)
            spread = s / np.sqrt(len(local))
            if spread[2] > cfg.max_thickness_m or spread[1] < cfg.min_extent_m:
                continue
            normal_l = rot @ vt[2]
            if abs(float(normal_l[2])) >= cfg.max_normal_z:
                continue
            normal = vt[2]
            # the anchor is chosen along the surface only: choosing by distance across it would pull
            # the plane towards the current estimate
            level = np.array([normal_l[0], normal_l[1], 0.0]) / np.linalg.norm(normal_l[:2])
            along = (tof_l[near, :2] - f.laser_points[j, :2]) @ np.array([-level[1], level[0]])
            close = np.asarray(near)[np.abs(along) <= cfg.anchor_radius_m]
            anchor = f.tof_points[close].mean(axis=0) if len(close) >= 3 else centre
            if abs(float(level @ (f.laser_points[j] - (rot @ anchor + t)))) > gate_m:
                continue
            idx_out.append(i)
            laser_out.append(f.laser_points[j])
            normal_out.append(normal)
            anchor_out.append(anchor)
    if not laser_out:
        empty = np.zeros((0, 3))
        return Correspondences(np.zeros(0, np.int64), empty, empty, empty)
    return Correspondences(
        np.asarray(idx_out, np.int64), np.asarray(laser_out), np.asarray(normal_out), np.asarray(anchor_out)
    )


def _compose(delta: Array, base: Array) -> Array:
    """The laser -> camera transform ``base`` moved by a rotation and translation in the laser frame."""
    step = np.eye(4)
    step[:3, :3] = Rotation.from_rotvec(delta[:3]).as_matrix()
    step[:3, 3] = delta[3:]
    out: Array = step @ base
    return out


def _data_residuals(delta: Array, base: Array, c: Correspondences, range_bias_m: float = 0.0) -> Array:
    """Distances of the laser returns to their surfaces, followed upright to the scan plane.

    The normals are made level in the laser frame: a patch a few centimetres tall below the plane
    cannot fix the tilt that the extrapolation would magnify, and a level normal keeps roll and pitch
    from trading against the translation. ``range_bias_m`` moves the ToF anchors along their rays, as a
    systematic range error of the camera would.
    """
    laser_from_camera = _compose(delta, base)
    rot, t = laser_from_camera[:3, :3], laser_from_camera[:3, 3]
    normals = c.normals @ rot.T
    normals[:, 2] = 0.0
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    moved = c.anchors * (1.0 + range_bias_m / np.linalg.norm(c.anchors, axis=1, keepdims=True))
    anchors = moved @ rot.T + t
    out: Array = np.einsum("ij,ij->i", c.laser_points - anchors, normals)
    return out


def refine_target_free(
    frames: Iterable[SurfaceFrame],
    initial: Array,
    cfg: TargetFreeConfig,
    source: str = "recording",
    depth_error: float = CORRECTED_DEPTH_ERROR_M,
) -> TargetFreeResult:
    """Refine the laser -> camera transform (maps camera points into the laser frame) without a target.

    ``depth_error`` is the systematic range error (m) left in the ToF points, for the uncertainty
    (:func:`tofnav_cli.calibration.uncertainty.depth_error_m`)."""
    frames = list(frames)
    prior = np.array([np.radians(cfg.prior_rotation_deg)] * 3 + [cfg.prior_translation_m] * 3)
    unknown = sorted(set(cfg.axes) - set(AXES))
    if unknown:
        raise InputError(f"target_free.axes: unknown axes {', '.join(unknown)} (expected some of {', '.join(AXES)})")
    free_axes = np.array([a in cfg.axes for a in AXES])
    estimate = initial.copy()
    iterations: list[dict[str, Any]] = []
    corr = Correspondences(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
    sigma = cfg.gates_m[0]
    cov = np.diag(prior**2)
    weak: Array | None = None
    basis = np.eye(6)
    for gate in cfg.gates_m:
        for _ in range(cfg.iterations_per_gate):
            corr = match(frames, estimate, gate, cfg)
            if len(corr) < cfg.min_correspondences:
                raise InputError(
                    f"{source}: {len(corr)} laser returns on steep ToF surfaces within {gate:g} m "
                    f"(at least {cfg.min_correspondences} needed; the target-free refinement needs walls, "
                    "trunks or boxes in both sensors' view)"
                )
            start = _data_residuals(np.zeros(6), estimate, corr)
            sigma = float(np.clip(1.4826 * np.median(np.abs(start)), cfg.sigma_min_m, gate))
            basis, weak = _basis(free_axes, corr, estimate, cfg.min_normal_spread)
            delta, cov = _solve(estimate, corr, _total(estimate, initial), prior, sigma, cfg.huber_sigmas, basis)
            previous = estimate
            estimate = _compose(delta, estimate)
            moved = float(np.linalg.norm(estimate[:3, 3] - previous[:3, 3]))
            iterations.append({"gate_m": gate, "correspondences": len(corr), "sigma_m": sigma, "step_m": moved})
            if moved < 1e-5 and np.linalg.norm(delta[:3]) < 1e-6:
                break
    residuals = _data_residuals(np.zeros(6), estimate, corr)
    terms = uncertainty_terms(estimate, corr, basis, sigma, cfg, depth_error)
    # whether the data determine an axis is the data's information against the prior's, noise alone
    white_std = np.sqrt(np.abs(np.diag(cov)))
    std = terms.std()
    determined = [
        bool(f and sd < cfg.determined_fraction * p) for f, sd, p in zip(free_axes, white_std, prior, strict=True)
    ]
    if weak is not None:
        # along a single surface: the axis the undetermined direction mostly follows is not determined
        for k in (3, 4):
            if abs(float(weak[k - 3])) > 0.5:
                determined[k] = False
    return TargetFreeResult(
        laser_to_camera=estimate,
        initial=initial,
        frames=frames,
        correspondences=len(corr),
        frames_used=len(set(corr.frame.tolist())),
        rms_m=float(np.sqrt(np.mean(residuals**2))),
        median_abs_m=float(np.median(np.abs(residuals))),
        std=[float(v) for v in std],
        prior_std=[float(v) for v in prior],
        determined=determined,
        undetermined_xy=None if weak is None else [float(v) for v in weak],
        refined=[bool(f) for f in free_axes],
        iterations=iterations,
        terms=terms,
    )


def _total(estimate: Array, initial: Array) -> Array:
    """How far ``estimate`` is from ``initial``, as a rotation vector and translation in the laser frame."""
    step = estimate @ invert(initial)
    out: Array = np.concatenate([Rotation.from_matrix(step[:3, :3]).as_rotvec(), step[:3, 3]])
    return out


def _solve(
    base: Array,
    c: Correspondences,
    offset: Array,
    prior: Array,
    sigma: float,
    huber_sigmas: float,
    basis: Array,
) -> tuple[Array, Array]:
    """Gauss-Newton with Huber weights (reweighted each step) and a Gaussian prior on the initial transform.

    The step is confined to the columns of ``basis`` (6 x k): the axes refined, less a direction that
    the surfaces cannot fix. The prior is kept out of the robust loss so that it holds what the scene
    cannot determine. Returns the step and the covariance (6 x 6, zero outside the basis).
    """
    delta = np.zeros(6)
    inv_prior = np.diag(1.0 / prior**2)
    reduced = basis.T @ inv_prior @ basis
    for _ in range(8):
        r = _data_residuals(delta, base, c)
        jac = _jacobian(delta, base, c, basis)
        w = _huber_weights(r, huber_sigmas * sigma)
        reduced = (jac.T * w) @ jac / sigma**2 + basis.T @ inv_prior @ basis
        grad = (jac.T * w) @ r / sigma**2 + basis.T @ ((offset + delta) / prior**2)
        step = basis @ np.linalg.solve(reduced, grad)
        delta = delta - step
        if np.linalg.norm(step[:3]) < 1e-8 and np.linalg.norm(step[3:]) < 1e-7:
            break
    try:
        cov = basis @ np.linalg.inv(reduced) @ basis.T
    except np.linalg.LinAlgError:
        cov = basis @ basis.T * np.diag(prior**2)
    return delta, cov


def _jacobian(delta: Array, base: Array, c: Correspondences, basis: Array) -> Array:
    """Jacobian of the residuals along the columns of ``basis``, by central differences."""
    eps = 1e-6
    jac = np.empty((len(c), basis.shape[1]))
    for k in range(basis.shape[1]):
        h = eps * basis[:, k]
        jac[:, k] = (_data_residuals(delta + h, base, c) - _data_residuals(delta - h, base, c)) / (2 * eps)
    return jac


def _huber_weights(r: Array, limit: float) -> Array:
    out: Array = np.where(np.abs(r) <= limit, 1.0, limit / np.maximum(np.abs(r), 1e-12))
    return out


def uncertainty_terms(
    estimate: Array,
    c: Correspondences,
    basis: Array,
    sigma: float,
    cfg: TargetFreeConfig,
    depth_error: float,
) -> CovarianceTerms:
    """The covariance terms at the solution (calibration/uncertainty.py), for the six axes.

    Correspondences whose laser returns fall in the same cell of twice the plane radius share their ToF
    patch, in every frame of a robot standing still: they form one group of the clustered term.
    """
    prior = np.array([np.radians(cfg.prior_rotation_deg)] * 3 + [cfg.prior_translation_m] * 3)
    residuals = _data_residuals(np.zeros(6), estimate, c)
    cell = np.floor(c.laser_points[:, :2] / (2.0 * cfg.radius_m)).astype(np.int64)
    _, groups = np.unique(cell, axis=0, return_inverse=True)
    bias = (_data_residuals(np.zeros(6), estimate, c, BIAS_STEP_M) - residuals) / BIAS_STEP_M
    terms = covariance_terms(
        _jacobian(np.zeros(6), estimate, c, basis),
        residuals,
        _huber_weights(residuals, cfg.huber_sigmas * sigma),
        sigma,
        groups.reshape(-1).astype(np.int64),
        bias,
        depth_error,
        cfg.std_inflation,
        basis.T @ np.diag(1.0 / prior**2) @ basis,
    )
    return terms.in_basis(basis)


def _basis(
    free_axes: npt.NDArray[np.bool_], c: Correspondences, laser_from_camera: Array, min_spread: float
) -> tuple[Array, Array | None]:
    """Directions of the step: the free axes, with x and y merged into one when the surfaces are parallel.

    Level normals all alike (a single wall) fix the translation across the surface only; the noise of
    the local normals would otherwise lend the direction along it a spurious precision. Returns the
    basis and the undetermined horizontal direction (or None).
    """
    columns = [np.eye(6)[k] for k in range(3) if free_axes[k]]
    weak: Array | None = None
    if free_axes[3] and free_axes[4]:
        level = (c.normals @ laser_from_camera[:3, :3].T)[:, :2]
        level /= np.linalg.norm(level, axis=1, keepdims=True)
        values, vectors = np.linalg.eigh(level.T @ level / len(level))
        if np.sqrt(max(values[0], 0.0) / values[1]) < min_spread:
            weak = vectors[:, 0]
            columns.append(np.concatenate([np.zeros(3), vectors[:, 1], [0.0]]))
        else:
            columns += [np.eye(6)[3], np.eye(6)[4]]
    else:
        columns += [np.eye(6)[k] for k in (3, 4) if free_axes[k]]
    if free_axes[5]:
        columns.append(np.eye(6)[5])
    return np.array(columns).T, weak


def collect_frames(
    pairs: Iterable[tuple[ToFFrame, LaserScan]], initial: Array, cfg: TargetFreeConfig, amplitude_min: float
) -> list[SurfaceFrame]:
    """At most ``cfg.max_frames`` frames spread evenly over the recording, streamed; ToF pixels below
    ``amplitude_min`` (the chain's amplitude threshold, 3.2.1) are left out.

    When the list is full every other frame is dropped and the stride doubles, so memory stays bounded
    whatever the recording's length.
    """
    kept: list[SurfaceFrame] = []
    stride = 1
    for i, (frame, scan) in enumerate(pairs):
        if i % stride:
            continue
        kept.append(surface_frame(frame, scan, initial, cfg, amplitude_min))
        if len(kept) > cfg.max_frames:
            kept = kept[::2]
            stride *= 2
    return kept
