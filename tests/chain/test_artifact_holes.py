"""Hole detection against two artifacts of other ToF cameras: saturation close by, scattered long returns far off.

Each test builds the failure on a small scene (flat ground, the thesis camera) and checks that the rule
that fixes it is what keeps the hole branch quiet: with the rule off, the same frames report a hole.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tests.chain.scenes import Pit, Scene, base_from_camera, drive, thesis_camera
from tofnav_cli.chain import holes
from tofnav_cli.chain.average import range_noise
from tofnav_cli.chain.pipeline import run_chain
from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame

SATURATION_M = 1.2  # beyond the far edge of the thesis zones (1.03 m): the whole centre zone saturates
FULL_SCALE_AMPLITUDE = 8000.0  # a saturated pixel's amplitude: far above any threshold
DIM_FACTOR = 0.01  # a sensor this much darker: the zones' ground (amplitude 600 .. 30,000 here) below 200


def _saturate(frame: ToFFrame) -> ToFFrame:
    """The frame as a camera that saturates below SATURATION_M: no range there, a high amplitude."""
    close = frame.valid & (np.linalg.norm(frame.points, axis=-1) < SATURATION_M)
    points = np.where(close[..., None], np.nan, frame.points).astype(np.float32)
    amplitude = np.where(close, FULL_SCALE_AMPLITUDE, frame.amplitude).astype(np.float32)
    return dataclasses.replace(frame, points=points, amplitude=amplitude, valid=frame.valid & ~close)


def _hole_frames(scene: Scene, config: Config, frames: int = 8) -> list[int]:
    raw, tf, _ = drive(scene, frames, 0.03)
    results = run_chain([_saturate(f) for f in raw], tf, config)
    return [r.index for r in results if r.holes.cells_xy.shape[0] > 0]


def test_saturated_near_ground_is_not_a_hole() -> None:
    # the thesis zones lie 0.28 .. 0.51 m ahead, at ranges 0.82 .. 1.03 m
    assert _hole_frames(Scene(), Config()) == []
    off = Config()
    off.holes.saturated_occludes = False
    assert _hole_frames(Scene(), off) != []  # the zone read its saturated pixels as missing ground


def test_a_pit_beyond_the_saturated_range_is_still_found() -> None:
    pit = Scene(pits=[Pit((1.2, -0.4), (1.8, 0.4), 0.5)])
    assert _hole_frames(pit, Config()) != []


def _far_ground() -> tuple[holes.GroundModel, np.ndarray, np.ndarray, np.ndarray]:
    """The thesis camera's ground to 5 m, raw ranges on it, amplitudes, and the far pixels' mask."""
    model = holes.ground_model(thesis_camera(0.5).pixel_rays(), base_from_camera(), 5.0)
    raw = model.expected_range.copy()
    amplitude = np.where(np.isfinite(raw), 8.0e3 / np.nan_to_num(raw, nan=1.0) ** 2, 0.0)
    with np.errstate(invalid="ignore"):
        far = np.isfinite(raw) & (raw > 1.5)
    return model, raw, amplitude, far


def _far_evidence(
    model: holes.GroundModel, raw: np.ndarray, amplitude: np.ndarray, far: np.ndarray, share: float
) -> np.ndarray:
    sigma = range_noise(amplitude, raw.shape, 12.5, 0.008)
    with np.errstate(invalid="ignore"):
        beyond = far & (raw - model.expected_range > 0.3) & (raw - model.expected_range > 5.0 * sigma)
    return holes.keep_groups(holes.coherent(beyond, far, 5, share), 4)


def test_scattered_long_returns_far_off_are_not_a_hole() -> None:
    model, raw, amplitude, far = _far_ground()
    rng = np.random.default_rng(1)
    # 5 % of the far pixels 0.8 m long (outliers, noise tails of a noisier sensor than the model says)
    picked = far & (rng.random(raw.shape) < 0.05)
    raw[picked] += 0.8
    assert holes.keep_groups(picked, 4).any()  # the group size test alone takes some as a hole
    assert not _far_evidence(model, raw, amplitude, far, 0.8).any()
    assert _far_evidence(model, raw, amplitude, far, 0.0).any()


def test_a_far_mouth_one_row_high_is_still_evidence() -> None:
    model, raw, amplitude, far = _far_ground()
    rows, cols = np.nonzero(far & (raw > 3.0) & (raw < 3.3))
    r, c = int(np.median(rows)), int(np.median(cols))
    raw[r, c : c + 8] += 0.8  # one row of 8 pixels sees a pit floor beyond the ground (a far, narrow pit)
    ev = _far_evidence(model, raw, amplitude, far, 0.8)
    assert ev[r, c : c + 8].all() and int(ev.sum()) == 8  # its ends too


def test_saturated_pixels_need_an_amplitude_at_the_threshold() -> None:
    valid = np.array([[True, False, False]])
    amplitude = np.array([[500.0, 300.0, 50.0]])
    sat = holes.saturated_pixels(valid, amplitude, 200.0)
    assert sat is not None and sat.tolist() == [[False, True, False]]
    assert holes.saturated_pixels(valid, amplitude, 0.0) is None  # the filter is off: no scale to tell by


def _darken(frame: ToFFrame, factor: float) -> ToFFrame:
    """The frame as a sensor whose amplitude reads ``factor`` times the CamCube's (ranges unchanged)."""
    return dataclasses.replace(frame, amplitude=(frame.amplitude * factor).astype(np.float32))


def _dim_hole_frames(scene: Scene, config: Config, frames: int = 8) -> list[int]:
    raw, tf, _ = drive(scene, frames, 0.03)
    results = run_chain([_darken(f, DIM_FACTOR) for f in raw], tf, config)
    return [r.index for r in results if r.holes.cells_xy.shape[0] > 0]


def test_ground_too_dim_for_the_threshold_is_not_a_hole() -> None:
    # the thesis threshold removes the zones' ground returns, which lie on the plane
    assert _dim_hole_frames(Scene(), Config()) == []
    off = Config()
    off.holes.dim_ground_sigmas = 0.0
    assert _dim_hole_frames(Scene(), off) != []  # the zones read their dim ground as missing ground


def test_dim_returns_from_below_the_plane_stay_hole_evidence() -> None:
    model = holes.ground_model(thesis_camera(0.5).pixel_rays(), base_from_camera(), 5.0)
    rays = thesis_camera(0.5).pixel_rays()
    ranged = np.isfinite(model.expected_range)
    amplitude = np.full(ranged.shape, 100.0)  # below the threshold; noise hypot(12.5 / 100, 0.008) = 0.125 m
    returned = np.zeros(ranged.shape, np.bool_)
    on_ground = rays * np.nan_to_num(model.expected_range)[..., None]
    in_pit = rays * np.nan_to_num(model.expected_range + 0.5)[..., None]  # 4 std beyond the plane

    def dim(points: np.ndarray, kept: np.ndarray, sigmas: float = 3.0) -> np.ndarray | None:
        return holes.dim_ground_pixels(points, ranged, kept, model, amplitude, 12.5, 0.008, sigmas)

    assert dim(on_ground, returned)[ranged].all()  # type: ignore[index]
    assert not dim(in_pit, returned).any()  # type: ignore[union-attr]
    assert not dim(on_ground, ~returned).any()  # type: ignore[union-attr]  (kept: not dim)
    assert dim(on_ground, returned, 0.0) is None
