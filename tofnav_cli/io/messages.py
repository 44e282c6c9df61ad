"""Standard ROS messages built from tofnav's typed objects, for ROS 1 or ROS 2 type stores.

Only standard message types: sensor_msgs, nav_msgs, geometry_msgs, visualization_msgs, tf2_msgs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import LaserScan, Odometry, StampedTransform

_STORES: dict[int, Typestore] = {}

UINT8, FLOAT32 = 2, 7  # sensor_msgs/PointField datatypes
# a PointCloud2's fields by name (str); a tuple of names takes the last axis of its array, one name per
# element. The keys are Any as Mapping is invariant in them: a dict of str keys is accepted as well.
CloudFields = Mapping[Any, npt.NDArray[Any]]


def typestore(ros_version: int = 2) -> Typestore:
    """The type store of ROS 2 Humble (ros_version 2) or ROS 1 Noetic (ros_version 1)."""
    if ros_version not in _STORES:
        store = get_typestore(Stores.ROS2_HUMBLE if ros_version == 2 else Stores.ROS1_NOETIC)
        if "tf2_msgs/msg/TFMessage" not in store.types:
            store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
        _STORES[ros_version] = store
    return _STORES[ros_version]


class MessageFactory:
    """Builds message objects of one type store (ROS 1 headers carry a seq, ROS 2 ones do not)."""

    def __init__(self, ros_version: int = 2) -> None:
        self.ros_version = ros_version
        self.store = typestore(ros_version)
        self.types: Any = self.store.types

    def _t(self, name: str) -> Any:
        return self.store.types[name]

    def time(self, stamp_ns: int) -> Any:
        return self._t("builtin_interfaces/msg/Time")(
            sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
        )

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        header_t = self._t("std_msgs/msg/Header")
        if self.ros_version == 1:
            return header_t(seq=0, stamp=self.time(stamp_ns), frame_id=frame_id)
        return header_t(stamp=self.time(stamp_ns), frame_id=frame_id)

    def pointcloud2(
        self,
        stamp_ns: int,
        frame_id: str,
        fields: CloudFields,
        height: int,
        width: int,
        dense: bool = False,
    ) -> Any:
        """Fields packed in the given order, one point per pixel (organized when height > 1): uint8 arrays
        as UINT8, everything else as FLOAT32. A tuple of names takes the last axis of its array, one name
        per element (``{("x", "y", "z"): points}`` for a (..., 3) array)."""
        count = height * width
        kinds: list[tuple[str, str]] = []
        for key, array in fields.items():
            kind = "u1" if np.asarray(array).dtype == np.uint8 else "<f4"
            kinds += [(n, kind) for n in (key if isinstance(key, tuple) else (key,))]
        packed = np.empty(count, dtype=np.dtype(kinds))
        for key, array in fields.items():
            if isinstance(key, tuple):
                _pack_group(packed, key, np.asarray(array).reshape(count, len(key)))
            else:
                packed[key] = np.asarray(array).reshape(-1)
        point_field = self._t("sensor_msgs/msg/PointField")
        offsets = {n: int(packed.dtype.fields[n][1]) for n, _ in kinds} if packed.dtype.fields else {}
        step = packed.dtype.itemsize
        return self._t("sensor_msgs/msg/PointCloud2")(
            header=self.header(stamp_ns, frame_id),
            height=height,
            width=width,
            fields=[
                point_field(
                    name=n,
                    offset=offsets[n],
                    datatype=UINT8 if kind == "u1" else FLOAT32,
                    count=1,
                )
                for n, kind in kinds
            ],
            is_bigendian=False,
            point_step=step,
            row_step=step * width,
            data=packed.view(np.uint8),
            is_dense=dense,
        )

    def image(self, stamp_ns: int, frame_id: str, array: npt.NDArray[Any], encoding: str) -> Any:
        arr = np.ascontiguousarray(array)
        if arr.dtype.byteorder == ">":
            arr = arr.astype(arr.dtype.newbyteorder("<"))
        height, width = arr.shape[:2]
        return self._t("sensor_msgs/msg/Image")(
            header=self.header(stamp_ns, frame_id),
            height=height,
            width=width,
            encoding=encoding,
            is_bigendian=0,
            step=arr.strides[0],
            data=arr.reshape(-1).view(np.uint8),
        )

    def camera_info(self, stamp_ns: int, frame_id: str, camera: CameraModel) -> Any:
        k = camera.k
        p = np.zeros((3, 4))
        p[:3, :3] = k
        roi = self._t("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        kwargs: dict[str, Any] = {
            "header": self.header(stamp_ns, frame_id),
            "height": camera.height,
            "width": camera.width,
            "distortion_model": camera.distortion_model,
            "binning_x": 0,
            "binning_y": 0,
            "roi": roi,
        }
        if self.ros_version == 1:
            kwargs.update(D=camera.d.copy(), K=k.reshape(-1), R=np.eye(3).reshape(-1), P=p.reshape(-1))
        else:
            kwargs.update(d=camera.d.copy(), k=k.reshape(-1), r=np.eye(3).reshape(-1), p=p.reshape(-1))
        return self._t("sensor_msgs/msg/CameraInfo")(**kwargs)

    def laser_scan(self, scan: LaserScan) -> Any:
        return self._t("sensor_msgs/msg/LaserScan")(
            header=self.header(scan.stamp_ns, scan.frame_id),
            angle_min=float(scan.angle_min),
            angle_max=float(scan.angle_min + scan.angle_increment * (scan.ranges.size - 1)),
            angle_increment=float(scan.angle_increment),
            time_increment=0.0,
            scan_time=0.0,
            range_min=float(scan.range_min),
            range_max=float(scan.range_max),
            ranges=np.asarray(scan.ranges, dtype=np.float32),
            intensities=np.asarray(scan.intensities, dtype=np.float32),
        )

    def pose(self, position: npt.ArrayLike, orientation: npt.ArrayLike) -> Any:
        p = np.asarray(position, dtype=np.float64)
        q = np.asarray(orientation, dtype=np.float64)
        return self._t("geometry_msgs/msg/Pose")(
            position=self._t("geometry_msgs/msg/Point")(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=self._t("geometry_msgs/msg/Quaternion")(
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
            ),
        )

    def vector3(self, v: npt.ArrayLike) -> Any:
        a = np.asarray(v, dtype=np.float64)
        return self._t("geometry_msgs/msg/Vector3")(x=float(a[0]), y=float(a[1]), z=float(a[2]))

    def odometry(self, odom: Odometry) -> Any:
        cov = np.zeros(36)
        return self._t("nav_msgs/msg/Odometry")(
            header=self.header(odom.stamp_ns, odom.frame_id),
            child_frame_id=odom.child_frame_id,
            pose=self._t("geometry_msgs/msg/PoseWithCovariance")(
                pose=self.pose(odom.position, odom.orientation), covariance=cov
            ),
            twist=self._t("geometry_msgs/msg/TwistWithCovariance")(
                twist=self._t("geometry_msgs/msg/Twist")(
                    linear=self.vector3(odom.linear), angular=self.vector3(odom.angular)
                ),
                covariance=cov.copy(),
            ),
        )

    def tf_message(self, transforms: Sequence[StampedTransform]) -> Any:
        stamped = []
        for tf in transforms:
            t, q = tf.translation, tf.rotation
            stamped.append(
                self._t("geometry_msgs/msg/TransformStamped")(
                    header=self.header(tf.stamp_ns, tf.parent),
                    child_frame_id=tf.child,
                    transform=self._t("geometry_msgs/msg/Transform")(
                        translation=self.vector3(t),
                        rotation=self._t("geometry_msgs/msg/Quaternion")(
                            x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
                        ),
                    ),
                )
            )
        return self._t("tf2_msgs/msg/TFMessage")(transforms=stamped)

    def occupancy_grid(
        self,
        stamp_ns: int,
        frame_id: str,
        data: npt.NDArray[np.int8],
        resolution: float,
        origin_xy: tuple[float, float],
    ) -> Any:
        """``data`` is rows = y, cols = x, values 0..100 or -1 (row-major from the origin, as ROS)."""
        height, width = data.shape
        meta = self._t("nav_msgs/msg/MapMetaData")(
            map_load_time=self.time(stamp_ns),
            resolution=float(resolution),
            width=width,
            height=height,
            origin=self.pose([origin_xy[0], origin_xy[1], 0.0], [0.0, 0.0, 0.0, 1.0]),
        )
        return self._t("nav_msgs/msg/OccupancyGrid")(
            header=self.header(stamp_ns, frame_id), info=meta, data=np.asarray(data, dtype=np.int8).reshape(-1)
        )

    def path(self, stamp_ns: int, frame_id: str, xy_yaw: npt.NDArray[np.float64]) -> Any:
        poses = []
        for x, y, yaw in np.asarray(xy_yaw, dtype=np.float64):
            poses.append(
                self._t("geometry_msgs/msg/PoseStamped")(
                    header=self.header(stamp_ns, frame_id),
                    pose=self.pose([x, y, 0.0], [0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]),
                )
            )
        return self._t("nav_msgs/msg/Path")(header=self.header(stamp_ns, frame_id), poses=poses)

    def twist_stamped(self, stamp_ns: int, frame_id: str, v: float, w: float) -> Any:
        return self._t("geometry_msgs/msg/TwistStamped")(
            header=self.header(stamp_ns, frame_id),
            twist=self._t("geometry_msgs/msg/Twist")(linear=self.vector3([v, 0, 0]), angular=self.vector3([0, 0, w])),
        )

    def color(self, r: float, g: float, b: float, a: float = 1.0) -> Any:
        return self._t("std_msgs/msg/ColorRGBA")(r=r, g=g, b=b, a=a)

    def cube_marker(
        self,
        stamp_ns: int,
        frame_id: str,
        ns: str,
        marker_id: int,
        centre: npt.ArrayLike,
        size: npt.ArrayLike,
        rgba: tuple[float, float, float, float],
        action: int = 0,
    ) -> Any:
        duration = self._t("builtin_interfaces/msg/Duration")(sec=0, nanosec=0)
        kwargs: dict[str, Any] = {
            "header": self.header(stamp_ns, frame_id),
            "ns": ns,
            "id": marker_id,
            "type": 1,
            "action": action,
            "pose": self.pose(centre, [0.0, 0.0, 0.0, 1.0]),
            "scale": self.vector3(size),
            "color": self.color(*rgba),
            "lifetime": duration,
            "frame_locked": False,
            "points": [],
            "colors": [],
            "text": "",
            "mesh_resource": "",
            "mesh_use_embedded_materials": False,
        }
        marker_t = self._t("visualization_msgs/msg/Marker")
        if "texture" in marker_t.__dataclass_fields__:
            kwargs["texture_resource"] = ""
            kwargs["texture"] = self._t("sensor_msgs/msg/CompressedImage")(
                header=self.header(stamp_ns, frame_id), format="", data=np.zeros(0, np.uint8)
            )
            kwargs["uv_coordinates"] = []
            kwargs["mesh_file"] = self._t("visualization_msgs/msg/MeshFile")(filename="", data=np.zeros(0, np.uint8))
        return marker_t(**kwargs)

    def marker_array(self, markers: list[Any]) -> Any:
        return self._t("visualization_msgs/msg/MarkerArray")(markers=markers)


def _pack_group(packed: npt.NDArray[np.void], names: tuple[str, ...], values: npt.NDArray[Any]) -> None:
    """Fill the consecutive fields ``names`` of every record from the columns of ``values`` (N x k).

    float32 columns in the records' byte order go in as one block of 4 k bytes per record: a field at a
    time, numpy copies 4 bytes per step into records of another size, three times slower for x y z.
    """
    first = packed.dtype.fields[names[0]][1] if packed.dtype.fields else 0
    block = np.dtype((np.void, 4 * len(names)))
    if values.dtype == np.dtype("<f4") and packed.dtype.fields is not None:
        target = np.ndarray(packed.shape, block, packed, int(first), (packed.dtype.itemsize,))
        target[...] = np.ascontiguousarray(values).view(block).reshape(packed.shape)
        return
    for i, name in enumerate(names):
        packed[name] = values[:, i]
