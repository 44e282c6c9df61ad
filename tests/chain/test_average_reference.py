"""The compiled temporal average against its numpy formulation (chain/average_reference.py), frame by frame
through the ring of buffered frames, on small synthetic recordings: driven through a turn, and static.

The outputs must be equal bit for bit: both do the same float32 and float64 operations in the same order."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from tofnav_cli.chain.average import TemporalAverage
from tofnav_cli.chain.average_reference import Averaged, AverageParameters, ReferenceAverage
from tofnav_cli.chain.filters import amplitude_filter
from tofnav_cli.config import Config
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.synth.generate import Synthesizer
from tofnav_cli.synth.motion import pose_matrix
from tofnav_cli.synth.scenes import load_scene

# a turn to the left past a box and a hole towards a wall: the camera moves 6 cm and turns up to 4 deg a frame
TURN = """
name = "turn"
rate_hz = 10.0
[ground]
extent = [-5.0, 10.0, -5.0, 5.0]
[robot]
speed = 0.6
waypoints = [[0.0, 0.0], [0.3, 0.0], [0.9, 0.4], [1.5, 0.5]]
[[wall]]
start = [2.6, -2.0]
end = [2.6, 2.0]
[[box]]
centre = [1.6, -0.3]
size = [0.3, 0.3, 0.4]
[[hole]]
centre = [1.3, 0.5]
size = [0.4, 0.4]
depth = 0.4
"""


@dataclass(frozen=True)
class Recorded:
    camera: CameraModel
    points: list[npt.NDArray[np.float32]]
    valid: list[npt.NDArray[np.bool_]]
    amplitude: list[npt.NDArray[np.float32]]
    poses: list[npt.NDArray[np.float64]]  # odom -> camera from the drifting odometry


def _record(scene_file: str | Path, frames: int) -> Recorded:
    """The thesis camera at a quarter of its resolution through the synthetic sensor; the amplitude filter
    and dropped 3 x 3 patches leave gaps in the returns."""
    rng = np.random.default_rng(7)
    config = Config()
    config.camera.width = config.camera.height = 51
    i = config.intrinsics
    scale = 51 / 204
    i.fx, i.fy, i.cx, i.cy = i.fx * scale, i.fy * scale, (i.cx + 0.5) * scale - 0.5, (i.cy + 0.5) * scale - 0.5
    scene = load_scene(scene_file, config)
    synth = Synthesizer(scene, config, frames, scene.rate_hz, 0, subpixels=1)
    out = Recorded(synth.camera, [], [], [], [])
    for frame in synth.frames_iter():
        m = frame.measurement
        out.points.append(synth.camera.radial_to_points(m.distance))
        valid = amplitude_filter(np.isfinite(m.distance), m.amplitude, config.amplitude_filter.threshold)
        for r, c in rng.integers(0, 49, (8, 2)):
            valid[r : r + 3, c : c + 3] = False
        out.valid.append(valid)
        out.amplitude.append(m.amplitude.astype(np.float32))
        out.poses.append(pose_matrix(frame.odom_pose) @ synth.base_from_camera)
    return out


@pytest.fixture(scope="module")
def turn(tmp_path_factory: pytest.TempPathFactory) -> Recorded:
    path = tmp_path_factory.mktemp("scene") / "turn.toml"
    path.write_text(TURN, encoding="utf-8")
    return _record(path, 12)


def _backwards(recorded: Recorded) -> Recorded:
    return Recorded(
        recorded.camera,
        *(values[::-1] for values in (recorded.points, recorded.valid, recorded.amplitude, recorded.poses)),
    )


def _compare(
    recorded: Recorded, buffer_frames: int, params: AverageParameters, amplitude: type | None
) -> list[Averaged]:
    """Both filters over the recording; asserts equal outputs frame by frame and returns the reference's."""
    compiled = TemporalAverage(
        buffer_frames,
        params.max_disagreement_m,
        params.min_frames,
        noise_scale=params.noise_scale,
        noise_floor_m=params.noise_floor_m,
        noise_sigmas=params.noise_sigmas,
        systematic_m=params.systematic_m,
    )
    reference = ReferenceAverage(buffer_frames, params)
    results = []
    for k, (points, valid, amp, pose) in enumerate(
        zip(recorded.points, recorded.valid, recorded.amplitude, recorded.poses, strict=True)
    ):
        a = None if amplitude is None else amp.astype(amplitude)
        out, keep = compiled.apply(points, valid, pose, recorded.camera, a)
        expected = reference.apply(points, valid, pose, recorded.camera, a)
        assert np.array_equal(keep, expected.keep), k
        assert np.array_equal(out, expected.points, equal_nan=True), k
        results.append(expected)
    return results


THESIS = Config().average_filter
DEFAULTS = AverageParameters(
    THESIS.max_disagreement_m,
    THESIS.min_frames,
    THESIS.noise_scale,
    THESIS.noise_floor_m,
    THESIS.noise_sigmas,
    THESIS.systematic_m,
)


@pytest.mark.parametrize(
    ("buffer_frames", "params", "amplitude", "backwards"),
    [
        (THESIS.buffer_frames, DEFAULTS, np.float32, False),
        (4, AverageParameters(0.03, 2, 12.5, 0.008, 2.0, 0.02), np.float64, False),  # the ring wraps
        (3, AverageParameters(0.05, 3, 0.0, 0.01, 3.0, 0.06), np.float32, False),  # fixed noise
        (4, AverageParameters(0.05, 3), None, False),  # no amplitude: the fixed tolerance only
        (THESIS.buffer_frames, DEFAULTS, np.float32, True),  # the points move away from the camera
    ],
)
def test_after_motion_the_compiled_filter_is_the_reference(
    turn: Recorded, buffer_frames: int, params: AverageParameters, amplitude: type | None, backwards: bool
) -> None:
    turn = _backwards(turn) if backwards else turn
    moves = [np.linalg.solve(a, b) for a, b in zip(turn.poses, turn.poses[1:], strict=False)]
    assert all(np.linalg.norm(m[:3, 3]) > 0.03 for m in moves)
    assert any(np.degrees(np.arccos((np.trace(m[:3, :3]) - 1) / 2)) > 2.0 for m in moves)
    results = _compare(turn, buffer_frames, params, amplitude)
    last = results[-1]
    valid = turn.valid[-1]
    buffered = buffer_frames - 1
    assert 0.5 < last.keep.sum() / valid.sum() < 1.0  # most pixels kept, some dropped
    assert (last.support[last.keep] > 1).mean() > 0.5  # averaged with the buffered frames
    # points that entered the view lately
    assert any(
        (r.in_view[v] < min(k, buffered)).any() for k, (r, v) in enumerate(zip(results, turn.valid, strict=True))
    )
    assert not np.array_equal(last.points[last.keep], turn.points[-1][last.keep])


def test_for_a_static_camera_the_compiled_filter_is_the_reference() -> None:
    recorded = _record("wall", 6)
    assert all(np.array_equal(p, recorded.poses[0]) for p in recorded.poses)
    results = _compare(recorded, 4, DEFAULTS, np.float32)
    last = results[-1]
    assert np.all(last.support[last.keep] == 4)  # the thesis filter: confirmed by every buffered frame
    assert 0.5 < last.keep.sum() / recorded.valid[-1].sum() < 1.0
