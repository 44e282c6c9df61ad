"""Mode noise with a limit above the thesis's equivalent keeps dim returns the chain can classify, at any scale.

A kerb top 2.5 cm above the climbable step, 2 m ahead, seen at grazing incidence and dark (a tenth of
the helper scene's albedo): its amplitude, about 230 in CamCube units, is below the threshold where the
range noise reaches 0.063 m (the thesis's 200 on the CamCube). The range noise of such a return runs
mostly along the line of sight, nearly level there, so the average filter and the height test still
find the top; a limit of 0.4 m keeps it, in whatever units the amplitude is reported.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from tests.chain.scenes import Box, Scene, drive, sensor_params
from tofnav_cli.app.amplitude import resolve_amplitude
from tofnav_cli.chain.pipeline import run_chain
from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.core.transforms import TransformBuffer
from tofnav_cli.io.labels import Label

KERB = Box((1.6, -0.6, 0.0), (1.8, 0.6, 0.075))
DARKER = 0.1


def _dark_kerb(frames: int = 10) -> tuple[list[ToFFrame], TransformBuffer, npt.NDArray[np.bool_]]:
    """The drive towards the kerb, its top's amplitude scaled by DARKER with the range noise that goes with it."""
    raw, tf, hits = drive(Scene(boxes=[KERB]), frames, 0.03)
    params, rng = sensor_params(), np.random.default_rng(5)
    out, top = [], np.zeros(0, bool)
    for frame, (_, hit) in zip(raw, hits, strict=True):
        with np.errstate(invalid="ignore"):
            top = (hit[..., 0] > KERB.lo[0]) & (hit[..., 0] < KERB.hi[0]) & (hit[..., 2] > KERB.hi[2] - 0.001)
        amplitude = frame.amplitude.astype(np.float64)
        before = params.expected_depth_std(amplitude, frame.intensity)
        amplitude = np.where(top, amplitude * DARKER, amplitude)
        extra = np.sqrt(np.maximum(params.expected_depth_std(amplitude, frame.intensity) ** 2 - before**2, 0.0))
        rng_m = np.linalg.norm(frame.points, axis=-1)
        scale = (rng_m + np.where(top, extra * rng.standard_normal(rng_m.shape), 0.0)) / rng_m
        dark = ToFFrame.from_points(
            frame.stamp_ns,
            frame.frame_id,
            (frame.points * scale[..., None]).astype(np.float32),
            amplitude.astype(np.float32),
            frame.intensity,
            camera=frame.camera,
        )
        dark.index = frame.index
        out.append(dark)
    return out, tf, top


def _top_found(config: Config, amplitude_scale: float) -> tuple[float, float]:
    """The derived threshold and the share of the kerb top's pixels labelled obstacle in the last frame."""
    frames, tf, top = _dark_kerb()
    for frame in frames:
        frame.amplitude = (frame.amplitude * amplitude_scale).astype(np.float32)
    setting = resolve_amplitude(config, frames[0], frames, calibration=None, where="kerb")
    assert setting.fit is not None and top.sum() > 100
    assert 150.0 < np.median(frames[-1].amplitude[top]) / amplitude_scale < 300.0
    last = list(run_chain(frames, tf, setting.config))[-1]
    return setting.config.amplitude_filter.threshold, float((last.labels == Label.OBSTACLE)[top].mean())


@pytest.mark.parametrize("amplitude_scale", [0.1, 1.0, 10.0])
def test_a_wider_noise_limit_keeps_a_dark_kerb_top_at_every_scale(amplitude_scale: float) -> None:
    config = Config()
    config.amplitude_filter.mode = "noise"
    config.amplitude_filter.noise_limit_m = 0.4
    threshold, found = _top_found(config, amplitude_scale)
    assert threshold < 100.0 * amplitude_scale  # below the dark top's amplitude in these units
    assert found > 0.25


def test_the_default_limit_the_thesis_equivalent_drops_it() -> None:
    config = Config()
    config.amplitude_filter.mode = "noise"
    config.traversability.dim_obstacle_sigmas = 0.0  # the filter alone: the dim returns are dropped
    assert config.amplitude_filter.noise_limit_m == 0.063
    threshold, found = _top_found(config, 1.0)
    assert threshold > 230.0 and found == 0.0
