"""tofnav's typed objects into a RecordingWriter: the normalized topics every output shares.

``/tof/points`` is an organized PointCloud2 with float32 fields x y z amplitude intensity (NaN points
where invalid), ``/tof/camera_info`` the camera model, ``/tf_static`` and ``/tf`` the transforms.
"""

from __future__ import annotations

from collections.abc import Sequence

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import LaserScan, Odometry, StampedTransform, ToFFrame
from tofnav_cli.core.transforms import TransformBuffer, quaternion_from_matrix
from tofnav_cli.io.messages import CloudFields
from tofnav_cli.io.writer import RecordingWriter

POINTS_TOPIC = "/tof/points"
CAMERA_INFO_TOPIC = "/tof/camera_info"
LASER_TOPIC = "/scan"
ODOM_TOPIC = "/odom"
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"


def write_frame(writer: RecordingWriter, frame: ToFFrame, topic: str = POINTS_TOPIC, log_ns: int | None = None) -> None:
    """One frame as an organized PointCloud2 (x y z amplitude intensity, float32)."""
    pts = frame.points
    fields: CloudFields = {
        ("x", "y", "z"): pts,
        "amplitude": frame.amplitude,
        "intensity": frame.intensity,
    }
    msg = writer.msgs.pointcloud2(frame.stamp_ns, frame.frame_id, fields, frame.height, frame.width, dense=False)
    writer.write(topic, "sensor_msgs/msg/PointCloud2", msg, frame.stamp_ns if log_ns is None else log_ns)


def write_camera_info(
    writer: RecordingWriter,
    camera: CameraModel,
    stamp_ns: int,
    frame_id: str,
    *,
    topic: str = CAMERA_INFO_TOPIC,
    log_ns: int | None = None,
) -> None:
    """The camera model as sensor_msgs/CameraInfo (plumb_bob)."""
    msg = writer.msgs.camera_info(stamp_ns, frame_id, camera)
    writer.write(topic, "sensor_msgs/msg/CameraInfo", msg, stamp_ns if log_ns is None else log_ns)


def write_scan(writer: RecordingWriter, scan: LaserScan, topic: str = LASER_TOPIC, log_ns: int | None = None) -> None:
    """A laser scan as sensor_msgs/LaserScan (logged at its stamp unless ``log_ns`` is given)."""
    when = scan.stamp_ns if log_ns is None else log_ns
    writer.write(topic, "sensor_msgs/msg/LaserScan", writer.msgs.laser_scan(scan), when)


def write_odometry(writer: RecordingWriter, odom: Odometry, topic: str = ODOM_TOPIC, log_ns: int | None = None) -> None:
    """Odometry as nav_msgs/Odometry (logged at its stamp unless ``log_ns`` is given)."""
    when = odom.stamp_ns if log_ns is None else log_ns
    writer.write(topic, "nav_msgs/msg/Odometry", writer.msgs.odometry(odom), when)


def write_transforms(writer: RecordingWriter, transforms: list[StampedTransform], stamp_ns: int | None = None) -> None:
    """Static transforms as one message on /tf_static, dynamic ones one message per stamp on /tf."""
    static = [tf for tf in transforms if tf.static]
    dynamic = sorted((tf for tf in transforms if not tf.static), key=lambda tf: tf.stamp_ns)
    if static:
        when = stamp_ns if stamp_ns is not None else min(tf.stamp_ns for tf in static)
        stamped = [StampedTransform(when, tf.parent, tf.child, tf.translation, tf.rotation, True) for tf in static]
        writer.write(TF_STATIC_TOPIC, "tf2_msgs/msg/TFMessage", writer.msgs.tf_message(stamped), when)
    i = 0
    while i < len(dynamic):
        j = i
        while j < len(dynamic) and dynamic[j].stamp_ns == dynamic[i].stamp_ns:
            j += 1
        group = dynamic[i:j]
        writer.write(TF_TOPIC, "tf2_msgs/msg/TFMessage", writer.msgs.tf_message(group), group[0].stamp_ns)
        i = j


def write_tf_message(
    writer: RecordingWriter, transforms: Sequence[StampedTransform], stamp_ns: int, static: bool
) -> None:
    """One TFMessage as it was recorded (on /tf_static when static, else /tf)."""
    topic = TF_STATIC_TOPIC if static else TF_TOPIC
    writer.write(topic, "tf2_msgs/msg/TFMessage", writer.msgs.tf_message(transforms), stamp_ns)


def static_transforms(buffer: TransformBuffer, stamp_ns: int = 0) -> list[StampedTransform]:
    """The static edges of a buffer as StampedTransforms (for /tf_static)."""
    out = []
    for parent, child, static in buffer.edges():
        if static:
            m = buffer.lookup(parent, child)
            out.append(StampedTransform(stamp_ns, parent, child, m[:3, 3].copy(), quaternion_from_matrix(m), True))
    return out
