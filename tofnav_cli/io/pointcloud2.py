"""Decoding of any sensor_msgs/PointCloud2 into numpy arrays, without a per-point Python loop.

The point layout is turned into one numpy structured dtype (field offsets, ``itemsize =
point_step``, byte order from ``is_bigendian``), so padding, unaligned steps such as 15 bytes, any
field order and integer fields all come out of a single ``np.frombuffer`` view.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.errors import InputError
from tofnav_cli.io.plausibility import ImplausibleMessage

# sensor_msgs/PointField datatypes -> numpy scalar kinds (byte order added per message)
POINTFIELD_DTYPES: dict[int, str] = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
AMPLITUDE_FIELDS = ("amplitude", "intensity", "confidence")


@dataclass
class DecodedCloud:
    """A cloud as a structured array of shape (height, width), one record per point."""

    height: int
    width: int
    records: npt.NDArray[np.void]

    @property
    def names(self) -> tuple[str, ...]:
        names = self.records.dtype.names
        return tuple(names) if names else ()

    def field(self, name: str) -> npt.NDArray[np.float32]:
        """One field as float32 (height, width); the first element of a field with count > 1."""
        values = self.records[name]
        if values.ndim == 3:
            values = values[..., 0]
        out: npt.NDArray[np.float32] = values.astype(np.float32)
        return out


def cloud_dtype(fields: list[Any], point_step: int, big_endian: bool, where: str) -> np.dtype[np.void]:
    """The structured dtype of one point; InputError when a field is unknown or outside the point."""
    order = ">" if big_endian else "<"
    names: list[str] = []
    formats: list[Any] = []
    offsets: list[int] = []
    for f in fields:
        kind = POINTFIELD_DTYPES.get(int(f.datatype))
        if kind is None:
            raise InputError(f"{where}: field '{f.name}' has PointField datatype {f.datatype}, expected 1..8")
        count = max(1, int(f.count))
        size = int(kind[1]) * count
        if int(f.offset) + size > point_step:
            raise InputError(
                f"{where}: field '{f.name}' (offset {f.offset}, {size} bytes) lies outside point_step {point_step}"
            )
        if not f.name or f.name in names:
            continue  # unnamed or repeated fields cannot be addressed; the first one wins
        names.append(str(f.name))
        formats.append(np.dtype(order + kind) if count == 1 else (np.dtype(order + kind), (count,)))
        offsets.append(int(f.offset))
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})


def decode_pointcloud2(msg: Any, where: str) -> DecodedCloud:
    """Structured (height, width) view of a PointCloud2 message (``where`` names it in errors)."""
    height, width = int(msg.height), int(msg.width)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    if point_step <= 0:
        raise ImplausibleMessage(f"{where}: point_step is {point_step}, expected a positive size", "sizes")
    dtype = cloud_dtype(list(msg.fields), point_step, bool(msg.is_bigendian), where)
    data = np.frombuffer(msg.data, dtype=np.uint8) if not isinstance(msg.data, np.ndarray) else msg.data.view(np.uint8)
    row_bytes = width * point_step
    row_step = max(row_step, row_bytes) if height <= 1 else row_step
    if row_step < row_bytes:
        raise ImplausibleMessage(
            f"{where}: row_step {row_step} is shorter than width x point_step = {row_bytes}", "sizes"
        )
    needed = row_step * (height - 1) + row_bytes if height > 0 else 0
    if data.size < needed or data.size > row_step * height:
        raise ImplausibleMessage(
            f"{where}: {data.size} bytes of data, {height}x{width} points of {point_step} bytes "
            f"in rows of {row_step} need {needed}",
            "sizes",
        )
    if height == 0 or width == 0:
        return DecodedCloud(height, width, np.zeros((height, width), dtype=dtype))
    if row_step == row_bytes:
        records = data[: height * row_bytes].view(dtype).reshape(height, width)
    else:
        rows = np.lib.stride_tricks.as_strided(data, shape=(height, row_bytes), strides=(row_step, 1))
        records = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
    return DecodedCloud(height, width, records)


def amplitude_field(cloud: DecodedCloud) -> str:
    """The field read as amplitude: the first of amplitude / intensity / confidence present ("" for none)."""
    return next((n for n in AMPLITUDE_FIELDS if n in cloud.names), "")


def xyz_and_channels(
    cloud: DecodedCloud, where: str
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
    """Points H x W x 3 (NaN where invalid), amplitude, intensity and validity of a decoded cloud.

    Amplitude is the first of amplitude / intensity / confidence present; intensity is the field
    named intensity. A point is invalid when a coordinate is not finite or all three are exactly 0
    (the "no return" value of many ToF drivers: no surface lies at the sensor's origin).
    """
    missing = [axis for axis in ("x", "y", "z") if axis not in cloud.names]
    if missing:
        have = ", ".join(cloud.names) or "none"
        raise InputError(f"{where}: PointCloud2 has no field {', '.join(missing)} (fields: {have})")
    shape = (cloud.height, cloud.width)
    # one plane at a time: a strided copy per axis is several times faster than copying the
    # interleaved x y z triple, whose inner loop runs over only three elements
    points = np.empty((*shape, 3), dtype=np.float32)
    for i, axis in enumerate(("x", "y", "z")):
        values = cloud.records[axis]
        points[..., i] = values[..., 0] if values.ndim == 3 else values
    # squared norm: NaN fails both tests, inf fails the second, the all-zero point fails the first
    flat = points.reshape(-1, 3)
    with np.errstate(over="ignore"):  # a coordinate beyond 1.8e19 m overflows to inf: invalid
        squares = np.square(flat)
        norm2 = squares[:, 0] + squares[:, 1]
        norm2 += squares[:, 2]
    norm2 = norm2.reshape(shape)
    valid = (norm2 > 0) & (norm2 < np.inf)
    invalid = np.flatnonzero(~valid)  # few pixels: integer indexing beats a full boolean mask write
    if invalid.size:
        flat[invalid] = np.nan
    amp_name = amplitude_field(cloud)
    amplitude = cloud.field(amp_name) if amp_name else np.zeros(shape, np.float32)
    intensity = cloud.field("intensity") if "intensity" in cloud.names else np.zeros(shape, np.float32)
    return points, amplitude, intensity, valid
