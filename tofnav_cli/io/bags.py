"""ROS 1 bags, rosbag2 directories and bare .db3 / .mcap files through rosbags' AnyReader.

Every failure of rosbags or of the storage libraries below it (corrupt, truncated, random bytes,
unreadable) becomes an InputError that names the file, at this boundary and nowhere else.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys import Stores, get_typestore

from tofnav_cli.errors import InputError, TofnavError


def bag_format(path: Path) -> str:
    """ "ros1" for a .bag, "mcap" for a bare .mcap, "ros2" for a rosbag2 directory or a bare .db3."""
    if path.is_dir():
        return "ros2"
    if path.suffix == ".bag":
        return "ros1"
    if path.suffix == ".mcap":
        return "mcap"
    if path.suffix == ".db3":
        return "ros2"
    raise InputError(
        f"{path}: not a recording tofnav reads (expected a .bag, .mcap, .db3, a rosbag2 directory "
        "or a CamCube capture directory)"
    )


def _reason(error: BaseException) -> str:
    text = str(error).strip().splitlines()[0] if str(error).strip() else ""
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


class BagSource:
    """An open bag: its connections, its type store, and raw or deserialized messages."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.format = bag_format(path)
        if path.is_dir() and not (path / "metadata.yaml").is_file():
            raise InputError(
                f"{path}: a directory without metadata.yaml is neither a rosbag2 bag nor a CamCube capture"
            )
        humble = get_typestore(Stores.ROS2_HUMBLE)
        try:
            self._reader = AnyReader([path], default_typestore=humble)
            self._reader.open()
        except TofnavError:
            raise
        except Exception as error:  # rosbags raises anything from UnicodeDecodeError to sqlite errors
            raise InputError(
                f"{path}: cannot be read as a {self.format} recording ({_reason(error)})"
            ) from None
        self._complete_typestore(humble)
        self.connections: list[Connection] = list(self._reader.connections)

    def _complete_typestore(self, humble: Any) -> None:
        """Types a ROS 2 bag did not define come from the Humble store."""
        if not self._reader.is2:
            return
        store = self._reader.typestore
        missing = {c.msgtype for c in self._reader.connections if c.msgtype not in store.types}
        known = {name: humble.fielddefs[name] for name in humble.fielddefs if name not in store.types}
        if missing and known:
            store.register(known)

    @property
    def start_ns(self) -> int:
        return int(self._reader.start_time) if self.message_count else 0

    @property
    def end_ns(self) -> int:
        # rosbags' end_time lies 1 ns after the last message
        return int(self._reader.end_time) - 1 if self.message_count else 0

    @property
    def message_count(self) -> int:
        return sum(c.msgcount for c in self.connections)

    def topic_types(self) -> dict[str, str]:
        return {c.topic: c.msgtype for c in self.connections}

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for c in self.connections:
            out[c.topic] = out.get(c.topic, 0) + c.msgcount
        return out

    def topic_spans(self) -> dict[str, tuple[int, int]]:
        """First and last log time of every topic: from the index of a ROS 1 bag, else by one pass."""
        spans: dict[str, tuple[int, int]] = {}

        def note(topic: str, stamp: int) -> None:
            first, last = spans.get(topic, (stamp, stamp))
            spans[topic] = (min(first, stamp), max(last, stamp))

        if not self._reader.is2:
            for reader in self._reader.readers:
                for conn in reader.connections:
                    index = getattr(reader, "indexes", {}).get(conn.id, [])
                    if index:
                        note(conn.topic, int(index[0].time))
                        note(conn.topic, int(index[-1].time))
            return spans
        try:
            for conn, stamp, _ in self._reader.messages(connections=self.connections):
                note(conn.topic, int(stamp))
        except Exception as error:  # the storage layer's own errors, see the module doc
            raise InputError(f"{self.path}: damaged data ({_reason(error)})") from None
        return spans

    def messages(
        self,
        topics: list[str],
        start_ns: int | None = None,
        end_ns: int | None = None,
        first_only: Collection[str] = (),
    ) -> Iterator[tuple[str, str, int, Any]]:
        """(topic, msgtype, log time ns, message) in log-time order; ``end_ns`` inclusive. Of a topic in
        ``first_only`` only the first message is deserialized and yielded."""
        conns = [c for c in self.connections if c.topic in topics]
        if not conns:
            return
        stop = None if end_ns is None else end_ns + 1
        try:
            raw_iter = self._reader.messages(connections=conns, start=start_ns, stop=stop)
        except Exception as error:  # the storage layer's own errors, see the module doc
            raise InputError(f"{self.path}: cannot be read ({_reason(error)})") from None
        done: set[str] = set()
        while True:
            try:
                item = next(raw_iter, None)
                if item is None:
                    return
                conn, stamp, raw = item
                if conn.topic in done:
                    continue
                message = self._reader.deserialize(raw, conn.msgtype)
            except Exception as error:  # a corrupt chunk or message, see the module doc
                raise InputError(f"{self.path}: damaged data ({_reason(error)})") from None
            if conn.topic in first_only:
                done.add(conn.topic)
            yield conn.topic, conn.msgtype, int(stamp), message

    def close(self) -> None:
        if self._reader.stack is not None:
            self._reader.close()
