import numpy as np

from tests.chain.scenes import base_from_camera, thesis_camera
from tofnav_cli.chain import holes
from tofnav_cli.chain.average import range_noise


def _ground() -> tuple[holes.GroundModel, np.ndarray, np.ndarray]:
    """The thesis camera's rays cut with the ground (to 5 m), raw ranges on the ground, amplitudes."""
    cam = thesis_camera(0.5)
    model = holes.ground_model(cam.pixel_rays(), base_from_camera(), 5.0)
    raw = model.expected_range.copy()
    amplitude = np.where(np.isfinite(raw), 8.0e3 / np.nan_to_num(raw, nan=1.0) ** 2, 0.0)
    return model, raw, amplitude


def _far_pixels(model: holes.GroundModel, lo: float, hi: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.argwhere((model.expected_range > lo) & (model.expected_range < hi))


def test_far_return_beyond_the_ground_is_hole_evidence_below_the_amplitude_threshold() -> None:
    model, raw, amplitude = _ground()
    r, c = _far_pixels(model, 3.0, 3.2)[len(_far_pixels(model, 3.0, 3.2)) // 2]
    raw[r : r + 2, c : c + 3] += 0.8  # a 2 x 3 patch sees a pit floor 0.8 m beyond the ground
    amplitude[r : r + 2, c : c + 3] = 120.0  # dark: the amplitude filter drops it
    sigma = range_noise(amplitude, raw.shape, 12.5, 0.008)
    ev = holes.far_range_evidence(raw, sigma, model, 1.5, 0.3, 5.0, 4)
    assert ev[r : r + 2, c : c + 3].all() and int(ev.sum()) == 6
    cells = holes.evidence_cells(ev, model, 0.05)
    assert cells.shape[0] >= 1
    assert np.all(np.hypot(cells[:, 0], cells[:, 1]) > 2.0)


def test_far_test_ignores_dark_ground_lone_returns_and_near_pixels() -> None:
    model, raw, amplitude = _ground()
    far = _far_pixels(model, 3.0, 4.5)
    r, c = far[len(far) // 3]
    raw[r, c] += 0.8  # one lone long return: noise, not a hole
    r2, c2 = far[2 * len(far) // 3]
    raw[r2 : r2 + 2, c2 : c2 + 3] += 0.4
    amplitude[r2 : r2 + 2, c2 : c2 + 3] = 20.0  # so dark that 0.4 m is within its noise
    near = _far_pixels(model, 0.8, 1.2)
    rn, cn = near[len(near) // 2]
    raw[rn : rn + 2, cn : cn + 3] += 0.8  # within check_range: the near tests' business
    amplitude *= 0.05  # all ground below the amplitude threshold: dark ground is no hole
    amplitude[r2 : r2 + 2, c2 : c2 + 3] = 20.0
    amplitude[r, c] = 1000.0  # bright enough to count alone, but alone
    sigma = range_noise(amplitude, raw.shape, 12.5, 0.008)
    ev = holes.far_range_evidence(raw, sigma, model, 1.5, 0.3, 5.0, 4)
    assert not ev.any()
