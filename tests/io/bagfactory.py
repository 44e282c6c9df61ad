"""Recordings for the tests, written with rosbags' own writers (not tofnav's writer)."""

from __future__ import annotations

import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.io.messages import MessageFactory

KINDS = ("ros1-none", "ros1-bz2", "ros1-lz4", "ros2-sqlite3", "ros2-mcap", "db3", "mcap")
CAMERA = CameraModel(6, 4, 5.0, 5.5, 2.4, 1.6, (-0.3, 0.1, 0.001, -0.002, 0.0))

Message = tuple[str, str, Any, int]  # topic, msgtype, message, log time ns
Build = Callable[[MessageFactory], Sequence[Message]]


def ros_version(kind: str) -> int:
    return 1 if kind.startswith("ros1") else 2


def write_bag(directory: Path, kind: str, build: Build) -> Path:
    """Write the messages ``build(factory)`` returns into a recording of ``kind``; return its path."""
    msgs = MessageFactory(ros_version(kind))
    store = msgs.store
    messages = build(msgs)
    if kind.startswith("ros1"):
        from rosbags.rosbag1 import Writer as Writer1

        path = directory / f"{kind}.bag"
        writer1 = Writer1(path)
        if kind != "ros1-none":
            fmt = Writer1.CompressionFormat.BZ2 if kind == "ros1-bz2" else Writer1.CompressionFormat.LZ4
            writer1.set_compression(fmt)
        with writer1:
            conns: dict[str, Any] = {}
            for topic, msgtype, msg, stamp in messages:
                if topic not in conns:
                    conns[topic] = writer1.add_connection(topic, msgtype, typestore=store)
                writer1.write(conns[topic], stamp, store.serialize_ros1(msg, msgtype))
        return path
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    plugin = StoragePlugin.SQLITE3 if kind in ("ros2-sqlite3", "db3") else StoragePlugin.MCAP
    bag = directory / f"{kind}-bag"
    with Writer2(bag, version=9, storage_plugin=plugin) as writer2:
        conns = {}
        for topic, msgtype, msg, stamp in messages:
            if topic not in conns:
                conns[topic] = writer2.add_connection(topic, msgtype, typestore=store)
            writer2.write(conns[topic], stamp, store.serialize_cdr(msg, msgtype))
    if kind in ("db3", "mcap"):
        storage = next(bag.glob(f"*.{kind}"))
        bare = directory / f"bare.{kind}"
        shutil.copyfile(storage, bare)
        shutil.rmtree(bag)
        return bare
    return bag


def pointcloud(
    msgs: MessageFactory,
    stamp_ns: int,
    fields: list[tuple[str, int, int, int]],
    data: bytes,
    height: int,
    width: int,
    point_step: int,
    *,
    row_step: int | None = None,
    big_endian: bool = False,
    frame_id: str = "camera",
) -> Any:
    """A PointCloud2 of any layout: ``fields`` are (name, offset, datatype, count)."""
    types = msgs.store.types
    point_field = types["sensor_msgs/msg/PointField"]
    return types["sensor_msgs/msg/PointCloud2"](
        header=msgs.header(stamp_ns, frame_id),
        height=height,
        width=width,
        fields=[point_field(name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields],
        is_bigendian=big_endian,
        point_step=point_step,
        row_step=row_step if row_step is not None else point_step * width,
        data=np.frombuffer(data, dtype=np.uint8).copy(),
        is_dense=False,
    )


def image(msgs: MessageFactory, stamp_ns: int, array: np.ndarray, encoding: str, frame_id: str = "camera") -> Any:
    return msgs.image(stamp_ns, frame_id, array, encoding)
