"""sensor_msgs/Image and CameraInfo: decoding, depth units, and projection of depth through the camera.

Depth follows REP 118: 32FC1 in metres, 16UC1 in millimetres, z-depth along the optical axis; 0 (and
NaN for float images) means no return. Amplitude and intensity images may use any numeric encoding.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.errors import InputError
from tofnav_cli.io.damage import check_frame_size
from tofnav_cli.io.plausibility import ImplausibleMessage

# encoding -> (numpy kind, channels)
IMAGE_ENCODINGS: dict[str, tuple[str, int]] = {
    "mono8": ("u1", 1),
    "mono16": ("u2", 1),
    "8UC1": ("u1", 1),
    "8SC1": ("i1", 1),
    "16UC1": ("u2", 1),
    "16SC1": ("i2", 1),
    "32SC1": ("i4", 1),
    "32FC1": ("f4", 1),
    "64FC1": ("f8", 1),
}
DEPTH_ENCODINGS = ("32FC1", "16UC1")
PLUMB_BOB_MODELS = ("plumb_bob", "rational_polynomial", "")


def image_array(msg: Any, where: str) -> npt.NDArray[Any]:
    """The pixels of a single-channel Image as an H x W array of its own dtype (a view when possible)."""
    encoding = str(msg.encoding)
    if encoding not in IMAGE_ENCODINGS:
        known = ", ".join(IMAGE_ENCODINGS)
        raise InputError(f"{where}: image encoding '{encoding}' is not a single-channel numeric one ({known})")
    kind, _ = IMAGE_ENCODINGS[encoding]
    dtype = np.dtype((">" if msg.is_bigendian else "<") + kind)
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    check_frame_size(width, height, where)
    row_bytes = width * dtype.itemsize
    data = msg.data.view(np.uint8) if isinstance(msg.data, np.ndarray) else np.frombuffer(msg.data, np.uint8)
    if step < row_bytes or data.size < step * max(height - 1, 0) + row_bytes or data.size > step * height:
        raise ImplausibleMessage(
            f"{where}: {data.size} bytes for a {width}x{height} {encoding} image with step {step}", "sizes"
        )
    if step == row_bytes:
        return data[: height * row_bytes].view(dtype).reshape(height, width)
    rows = np.lib.stride_tricks.as_strided(data, shape=(height, row_bytes), strides=(step, 1))
    return np.ascontiguousarray(rows).view(dtype).reshape(height, width)


def depth_metres(msg: Any, where: str) -> npt.NDArray[np.float32]:
    """A depth Image in metres as float32: a read-only view of the message for native 32FC1.

    No-return pixels (0, negative or NaN) keep their value here; :meth:`RayCache.points` turns them
    into NaN points and invalid pixels, so the image itself is never copied to be masked.
    """
    encoding = str(msg.encoding)
    if encoding not in DEPTH_ENCODINGS:
        raise InputError(f"{where}: depth image encoding '{encoding}', expected 32FC1 (m) or 16UC1 (mm)")
    raw = image_array(msg, where)
    if encoding == "16UC1":
        millimetres: npt.NDArray[np.float32] = np.multiply(raw, np.float32(0.001), dtype=np.float32)
        return millimetres
    metres: npt.NDArray[np.float32] = raw.astype(np.float32, copy=False)
    return metres


def channel_image(msg: Any, where: str) -> npt.NDArray[np.float32]:
    """An amplitude or intensity Image as float32 camera units."""
    return image_array(msg, where).astype(np.float32)


def _field(msg: Any, *names: str) -> Any:
    for name in names:
        if hasattr(msg, name):
            return getattr(msg, name)
    raise InputError(f"CameraInfo message has none of the fields {', '.join(names)}")


def camera_from_info(msg: Any, where: str) -> CameraModel:
    """A CameraModel from a CameraInfo message (ROS 1 K/D or ROS 2 k/d fields)."""
    k = np.asarray(_field(msg, "k", "K"), dtype=np.float64).reshape(-1)
    d = [float(v) for v in np.asarray(_field(msg, "d", "D"), dtype=np.float64).reshape(-1)]
    model = str(msg.distortion_model)
    if model not in PLUMB_BOB_MODELS:
        raise InputError(f"{where}: distortion model '{model}', expected plumb_bob")
    if len(d) > 5 and any(abs(v) > 0 for v in d[5:]):
        raise InputError(f"{where}: {model} with {len(d)} non-zero coefficients, only k1 k2 p1 p2 k3 are supported")
    if k.size != 9 or k[0] <= 0 or k[4] <= 0:
        raise InputError(f"{where}: camera matrix K is not a calibrated 3x3 matrix ({k.tolist()})")
    width, height = int(msg.width), int(msg.height)
    if width <= 0 or height <= 0:
        raise InputError(f"{where}: image size {width}x{height} in CameraInfo")
    check_frame_size(width, height, f"{where} CameraInfo")
    coeffs = (d + [0.0] * 5)[:5]
    return CameraModel(width, height, float(k[0]), float(k[4]), float(k[2]), float(k[5]), tuple(coeffs), "plumb_bob")


class RayCache:
    """Per-camera z-normalised rays (x/z, y/z; z is 1), computed once: pixel_rays is slow per frame.

    The x/z and y/z planes are kept as separate contiguous images so that a frame costs two
    plane multiplications and one copy instead of a broadcast over a trailing axis of three.
    """

    def __init__(self) -> None:
        self._planes: dict[CameraModel, tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]] = {}

    def planes(self, camera: CameraModel) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """The x/z and y/z images of the camera's pixel rays (float32, H x W)."""
        planes = self._planes.get(camera)
        if planes is None:
            unit = camera.pixel_rays()
            rays = (unit / unit[..., 2:3]).astype(np.float32)
            planes = (np.ascontiguousarray(rays[..., 0]), np.ascontiguousarray(rays[..., 1]))
            self._planes[camera] = planes
        return planes

    def points(
        self, camera: CameraModel, depth: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
        """z-depth (metres) -> H x W x 3 points in the optical frame and the validity mask.

        A pixel without a return (depth 0, negative or NaN) gets a NaN point; a pixel is valid when
        its depth is positive and finite.
        """
        x_over_z, y_over_z = self.planes(camera)
        out = np.empty((*depth.shape, 3), dtype=np.float32)
        np.multiply(x_over_z, depth, out=out[..., 0])
        np.multiply(y_over_z, depth, out=out[..., 1])
        out[..., 2] = depth
        valid = depth > 0
        no_return = np.flatnonzero(~valid)  # also the NaN pixels, whose points are NaN already
        if no_return.size:
            out.reshape(-1, 3)[no_return] = np.nan
        valid &= depth < np.inf
        return out, valid


def check_size(image: npt.NDArray[Any], camera: CameraModel, topic: str, info_topic: str) -> None:
    if image.shape != (camera.height, camera.width):
        raise InputError(
            f"{topic}: image is {image.shape[1]}x{image.shape[0]}, CameraInfo on {info_topic} says "
            f"{camera.width}x{camera.height}"
        )
