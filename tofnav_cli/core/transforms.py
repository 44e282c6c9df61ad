"""Rigid transforms (4x4), quaternions (x y z w), and a TF buffer that answers parent -> child at a time."""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation, Slerp

from tofnav_cli.core.arrays import FloatArray
from tofnav_cli.core.frames import StampedTransform
from tofnav_cli.errors import InputError

Matrix = npt.NDArray[np.float64]


class TransformSpec(Protocol):
    """A configured rigid transform: translation in metres, roll pitch yaw in radians."""

    parent: str
    child: str
    translation: list[float]
    rpy: list[float]


def matrix_from_rpy(translation: npt.ArrayLike, rpy: npt.ArrayLike) -> Matrix:
    """Roll, pitch, yaw as in ROS (fixed axes x, y, z) -> 4x4."""
    m = np.eye(4)
    m[:3, :3] = Rotation.from_euler("xyz", np.asarray(rpy, dtype=np.float64)).as_matrix()
    m[:3, 3] = np.asarray(translation, dtype=np.float64)
    return m


def matrix_from_quaternion(translation: npt.ArrayLike, quaternion: npt.ArrayLike) -> Matrix:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(np.asarray(quaternion, dtype=np.float64)).as_matrix()
    m[:3, 3] = np.asarray(translation, dtype=np.float64)
    return m


def quaternion_from_matrix(m: Matrix) -> Matrix:
    q: Matrix = Rotation.from_matrix(m[:3, :3]).as_quat()
    return q


def rpy_from_matrix(m: Matrix) -> Matrix:
    rpy: Matrix = Rotation.from_matrix(m[:3, :3]).as_euler("xyz")
    return rpy


