from dataclasses import replace

import numpy as np
import pytest

from tofnav_cli.config import CameraConfig
from tofnav_cli.synth.sensor import SensorParams, measure


@pytest.mark.parametrize("distance", [0.7, 1.0, 1.5, 2.0, 3.0, 5.0])
def test_without_harmonic_the_mean_distance_is_unbiased(distance: float) -> None:
    params = replace(SensorParams.of(CameraConfig()), wiggling_amplitude_m=0.0)
    ranges = np.full((40, 40, 1), distance)
    m = measure(ranges, np.full_like(ranges, 0.6), np.ones((40, 40)), params, np.random.default_rng(1))
    assert not m.saturated.any()
    assert (m.samples >= 0).all()
    assert abs(float(np.nanmean(m.distance)) - distance) < 0.002
