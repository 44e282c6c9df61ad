"""Which topic plays which role (cloud, depth, amplitude, intensity, camera info, laser, odometry).

Roles are found by message type; images, which share one type, by the words in their topic names.
A role with several candidates stays unresolved and lists them; a flag always wins, and a flag that
names a missing topic or one of the wrong type is an InputError.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tofnav_cli.errors import InputError

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")

ROLES = ("cloud", "depth", "amplitude", "intensity", "camera_info", "laser", "odom")
ROLE_TYPES = {
    "cloud": POINTCLOUD2,
    "depth": IMAGE,
    "amplitude": IMAGE,
    "intensity": IMAGE,
    "camera_info": CAMERA_INFO,
    "laser": LASER_SCAN,
    "odom": ODOMETRY,
}
ROLE_FLAGS = {role: "--" + role.replace("_", "-") + "-topic" for role in ROLES}
ROLE_FLAGS["odom"] = "--odom-topic"
# words in an Image topic's name that tell its role
IMAGE_WORDS = {
    "depth": ("depth", "distance", "range"),
    "amplitude": ("amplitude", "confidence"),
    "intensity": ("intensity", "gray", "grey"),
}


@dataclass
class RoleMap:
    """The topic of each role (None: not present or ambiguous) and the candidates of ambiguous ones."""

    topics: dict[str, str | None] = field(default_factory=lambda: dict.fromkeys(ROLES))
    ambiguous: dict[str, list[str]] = field(default_factory=dict)

    def get(self, role: str) -> str | None:
        return self.topics.get(role)

    def require(self, role: str, path: str) -> str:
        """The topic of a role, or an InputError that lists the candidates and the flag to use."""
        topic = self.topics.get(role)
        if topic is not None:
            return topic
        if role in self.ambiguous:
            raise InputError(
                f"{path}: several {ROLE_TYPES[role]} topics could be the {role.replace('_', ' ')} "
                f"({', '.join(self.ambiguous[role])}); choose one with {ROLE_FLAGS[role]}"
            )
        raise InputError(f"{path}: no {ROLE_TYPES[role]} topic for the {role.replace('_', ' ')} ({ROLE_FLAGS[role]})")


def _words(topic: str) -> set[str]:
    text = topic.lower()
    for sep in "/_-.":
        text = text.replace(sep, " ")
    return set(text.split())


def _image_candidates(topic_types: dict[str, str], role: str) -> list[str]:
    words = IMAGE_WORDS[role]
    return [t for t, ty in topic_types.items() if ty == IMAGE and any(w in _words(t) for w in words)]


def _namespace(topic: str) -> str:
    return topic.rsplit("/", 1)[0]


def resolve_roles(
    topic_types: dict[str, str], flags: dict[str, str | None], path: str, named: dict[str, str] | None = None
) -> RoleMap:
    """Assign topics to roles; ``flags`` maps a role to the topic a user named (or None), which may be
    any of ``named`` (default: the candidates ``topic_types``)."""
    roles = RoleMap()
    every = topic_types if named is None else named
    for role, topic in flags.items():
        if topic is None:
            continue
        if topic not in every:
            known = ", ".join(sorted(every)) or "none"
            raise InputError(f"{path}: {ROLE_FLAGS[role]} {topic}: no such topic (topics: {known})")
        if every[topic] != ROLE_TYPES[role]:
            raise InputError(
                f"{path}: {ROLE_FLAGS[role]} {topic}: the topic is {every[topic]}, expected {ROLE_TYPES[role]}"
            )
        roles.topics[role] = topic
    for role in ROLES:
        if roles.topics[role] is not None:
            continue
        if ROLE_TYPES[role] == IMAGE:
            candidates = _image_candidates(topic_types, role)
        else:
            candidates = [t for t, ty in topic_types.items() if ty == ROLE_TYPES[role]]
        if role == "camera_info" and len(candidates) > 1:
            image_topic = roles.topics["depth"]
            near = [c for c in candidates if image_topic is not None and _namespace(c) == _namespace(image_topic)]
            candidates = near if len(near) == 1 else candidates
        if len(candidates) == 1:
            roles.topics[role] = candidates[0]
        elif len(candidates) > 1:
            roles.ambiguous[role] = sorted(candidates)
    return roles


def tf_topics(topic_types: dict[str, str]) -> list[str]:
    return sorted(t for t, ty in topic_types.items() if ty in TF_TYPES)


def is_static_tf(topic: str) -> bool:
    return topic.rstrip("/").endswith("tf_static")