def invert(m: Matrix) -> Matrix:
    out = np.eye(4)
    r = m[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ m[:3, 3]
    return out


def apply(m: Matrix, points: FloatArray) -> npt.NDArray[np.float64]:
    """Transform ... x 3 points by a 4x4."""
    pts = np.asarray(points, dtype=np.float64)
    out: npt.NDArray[np.float64] = pts @ m[:3, :3].T + m[:3, 3]
    return out


def yaw_from_quaternion(q: npt.ArrayLike) -> float:
    x, y, z, w = np.asarray(q, dtype=np.float64)
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def quaternion_from_yaw(yaw: float) -> Matrix:
    return np.array([0.0, 0.0, np.sin(yaw / 2.0), np.cos(yaw / 2.0)])


@dataclass
class _Track:
    stamps: list[int] = field(default_factory=list)
    translations: list[Matrix] = field(default_factory=list)
    rotations: list[Matrix] = field(default_factory=list)
    static: bool = False


class TransformBuffer:
    """Holds /tf and /tf_static edges; looks up parent -> child through the tree, interpolating in time.

    The returned matrix maps points expressed in ``child`` into ``parent`` (as tf2's lookupTransform
    with target = parent, source = child).
    """

    def __init__(self, max_extrapolation_ns: int = 100_000_000, max_history: int = 100_000) -> None:
        self._edges: dict[str, tuple[str, _Track]] = {}
        self._max_extrapolation_ns = max_extrapolation_ns
        self._max_history = max_history

    def add(self, tf: StampedTransform) -> None:
        parent, track = self._edges.get(tf.child, (tf.parent, _Track(static=tf.static)))
        if parent != tf.parent:
            track = _Track(static=tf.static)
        if tf.static:
            track.stamps, track.translations, track.rotations = [0], [tf.translation], [tf.rotation]
            track.static = True
        else:
            i = bisect.bisect_right(track.stamps, tf.stamp_ns)
            track.stamps.insert(i, tf.stamp_ns)
            track.translations.insert(i, np.asarray(tf.translation, dtype=np.float64))
            track.rotations.insert(i, np.asarray(tf.rotation, dtype=np.float64))
            if len(track.stamps) > self._max_history:
                del track.stamps[0], track.translations[0], track.rotations[0]
        self._edges[tf.child] = (tf.parent, track)

    def add_static_matrix(self, parent: str, child: str, m: Matrix) -> None:
        self.add(StampedTransform(0, parent, child, m[:3, 3].copy(), quaternion_from_matrix(m), static=True))

    @property
    def frames(self) -> list[str]:
        names = set(self._edges)
        names.update(parent for parent, _ in self._edges.values())
        return sorted(names)

    def edges(self) -> list[tuple[str, str, bool]]:
        return sorted((parent, child, track.static) for child, (parent, track) in self._edges.items())

    def _edge_matrix(self, child: str, stamp_ns: int | None) -> Matrix:
        parent, track = self._edges[child]
        if track.static or stamp_ns is None or len(track.stamps) == 1:
            idx = len(track.stamps) - 1 if stamp_ns is None else 0
            if (
                not track.static
                and stamp_ns is not None
                and abs(track.stamps[0] - stamp_ns) > self._max_extrapolation_ns
            ):
                raise InputError(
                    f"transform {parent} -> {child}: no data near t={stamp_ns / 1e9:.3f} s "
                    f"(only at {track.stamps[0] / 1e9:.3f} s)"
                )
            return matrix_from_quaternion(track.translations[idx], track.rotations[idx])
        stamps = track.stamps
        if stamp_ns < stamps[0] - self._max_extrapolation_ns or stamp_ns > stamps[-1] + self._max_extrapolation_ns:
            raise InputError(
                f"transform {parent} -> {child}: t={stamp_ns / 1e9:.3f} s is outside the recorded "
                f"{stamps[0] / 1e9:.3f} .. {stamps[-1] / 1e9:.3f} s"
            )
        i = bisect.bisect_left(stamps, stamp_ns)
        if i <= 0:
            return matrix_from_quaternion(track.translations[0], track.rotations[0])
        if i >= len(stamps):
            return matrix_from_quaternion(track.translations[-1], track.rotations[-1])
        t0, t1 = stamps[i - 1], stamps[i]
        alpha = 0.0 if t1 == t0 else (stamp_ns - t0) / (t1 - t0)
        trans = (1 - alpha) * track.translations[i - 1] + alpha * track.translations[i]
        slerp = Slerp([0.0, 1.0], Rotation.from_quat([track.rotations[i - 1], track.rotations[i]]))
        m = np.eye(4)
        m[:3, :3] = slerp([alpha]).as_matrix()[0]
        m[:3, 3] = trans
        return m

    def _chain_to_root(self, frame: str) -> list[str]:
        chain = [frame]
        seen = {frame}
        while chain[-1] in self._edges:
            parent = self._edges[chain[-1]][0]
            if parent in seen:
                break
            chain.append(parent)
            seen.add(parent)
        return chain

    def can_lookup(self, parent: str, child: str) -> bool:
        return bool(set(self._chain_to_root(parent)) & set(self._chain_to_root(child)))

    def lookup(self, parent: str, child: str, stamp_ns: int | None = None) -> Matrix:
        """Matrix mapping points in ``child`` into ``parent`` at ``stamp_ns`` (None: the latest)."""
        if parent == child:
            return np.eye(4)
        up_child = self._chain_to_root(child)
        up_parent = self._chain_to_root(parent)
        common = next((f for f in up_child if f in set(up_parent)), None)
        if common is None:
            known = ", ".join(self.frames) or "none"
            raise InputError(
                f"no transform from '{child}' to '{parent}': the frames are not connected (known frames: {known})"
            )
        m_child = np.eye(4)
        for frame in up_child[: up_child.index(common)]:
            m_child = self._edge_matrix(frame, stamp_ns) @ m_child
        m_parent = np.eye(4)
        for frame in up_parent[: up_parent.index(common)]:
            m_parent = self._edge_matrix(frame, stamp_ns) @ m_parent
        out: Matrix = invert(m_parent) @ m_child
        return out


def static_chain(chain: Sequence[TransformSpec], stamp_ns: int) -> list[StampedTransform]:
    """The configured transforms (translation, roll pitch yaw) as static transforms stamped ``stamp_ns``."""
    return [
        StampedTransform(
            stamp_ns,
            tf.parent,
            tf.child,
            np.asarray(tf.translation, np.float64),
            quaternion_from_matrix(matrix_from_rpy(tf.translation, tf.rpy)),
            static=True,
        )
        for tf in chain
    ]
