"""ROS 1 bags, rosbag2 directories and bare .db3 / .mcap files through rosbags' AnyReader.

Every failure of rosbags or of the storage libraries below it (corrupt, truncated, random bytes,
unreadable) becomes an InputError that names the file, at this boundary and nowhere else.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys import Stores, get_typestore

from tofnav_cli.errors import InputError, TofnavError
from tofnav_cli.io.damage import Damage, decompress_bounded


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
        storage = _storage_file(path)
        target = path
        if path.is_dir() and not (path / "metadata.yaml").is_file():
            if storage is None:
                raise InputError(
                    f"{path}: a directory without metadata.yaml is neither a rosbag2 bag nor a CamCube capture"
                )
            # rosbag2 writes metadata.yaml when it closes: a recorder that lost power leaves none
            target = storage
        _bound_decompression()
        humble = get_typestore(Stores.ROS2_HUMBLE)
        self.damage: Damage | None = None
        self._repaired: Path | None = None
        from tofnav_cli.io.repair import sqlite3_cut

        if storage is not None and storage.suffix == ".db3" and sqlite3_cut(storage) is not None:
            # sqlite opens a cut file and fails only at the first missing page, mid-read
            cut = InputError(f"{path}: cannot be read as a {self.format} recording (sqlite3 file cut short)")
            self._reader = self._open_repaired(path, humble, cut)
        else:
            try:
                self._reader = self._open(target, humble)
            except InputError as error:
                self._reader = self._open_repaired(path, humble, error)
        if target != path:
            self._note_missing_metadata(storage)
        self._complete_typestore(humble)
        self.connections: list[Connection] = list(self._reader.connections)

    def _open(self, path: Path, humble: Any) -> AnyReader:
        try:
            reader = AnyReader([path], default_typestore=humble)
            reader.open()
        except TofnavError:
            raise
        except Exception as error:  # rosbags raises anything from UnicodeDecodeError to sqlite errors
            raise InputError(f"{path}: cannot be read as a {self.format} recording ({_reason(error)})") from None
        return reader

    def _open_repaired(self, path: Path, humble: Any, error: InputError) -> AnyReader:
        """A cut MCAP or ROS 1 bag (bare or as a rosbag2 storage file) through a readable copy of its
        complete records; the original error when the file is not cut but unreadable."""
        from tofnav_cli.io import repair

        storage = _storage_file(path)
        if storage is None:
            raise error
        workdir = Path(tempfile.mkdtemp(prefix="tofnav-read-"))
        try:
            copy = workdir / storage.name
            if storage.suffix == ".bag":
                self.damage = repair.repair_ros1(storage, copy)
            elif storage.suffix == ".mcap":
                self.damage = repair.repair_mcap(storage, copy)
            else:
                self.damage = repair.repair_sqlite3(storage, copy)
            reader = self._open(copy, humble)
        except repair.NotRepairable:
            shutil.rmtree(workdir, ignore_errors=True)
            raise error from None
        except BaseException:
            shutil.rmtree(workdir, ignore_errors=True)
            raise
        self._repaired = workdir
        return reader

    def _note_missing_metadata(self, storage: Path | None) -> None:
        missing = "no metadata.yaml, read from its storage file"
        if self.damage is not None:
            self.damage.detail = f"{missing}; {self.damage.detail}"
            return
        count = sum(c.msgcount for c in self._reader.connections)
        end = int(self._reader.end_time) - 1 if count else None
        self.damage = Damage(self.path, "no metadata", f"{missing} {storage}", messages=count, last_ns=end)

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

    def log_times(self, topics: Collection[str]) -> dict[str, list[int]]:
        """The log times of every message of ``topics``, without deserializing them."""
        times: dict[str, list[int]] = {topic: [] for topic in topics}
        conns = [c for c in self.connections if c.topic in times]
        try:
            for conn, stamp, _ in self._reader.messages(connections=conns):
                times[conn.topic].append(int(stamp))
        except Exception as error:  # the storage layer's own errors, see the module doc
            raise InputError(f"{self.path}: damaged data ({_reason(error)})") from None
        return times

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
        undecodable: Callable[[str, str], None] | None = None,
    ) -> Iterator[tuple[str, str, int, Any]]:
        """(topic, msgtype, log time ns, message) in log-time order; ``end_ns`` inclusive. Of a topic in
        ``first_only`` only the first message is deserialized and yielded. A message that does not
        deserialize goes to ``undecodable(topic, reason)`` and is left out; without it, InputError."""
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
            except Exception as error:  # a corrupt chunk, see the module doc
                raise InputError(f"{self.path}: damaged data ({_reason(error)})") from None
            try:
                message = self._reader.deserialize(raw, conn.msgtype)
            except Exception as error:  # a message whose bytes do not match its type
                if undecodable is None:
                    raise InputError(f"{self.path} {conn.topic}: damaged message ({_reason(error)})") from None
                undecodable(conn.topic, f"log time {int(stamp)} ns: {_reason(error)}")
                continue
            if conn.topic in first_only:
                done.add(conn.topic)
            yield conn.topic, conn.msgtype, int(stamp), message

    def close(self) -> None:
        if self._reader.stack is not None:
            self._reader.close()
        if self._repaired is not None:
            shutil.rmtree(self._repaired, ignore_errors=True)
            self._repaired = None


def _storage_file(path: Path) -> Path | None:
    """The one file of a recording that a repair can copy: the file itself, or a rosbag2 directory's
    single storage file (None when there are several, or none)."""
    if path.is_file():
        return path if path.suffix in (".bag", ".mcap", ".db3") else None
    files = sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3") and p.is_file())
    return files[0] if len(files) == 1 else None


def _mcap_zstd(data: bytes, size: int) -> bytes:
    return decompress_bounded(data, "zstd", size, "MCAP chunk")


def _mcap_lz4(data: bytes, size: int) -> bytes:
    return decompress_bounded(data, "lz4", size, "MCAP chunk")


def _ros1_bz2(data: bytes) -> bytes:
    return decompress_bounded(data, "bz2", None, "ROS 1 chunk")


def _ros1_lz4(data: bytes) -> bytes:
    return decompress_bounded(data, "lz4", None, "ROS 1 chunk")


def _bound_decompression() -> None:
    """rosbags decompresses a chunk with no bound on its output: a small chunk can claim (and hold)
    gigabytes. Its decompressors are replaced by ones that stop at the chunk's claimed size and
    refuse a claim out of proportion to the compressed size."""
    from rosbags.rosbag1 import reader as ros1_reader
    from rosbags.rosbag2 import storage_mcap

    storage_mcap.DECOMPRESSORS.update(zstd=_mcap_zstd, lz4=_mcap_lz4)
    ros1_reader.decompressors.update(bz2=_ros1_bz2, lz4=_ros1_lz4)
