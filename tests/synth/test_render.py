"""ToFRig renders any geometry: a textured board in front of the camera shows its texture."""

from __future__ import annotations

import numpy as np

from tofnav_cli.config import Config
from tofnav_cli.synth.generate import camera_model
from tofnav_cli.synth.raycast import SceneGeometry, rectangle
from tofnav_cli.synth.render import ToFRig
from tofnav_cli.synth.sensor import SensorParams


def test_checkerboard_amplitude_follows_the_texture() -> None:
    def halves(s: np.ndarray, t: np.ndarray) -> np.ndarray:
        return np.where(s < 0.5, 0.9, 0.1)

    # a 1 x 1 m board 1.5 m in front of the camera (optical frame: x right, y down, z forward)
    board = rectangle("board", [-0.5, -0.5, 1.5], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 9, texture_uv=halves)
    camera = camera_model(Config())
    rig = ToFRig(camera, SensorParams.of(Config().camera), seed=0)
    frame = rig.render(SceneGeometry([board]), np.eye(4), np.random.default_rng(0))
    labels = frame.centre.label.reshape(camera.height, camera.width)
    row = int(camera.cy)
    cols = np.flatnonzero(labels[row] == 9)
    assert cols.size > 100
    amplitude = frame.measurement.amplitude[row, cols]
    left, right = amplitude[: cols.size // 4], amplitude[-cols.size // 4 :]
    assert left.mean() > 5 * right.mean()
    depth = frame.depth[row, cols]
    assert np.nanmedian(np.abs(depth - 1.5)) < 0.05
    empty = labels == 0
    empty.reshape(-1)[rig.edge_pixels(frame.centre)] = False  # edge pixels mix the board in
    assert np.isnan(frame.depth[empty]).all()
