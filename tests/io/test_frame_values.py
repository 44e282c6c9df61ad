"""Frame values at the edges of the fast decoding paths: no-return depths, byte order, row padding,
partner images out of step with their depth images, clouds whose squared norm overflows."""

import warnings
from pathlib import Path

import numpy as np
import pytest

from tests.io.bagfactory import CAMERA, image, pointcloud, write_bag
from tofnav_cli.io.messages import MessageFactory
from tofnav_cli.io.reader import open_recording

H, W = CAMERA.height, CAMERA.width
T0 = 1_700_000_000_000_000_000
STEP = 50_000_000
XYZ_FLOAT32 = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)]


def special_depth() -> np.ndarray:
    depth = np.linspace(0.5, 3.0, H * W, dtype=np.float32).reshape(H, W)
    depth.flat[[0, 3, 7, 10, 13]] = [0.0, -1.0, np.nan, np.inf, -np.inf]
    return depth


def raw_image(msgs: MessageFactory, stamp: int, pixels: np.ndarray, *, big_endian: bool, pad: int):
    """A 32FC1 Image in the given byte order with ``pad`` bytes after every row."""
    dtype = np.dtype(">f4" if big_endian else "<f4")
    rows = pixels.astype(dtype).view(np.uint8).reshape(H, W * 4)
    data = np.zeros((H, W * 4 + pad), np.uint8)
    data[:, : W * 4] = rows
    return msgs.store.types["sensor_msgs/msg/Image"](
        header=msgs.header(stamp, "camera"),
        height=H,
        width=W,
        encoding="32FC1",
        is_bigendian=int(big_endian),
        step=W * 4 + pad,
        data=data.reshape(-1),
    )


def camera_info(msgs: MessageFactory) -> tuple:
    return ("/cam/camera_info", "sensor_msgs/msg/CameraInfo", msgs.camera_info(T0, "camera", CAMERA), T0)


def test_depth_without_return_gives_nan_points_and_invalid_pixels(tmp_path: Path) -> None:
    depth = special_depth()

    def build(msgs: MessageFactory) -> list:
        amp = np.full((H, W), 7.0, np.float32)
        return [
            camera_info(msgs),
            ("/cam/depth", "sensor_msgs/msg/Image", image(msgs, T0, depth, "32FC1"), T0),
            ("/cam/amplitude", "sensor_msgs/msg/Image", image(msgs, T0, amp, "32FC1"), T0),
        ]

    with open_recording(write_bag(tmp_path, "mcap", build)) as rec:
        (frame,) = rec.frames()
    expected = CAMERA.zdepth_to_points(depth)  # NaN for 0, negative, NaN and inf
    finite = np.isfinite(depth) & (depth > 0)
    assert np.allclose(frame.points[finite], expected[finite], rtol=1e-6, atol=1e-6)
    assert np.isnan(frame.points.reshape(-1, 3)[[0, 3, 7, 13]]).all()
    assert np.isinf(frame.points[..., 2].flat[10])  # +inf is kept as a value but is not valid
    assert frame.valid.tolist() == finite.tolist()
    for array in (frame.points, frame.amplitude, frame.intensity, frame.valid):
        assert array.flags.c_contiguous and array.flags.writeable  # the frame owns its arrays
    frame.points[0, 1] = 0.0  # and writing to it does not touch the recording
    assert np.array_equal(frame.amplitude, np.full((H, W), 7.0))


@pytest.mark.parametrize(("big_endian", "pad"), [(True, 0), (False, 3), (True, 5)])
def test_depth_byte_order_and_row_padding(tmp_path: Path, big_endian: bool, pad: int) -> None:
    depth = special_depth()

    def build(msgs: MessageFactory) -> list:
        msg = raw_image(msgs, T0, depth, big_endian=big_endian, pad=pad)
        return [camera_info(msgs), ("/cam/depth", "sensor_msgs/msg/Image", msg, T0)]

    with open_recording(write_bag(tmp_path, "ros2-mcap", build)) as rec:
        (frame,) = rec.frames()
    expected = CAMERA.zdepth_to_points(depth)
    finite = np.isfinite(depth) & (depth > 0)
    assert np.allclose(frame.points[finite], expected[finite], rtol=1e-6, atol=1e-6)
    assert frame.valid.tolist() == finite.tolist()


