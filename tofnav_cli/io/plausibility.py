"""Plausibility of decoded messages: O(1) checks per message, counted per topic and problem.

ROS 1 and rosbag2 carry no checksum, so a flipped byte reaches the decoder. What the checks can
see: sizes that disagree with each other (PointCloud2 ``point_step`` / ``row_step`` / ``data``,
Image ``step`` / ``data``), an encoding that changes within a topic, transforms that are not finite
or whose quaternion is not of unit length, an empty ``child_frame_id``, header stamps that run
backwards within a topic, and topics whose stamps are on different clocks (sim time beside wall
time). A flipped byte inside point or pixel values cannot be told from data. Each problem is one
warning line with its count (once per recording), or an InputError under ``--strict``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.frames import Odometry, StampedTransform
from tofnav_cli.errors import InputError
from tofnav_cli.io.damage import strict, warn

# stamps before 2000-01-01 are simulated time counted from the simulator's start, not the Unix epoch
WALL_CLOCK_FROM_NS = 946_684_800 * 1_000_000_000
QUATERNION_TOLERANCE = 0.01  # |q|^2 - 1, the tolerance tf2 applies before it refuses a transform


class ImplausibleMessage(InputError):
    """A message whose own fields disagree (sizes, encodings): it is left out and counted."""

    def __init__(self, message: str, problem: str) -> None:
        super().__init__(message)
        self.problem = problem


def clock_of(stamp_ns: int) -> str:
    return "wall time" if stamp_ns >= WALL_CLOCK_FROM_NS else "sim time"


@dataclass
class _Count:
    count: int = 0
    first: str = ""


@dataclass
class Plausibility:
    """The checks of one recording; ``report()`` ends a pass over it."""

    path: Path
    _counts: dict[tuple[str, str], _Count] = field(default_factory=dict)
    _reported: set[tuple[str, str]] = field(default_factory=set)
    _last_stamp: dict[str, int] = field(default_factory=dict)
    _first_value: dict[tuple[str, str], str] = field(default_factory=dict)
    _clock: tuple[str, str] | None = None  # (topic, clock) of the first stamp seen in a pass

    def flag(self, topic: str, problem: str, detail: str) -> None:
        """Count one implausible message; InputError at once under --strict."""
        if strict():
            raise InputError(f"{self.path} {topic}: {detail} (refused: --strict)")
        entry = self._counts.setdefault((topic, problem), _Count())
        entry.count += 1
        if not entry.first:
            entry.first = detail

    def stamp(self, topic: str, stamp_ns: int) -> None:
        """Stamps that run backwards within a topic, and topics on different clocks."""
        last = self._last_stamp.get(topic)
        if last is not None and stamp_ns < last:
            self.flag(topic, "backwards", f"stamp {stamp_ns} ns after {last} ns: stamps run backwards")
        self._last_stamp[topic] = stamp_ns
        clock = clock_of(stamp_ns)
        if self._clock is None:
            self._clock = (topic, clock)
        elif clock != self._clock[1]:
            self.flag(
                topic,
                "clock",
                f"stamps on {clock} ({stamp_ns / 1e9:.3f} s) beside {self._clock[0]} on {self._clock[1]}",
            )

    def same(self, topic: str, what: str, value: str) -> None:
        """A property that must not change within a topic (an image encoding)."""
        first = self._first_value.setdefault((topic, what), value)
        if value != first:
            raise ImplausibleMessage(f"{what} '{value}' after '{first}' on the same topic", what)

    def transforms(self, topic: str, transforms: list[StampedTransform]) -> list[StampedTransform]:
        """The transforms that are finite, with a unit quaternion and both frames named."""
        kept = []
        for tf in transforms:
            problem = _pose_problem(tf.translation, tf.rotation)
            if problem is None and not tf.child:
                problem = "empty child_frame_id"
            if problem is not None:
                self.flag(topic, problem, f"{tf.parent} -> {tf.child or '(empty)'}: {problem}")
                continue
            kept.append(tf)
        return kept

    def odometry(self, topic: str, odom: Odometry) -> bool:
        """False for an odometry message to leave out (a pose that is not finite or not a rotation)."""
        problem = _pose_problem(odom.position, odom.orientation)
        if problem is not None:
            self.flag(topic, problem, f"{odom.frame_id} -> {odom.child_frame_id}: {problem}")
            return False
        if not odom.child_frame_id:
            self.flag(topic, "empty child_frame_id", "empty child_frame_id: no odometry -> base transform")
        self.stamp(topic, odom.stamp_ns)
        return True

    def report(self) -> None:
        """One warning line per problem found in this pass and not reported before; a new pass starts."""
        for key, entry in self._counts.items():
            if key in self._reported:
                continue
            self._reported.add(key)
            topic, problem = key
            noun = "message" if entry.count == 1 else "messages"
            warn(f"{self.path} {topic}: {entry.count} {noun} with {problem} (first: {entry.first})")
        self._counts.clear()
        self._last_stamp.clear()
        self._first_value.clear()
        self._clock = None


def _pose_problem(translation: npt.NDArray[np.float64], rotation: npt.NDArray[np.float64]) -> str | None:
    x, y, z = (float(v) for v in translation)
    qx, qy, qz, qw = (float(v) for v in rotation)
    if not all(math.isfinite(v) for v in (x, y, z, qx, qy, qz, qw)):
        return "a transform that is not finite"
    if abs(qx * qx + qy * qy + qz * qz + qw * qw - 1.0) > QUATERNION_TOLERANCE:
        return "a quaternion not of unit length"
    return None
