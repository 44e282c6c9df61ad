"""The artifact model: each artifact changes the measurement as stated at its level, never the truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from tofnav_cli.config import Config
from tofnav_cli.errors import InputError
from tofnav_cli.io.camcube import demodulate
from tofnav_cli.synth import raycast
from tofnav_cli.synth.artifacts import ArtifactModel, ArtifactParams, artifact_params, parse_assignments
from tofnav_cli.synth.raycast import LABEL_GROUND, LABEL_OBSTACLE, SceneGeometry
from tofnav_cli.synth.sensor import Measurement, SensorParams

H, W = 40, 60
SENSOR = SensorParams.of(Config().camera)


def _rays() -> npt.NDArray[np.float32]:
    rays = np.zeros((H, W, 3), np.float32)
    rays[..., 2] = 1.0
    return rays


def _measurement(distance: npt.NDArray[np.float64], amplitude: float = 1000.0) -> Measurement:
    d = distance.astype(np.float32)
    amp = np.full((H, W), amplitude, np.float32)
    return Measurement(d, amp, amp * 2, np.zeros((4, H, W), np.float32), np.zeros((H, W), bool))


def _apply(
    params: ArtifactParams,
    distance: npt.NDArray[np.float64],
    labels: npt.NDArray[np.uint8] | None = None,
    hit_xy: npt.NDArray[np.float64] | None = None,
    geometry: SceneGeometry | None = None,
    amplitude: float = 1000.0,
    seed: int = 0,
) -> Measurement:
    truth = distance.astype(np.float32)
    labels = np.full((H, W), LABEL_GROUND, np.uint8) if labels is None else labels
    hit_xy = np.zeros((H, W, 2)) if hit_xy is None else hit_xy
    before = (truth.copy(), labels.copy(), hit_xy.copy())
    model = ArtifactModel(params, SENSOR, geometry or SceneGeometry([]), _rays(), seed)
    out, depth = model.apply(_measurement(distance, amplitude), truth, labels, hit_xy)
    np.testing.assert_array_equal(truth, before[0])  # the truth is the scene's: never written
    np.testing.assert_array_equal(labels, before[1])
    np.testing.assert_array_equal(hit_xy, before[2])
    np.testing.assert_array_equal(depth, out.distance)  # rays along z: z-depth = range
    return out


def _flat(value: float = 2.0) -> npt.NDArray[np.float64]:
    return np.full((H, W), value)


def test_defaults_are_the_plain_camcube_and_clean_drops_its_errors() -> None:
    assert not ArtifactParams().active
    assert ArtifactParams().sensor_params(SENSOR) is SENSOR
    clean = ArtifactParams(base="clean").sensor_params(SENSOR)
    assert clean.shot_gain == clean.read_noise == clean.wiggling_amplitude_m == 0.0
    assert clean.fixed_pattern_std_m == clean.fixed_pattern_tilt_m == 0.0


def test_saturation_drops_close_returns_only() -> None:
    distance = np.linspace(0.2, 3.0, W)[np.newaxis].repeat(H, 0)
    out = _apply(ArtifactParams(saturation_range_m=0.8), distance)
    close = distance < 0.8
    assert np.isnan(out.distance[close]).all() and out.saturated[close].all()
    np.testing.assert_allclose(out.distance[~close], distance[~close], atol=1e-6)
    assert not out.saturated[~close].any()


@pytest.mark.parametrize(("law", "power"), [("constant", 0.0), ("inverse_sqrt", 0.5), ("inverse", 1.0)])
def test_noise_law_gives_the_stated_std_at_each_amplitude(law: str, power: float) -> None:
    params = ArtifactParams(noise_law=law, noise_m=0.01, noise_reference_amplitude=1000.0)
    for amplitude in (1000.0, 250.0):
        out = _apply(params, _flat(), amplitude=amplitude)
        expected = 0.01 * (1000.0 / amplitude) ** power
        assert np.std(out.distance - 2.0) == pytest.approx(expected, rel=0.08)
        assert abs(np.mean(out.distance - 2.0)) < 3 * expected / np.sqrt(H * W)


def test_noise_std_is_capped_where_the_amplitude_vanishes() -> None:
    out = _apply(ArtifactParams(noise_law="inverse", noise_m=0.01, noise_max_m=0.05), _flat(3.0), amplitude=1e-3)
    assert np.std(out.distance[out.distance > 0] - 3.0) < 0.06


@pytest.mark.parametrize(("amplitude", "period"), [(0.012, 1.87), (0.03, 0.5)])
def test_wiggling_is_the_stated_sinusoid_of_range(amplitude: float, period: float) -> None:
    distance = np.linspace(0.5, 5.0, H * W).reshape(H, W)
    out = _apply(ArtifactParams(wiggle_amplitude_m=amplitude, wiggle_period_m=period), distance)
    expected = amplitude * np.sin(2 * np.pi * distance / period)
    np.testing.assert_allclose(out.distance - distance, expected, atol=2e-6)


def test_multipath_lengthens_the_ground_at_the_foot_of_an_obstacle() -> None:
    wall = raycast.box("wall", (2.0, 0.0), (0.1, 2.0, 1.0), 0.0, LABEL_OBSTACLE, albedo=0.5)
    ground = raycast.ground_with_holes((-5, 5, -5, 5), [], LABEL_GROUND, 0.3)
    geometry = SceneGeometry([ground, wall])
    xs = np.linspace(0.5, 1.95, W)  # ground points in front of the wall face at x 1.95
    hit_xy = np.stack(np.broadcast_arrays(xs[np.newaxis], np.zeros((H, 1))), axis=-1).astype(np.float64)
    labels = np.full((H, W), LABEL_GROUND, np.uint8)
    labels[:, -1] = LABEL_OBSTACLE
    params = ArtifactParams(multipath_m=0.04, multipath_reach_m=0.5)
    out = _apply(params, _flat(), labels=labels, hit_xy=hit_xy, geometry=geometry)
    extra = out.distance - 2.0
    assert np.all(extra >= -1e-6) and extra[:, -2].max() == pytest.approx(0.04, abs=0.004)
    assert np.all(extra[:, xs < 1.95 - 0.55] == 0.0)  # beyond the reach: unchanged
    assert np.all(extra[:, -1] == 0.0)  # the obstacle itself: unchanged
    assert np.all(np.diff(extra[0, :-1]) >= -1e-6)  # grows towards the corner


@pytest.mark.parametrize("axis", ["rows", "columns", "both"])
def test_flying_pixels_mix_neighbours_across_jumps_along_the_axis(axis: str) -> None:
    distance = _flat(1.0)
    distance[:, W // 2 :] = 3.0  # a vertical edge: a jump along rows only
    out = _apply(ArtifactParams(flying_fraction=1.0, flying_axis=axis), distance)
    changed = np.abs(out.distance - distance) > 1e-6
    if axis == "columns":
        assert not changed.any()
        return
    assert set(np.flatnonzero(changed.any(axis=0))) <= {W // 2 - 1, W // 2}
    mixed = out.distance[changed]
    assert np.all((mixed > 1.0) & (mixed < 3.0))
    share = changed[:, W // 2 - 1 : W // 2 + 1].mean()
    # each edge pixel mixes when its random neighbour is across the edge (half of them), along rows
    assert share == pytest.approx(0.5 if axis == "rows" else 0.25, abs=0.12)


def test_flying_fraction_is_the_share_of_jump_pixels_mixed() -> None:
    distance = _flat(1.0)
    distance[:, ::2] = 3.0  # every row neighbour across a jump
    out = _apply(ArtifactParams(flying_fraction=0.3, flying_axis="rows"), distance)
    assert (np.abs(out.distance - distance) > 1e-6).mean() == pytest.approx(0.3, abs=0.05)


def test_outliers_at_the_stated_fraction_and_scale() -> None:
    out = _apply(ArtifactParams(outlier_fraction=0.01, outlier_scale_min=0.3, outlier_scale_max=1.5), _flat())
    ratio = out.distance / 2.0
    moved = np.abs(ratio - 1.0) > 1e-6
    assert moved.mean() == pytest.approx(0.01, abs=0.005)
    assert ratio[moved].min() >= 0.3 - 1e-6 and ratio[moved].max() <= 1.5 + 1e-6


def test_amplitude_scale_changes_units_and_raw_samples_demodulate_to_the_distance() -> None:
    distance = np.linspace(0.5, 6.0, H * W).reshape(H, W)
    out = _apply(ArtifactParams(amplitude_scale=0.1, wiggle_amplitude_m=0.01), distance)
    np.testing.assert_allclose(out.amplitude, 100.0, rtol=1e-6)
    np.testing.assert_allclose(out.intensity, 200.0, rtol=1e-6)
    back = demodulate(*out.samples, SENSOR.modulation_frequency_hz)
    np.testing.assert_allclose(back.distance, out.distance, atol=1e-4)
    np.testing.assert_allclose(back.amplitude, out.amplitude, rtol=1e-4)


def test_same_seed_same_measurement_other_seed_other() -> None:
    params = ArtifactParams(noise_law="inverse", noise_m=0.01, outlier_fraction=0.01, flying_fraction=0.5)
    distance = _flat(1.0)
    distance[:, ::3] = 2.0
    a, b = _apply(params, distance, seed=4), _apply(params, distance, seed=4)
    assert a.distance.tobytes() == b.distance.tobytes() and a.samples.tobytes() == b.samples.tobytes()
    assert a.distance.tobytes() != _apply(params, distance, seed=5).distance.tobytes()


@pytest.mark.parametrize(
    ("values", "needle"),
    [
        ({"wiggle": 1.0}, "unknown artifact"),
        ({"noise_law": "cubic"}, "expected one of"),
        ({"outlier_fraction": 2.0}, r"in \[0, 1\]"),
        ({"amplitude_scale": 0.0}, r"> 0"),
        ({"multipath_m": -0.01}, ">= 0"),
        ({"outlier_scale_min": 2.0}, "above outlier_scale_max"),
    ],
)
def test_bad_artifact_values_name_the_key(values: dict[str, object], needle: str) -> None:
    with pytest.raises(InputError, match=needle):
        artifact_params(values, "[artifacts] ")


def test_flag_assignments() -> None:
    assert parse_assignments(["noise_m=0.02", "noise_law=inverse"]) == {"noise_m": 0.02, "noise_law": "inverse"}
    with pytest.raises(InputError, match="KEY=VALUE"):
        parse_assignments(["noise_m"])


def test_scene_file_artifacts_table() -> None:
    from tofnav_cli.synth.scenes import load_scene

    scene = load_scene("other_tof", Config())
    assert scene.artifacts.noise_law == "inverse" and scene.artifacts.amplitude_scale == 0.2
    assert scene.artifacts.active and scene.driven


def test_scene_file_bad_artifact_names_file_and_key(tmp_path: Path) -> None:
    from tofnav_cli.synth.scenes import load_scene

    path = tmp_path / "bad.toml"
    path.write_text("[artifacts]\nwiggle_period_m = 0\n")
    with pytest.raises(InputError, match=r"bad.toml: \[artifacts\] wiggle_period_m"):
        load_scene(path, Config())
