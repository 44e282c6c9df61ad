import numpy as np
import pytest

from tofnav_cli.config import FramesConfig
from tofnav_cli.core.frames import StampedTransform
from tofnav_cli.core.transforms import (
    TransformBuffer,
    apply,
    invert,
    matrix_from_rpy,
    quaternion_from_yaw,
    rpy_from_matrix,
)
from tofnav_cli.errors import InputError


def thesis_buffer() -> TransformBuffer:
    tf = TransformBuffer()
    for edge in FramesConfig().tf_chain:
        tf.add_static_matrix(edge.parent, edge.child, matrix_from_rpy(edge.translation, edge.rpy))
    return tf


def test_thesis_camera_height_and_pitch() -> None:
    m = thesis_buffer().lookup("base_footprint", "camera")
    # about 0.32 m above the ground, optical axis pitched about 30 degrees down, looking forward (-x of laser yaw)
    assert m[2, 3] == pytest.approx(0.3167, abs=1e-3)
    optical_axis = m[:3, 2]
    pitch_down = np.degrees(np.arcsin(-optical_axis[2]))
    assert 25 < pitch_down < 35


def test_lookup_inverse_and_chain() -> None:
    tf = thesis_buffer()
    a = tf.lookup("camera", "base_footprint")
    b = tf.lookup("base_footprint", "camera")
    assert np.allclose(a @ b, np.eye(4), atol=1e-12)
    assert np.allclose(invert(b), a)


def test_interpolates_in_time() -> None:
    tf = TransformBuffer()
    tf.add(StampedTransform(0, "odom", "base", np.array([0.0, 0, 0]), quaternion_from_yaw(0.0)))
    tf.add(StampedTransform(1_000_000_000, "odom", "base", np.array([2.0, 0, 0]), quaternion_from_yaw(1.0)))
    m = tf.lookup("odom", "base", 500_000_000)
    assert m[0, 3] == pytest.approx(1.0)
    assert rpy_from_matrix(m)[2] == pytest.approx(0.5)
    assert apply(m, np.zeros(3))[0] == pytest.approx(1.0)


def test_missing_transform_names_frames() -> None:
    tf = thesis_buffer()
    with pytest.raises(InputError, match=r"'lidar'.*'base_footprint'"):
        tf.lookup("base_footprint", "lidar")


def test_outside_recorded_time() -> None:
    tf = TransformBuffer()
    tf.add(StampedTransform(0, "odom", "base", np.zeros(3), quaternion_from_yaw(0.0)))
    tf.add(StampedTransform(1_000_000_000, "odom", "base", np.zeros(3), quaternion_from_yaw(0.0)))
    with pytest.raises(InputError, match="odom -> base"):
        tf.lookup("odom", "base", 5_000_000_000)
