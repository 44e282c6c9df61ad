import struct

import numpy as np
import pytest

from tests.io.bagfactory import pointcloud
from tofnav_cli.errors import InputError
from tofnav_cli.io.messages import MessageFactory
from tofnav_cli.io.pointcloud2 import decode_pointcloud2, xyz_and_channels

MSGS = MessageFactory(2)
STRUCT_CODES = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 8: "d"}


def reference(data: bytes, point_step: int, row_step: int, shape: tuple[int, int], fields, big: bool):
    """Point by point with struct: the independent decode the vectorized one must agree with."""
    height, width = shape
    order = ">" if big else "<"
    out = {name: np.zeros((height, width)) for name, *_ in fields}
    for r in range(height):
        for c in range(width):
            base = r * row_step + c * point_step
            for name, offset, datatype, _ in fields:
                (out[name][r, c],) = struct.unpack_from(order + STRUCT_CODES[datatype], data, base + offset)
    return out


def pack(points: list[list[float]], layout: list[tuple[str, int, int, int]], step: int, big: bool = False) -> bytes:
    order = ">" if big else "<"
    buf = bytearray(step * len(points))
    for i, values in enumerate(points):
        for (_, offset, datatype, _), value in zip(layout, values, strict=True):
            struct.pack_into(order + STRUCT_CODES[datatype], buf, i * step + offset, value)
    return bytes(buf)


def test_unaligned_15_byte_points_any_field_order() -> None:
    layout = [
        ("z", 0, 7, 1),
        ("r", 4, 2, 1),
        ("x", 5, 7, 1),
        ("y", 9, 7, 1),
        ("g", 13, 2, 1),
        ("b", 14, 2, 1),
    ]
    rng = np.random.default_rng(1)
    pts = [[*rng.normal(size=1), 7, *rng.normal(size=2), 9, i] for i in range(12)]
    data = pack(pts, layout, 15)
    msg = pointcloud(MSGS, 1, layout, data, 3, 4, 15)
    cloud = decode_pointcloud2(msg, "t")
    ref = reference(data, 15, 60, (3, 4), layout, False)
    points, amp, inten, valid = xyz_and_channels(cloud, "t")
    for i, axis in enumerate("xyz"):
        assert np.array_equal(points[..., i], ref[axis].astype(np.float32))
    assert np.array_equal(cloud.field("b"), ref["b"].astype(np.float32))
    assert valid.all() and not amp.any() and not inten.any()


@pytest.mark.parametrize("big", [False, True])
def test_every_pointfield_datatype_and_byte_order(big: bool) -> None:
    layout = [
        ("x", 0, 8, 1),
        ("y", 8, 5, 1),
        ("z", 12, 3, 1),
        ("i8", 14, 1, 1),
        ("u8", 15, 2, 1),
        ("u16", 16, 4, 1),
        ("u32", 18, 6, 1),
        ("intensity", 22, 7, 1),
    ]
    pts = [[1.5 + i, -70000 - i, -300 + i, -5 - i, 200 + i, 60000 + i, 4_000_000_000 + i, 0.25 * i] for i in range(6)]
    data = pack(pts, layout, 26, big)
    msg = pointcloud(MSGS, 1, layout, data, 2, 3, 26, big_endian=big)
    cloud = decode_pointcloud2(msg, "t")
    ref = reference(data, 26, 78, (2, 3), layout, big)
    for name, *_ in layout:
        assert np.array_equal(cloud.records[name].astype(np.float64), ref[name]), name
    points, amp, inten, _ = xyz_and_channels(cloud, "t")
    assert np.array_equal(points[..., 1], ref["y"].astype(np.float32))
    assert np.array_equal(amp, ref["intensity"].astype(np.float32))  # intensity stands in for amplitude
    assert np.array_equal(inten, amp)