@pytest.mark.parametrize("amplitude_lag", [-3, 3])
def test_partners_several_frames_out_of_step(tmp_path: Path, amplitude_lag: int) -> None:
    """Amplitude images logged three frames after (or before) their depth images still pair by stamp."""
    count = 8

    def build(msgs: MessageFactory) -> list:
        out = [camera_info(msgs)]
        for i in range(count):
            t = T0 + i * STEP
            depth = np.full((H, W), 1.0 + i, np.float32)
            amp = np.full((H, W), 100.0 + i, np.float32)
            out.append(("/cam/depth", "sensor_msgs/msg/Image", image(msgs, t, depth, "32FC1"), t + 1))
            logged = t + amplitude_lag * STEP + 2
            out.append(("/cam/amplitude", "sensor_msgs/msg/Image", image(msgs, t, amp, "32FC1"), logged))
        return sorted(out, key=lambda m: m[3])

    with open_recording(write_bag(tmp_path, "mcap", build)) as rec:
        frames = list(rec.frames())
        assert rec.unpaired_depth == 0
    assert [f.stamp_ns for f in frames] == [T0 + i * STEP for i in range(count)]
    for i, frame in enumerate(frames):
        assert np.array_equal(frame.amplitude, np.full((H, W), 100.0 + i))
        assert np.allclose(frame.points[..., 2], 1.0 + i)


def test_cloud_overflowing_norm_is_invalid_without_warning(tmp_path: Path) -> None:
    xyz = np.ones((H, W, 3), np.float32)
    xyz[0, 0] = [3e19, 0.0, 0.0]  # its square overflows float32
    xyz[0, 1] = [0.0, 0.0, 0.0]  # no return
    xyz[0, 2] = [1.0, np.inf, 1.0]

    def build(msgs: MessageFactory) -> list:
        msg = pointcloud(msgs, T0, XYZ_FLOAT32, xyz.tobytes(), H, W, 12)
        return [("/cam/points", "sensor_msgs/msg/PointCloud2", msg, T0)]

    with open_recording(write_bag(tmp_path, "mcap", build)) as rec, warnings.catch_warnings():
        warnings.simplefilter("error")
        (frame,) = rec.frames()
    assert frame.valid[0, :3].tolist() == [False, False, False]
    assert frame.valid.sum() == H * W - 3
    assert np.isnan(frame.points[0, :3]).all()
    assert np.array_equal(frame.points[1:], xyz[1:])


@pytest.mark.parametrize("start_ns", [None, T0 + STEP])
def test_first_camera_info_gives_the_camera_wherever_it_lies(tmp_path: Path, start_ns: int | None) -> None:
    """The first CameraInfo counts, also when depth images come before it or a later one differs."""
    other = type(CAMERA)(W, H, 9.0, 9.5, 2.0, 1.5)

    def build(msgs: MessageFactory) -> list:
        out = []
        for i in range(4):
            t = T0 + i * STEP
            if i in (2, 3):
                info = msgs.camera_info(t, "camera", CAMERA if i == 2 else other)
                out.append(("/cam/camera_info", "sensor_msgs/msg/CameraInfo", info, t))
            depth = np.full((H, W), 1.0 + i, np.float32)
            out.append(("/cam/depth", "sensor_msgs/msg/Image", image(msgs, t, depth, "32FC1"), t + 1))
        return out

    with open_recording(write_bag(tmp_path, "mcap", build)) as rec:
        frames = list(rec.frames(start_ns=start_ns))
        assert rec.camera == CAMERA
    assert len(frames) == (4 if start_ns is None else 3)
    for frame in frames:
        assert frame.camera == CAMERA
        expected = CAMERA.zdepth_to_points(np.full((H, W), frame.points[0, 0, 2], np.float32))
        assert np.allclose(frame.points, expected, rtol=1e-6, atol=1e-6)