def test_padding_row_step_nan_and_zero_points() -> None:
    layout = [
        ("x", 0, 7, 1),
        ("y", 4, 7, 1),
        ("z", 8, 7, 1),
        ("amplitude", 16, 7, 1),
        ("intensity", 20, 7, 1),
    ]
    step, width, height, row_step = 32, 3, 2, 32 * 3 + 8  # 4 padding bytes after z, 8 after each row
    pts = [
        [1, 2, 3, 10, 20],
        [np.nan, 0, 1, 11, 21],
        [0, 0, 0, 12, 22],
        [4, 5, 6, 13, 23],
        [7, 8, 9, 14, 24],
        [1, np.inf, 1, 15, 25],
    ]
    rows = [pack(pts[r * width : (r + 1) * width], layout, step) + b"\xee" * 8 for r in range(height)]
    data = b"".join(rows)
    msg = pointcloud(MSGS, 1, layout, data, height, width, step, row_step=row_step)
    points, amp, inten, valid = xyz_and_channels(decode_pointcloud2(msg, "t"), "t")
    assert valid.tolist() == [[True, False, False], [True, True, False]]
    assert np.isnan(points[~valid]).all()
    assert points[1, 1].tolist() == [7, 8, 9]
    assert amp.tolist() == [[10, 11, 12], [13, 14, 15]]
    assert inten.tolist() == [[20, 21, 22], [23, 24, 25]]


def test_field_with_count_takes_its_first_element() -> None:
    layout = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("confidence", 12, 4, 2)]
    data = pack([[1, 2, 3, 9]], [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("c", 12, 4, 1)], 16)
    msg = pointcloud(MSGS, 1, layout, data, 1, 1, 16)
    _, amp, _, _ = xyz_and_channels(decode_pointcloud2(msg, "t"), "t")
    assert amp.tolist() == [[9]]


def test_bad_layouts_name_the_topic() -> None:
    msg = pointcloud(MSGS, 1, [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)], b"\0" * 24, 1, 3, 12)
    with pytest.raises(InputError, match="/cam/points: 24 bytes"):
        decode_pointcloud2(msg, "/cam/points")
    msg = pointcloud(MSGS, 1, [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 10, 7, 1)], b"\0" * 12, 1, 1, 12)
    with pytest.raises(InputError, match=r"field 'z'.*outside point_step 12"):
        decode_pointcloud2(msg, "/cam/points")
    msg = pointcloud(MSGS, 1, [("x", 0, 7, 1), ("y", 4, 7, 1)], b"\0" * 8, 1, 1, 8)
    with pytest.raises(InputError, match="no field z"):
        xyz_and_channels(decode_pointcloud2(msg, "/cam/points"), "/cam/points")


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_a_group_of_fields_packs_the_bytes_of_one_field_at_a_time(dtype: type) -> None:
    rng = np.random.default_rng(3)
    xyz = rng.normal(size=(4, 5, 3)).astype(dtype)
    xyz[1, 2] = np.nan
    label = rng.integers(0, 5, size=(4, 5)).astype(np.uint8)
    grouped = MSGS.pointcloud2(7, "cam", {("x", "y", "z"): xyz, "label": label}, 4, 5)
    single = MSGS.pointcloud2(7, "cam", {"x": xyz[..., 0], "y": xyz[..., 1], "z": xyz[..., 2], "label": label}, 4, 5)
    assert grouped.point_step == single.point_step == 13
    assert [(f.name, f.offset, f.datatype) for f in grouped.fields] == [
        (f.name, f.offset, f.datatype) for f in single.fields
    ]
    assert bytes(grouped.data) == bytes(single.data)
    decoded = reference(
        bytes(grouped.data), 13, 13 * 5, (4, 5), [(f.name, f.offset, f.datatype, 1) for f in grouped.fields], False
    )
    np.testing.assert_array_equal(decoded["y"], xyz[..., 1].astype(np.float32))
    np.testing.assert_array_equal(decoded["label"], label)
