"""The one writer layer: MCAP (ROS 2 profile; lz4, zstd or uncompressed chunks), rosbag2 directories and ROS 1 bags.

Every output is written under a temporary name beside its final path and renamed only when it is
complete, so a failed or interrupted run never leaves a file that looks finished.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, cast

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from tofnav_cli import __version__
from tofnav_cli.errors import InputError
from tofnav_cli.io.messages import MessageFactory
from tofnav_cli.io.ordered_worker import OrderedWorker
from tofnav_cli.io.output_guard import ROS1_CALLERID, is_tofnav_directory, naming, temporary_base, temporary_path

__all__ = ["AtomicFile", "RecordingWriter", "commit_path", "discard_path", "provenance", "temporary_path"]

OutputFormat = Literal["mcap", "ros2", "ros1"]
Compression = Literal["lz4", "zstd", "none"]
COMPRESSIONS: tuple[Compression, ...] = ("lz4", "zstd", "none")
# lz4 by default: several times faster to write and to read than zstd, at a size close to it on the
# chain's outputs (docs/benchmarks.md, "Output compression")
DEFAULT_COMPRESSION: Compression = "lz4"
_MCAP_COMPRESSION = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD, "none": CompressionType.NONE}
# messages go to the MCAP writer's thread in batches of about this many bytes (or messages): one
# hand-off per batch instead of one per message, each hand-off a thread switch and a future
BATCH_BYTES = 1 << 20
BATCH_MESSAGES = 32
BATCHES_IN_FLIGHT = 8  # the bound on what waits for the writer's thread (~8 MB)


def output_format_for(path: Path | str, explicit: str | None = None) -> OutputFormat:
    """``.bag`` -> ROS 1, a path ending in '/' -> rosbag2 directory, otherwise a single MCAP file."""
    if explicit:
        if explicit not in ("mcap", "ros2", "ros1"):
            raise InputError(f"--format {explicit}: expected mcap, ros2 or ros1")
        return explicit  # type: ignore[return-value]
    text = str(path)
    if text.endswith(("/", os.sep)):
        return "ros2"
    if text.endswith(".bag"):
        return "ros1"
    return "mcap"


def input_digest(path: Path) -> str:
    """sha256 of a file, or of every file of a directory in name order."""
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(str(file.relative_to(path)).encode())
        with file.open("rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    return "sha256:" + digest.hexdigest()


def provenance(
    config: dict[str, Any] | None = None, input_path: Path | None = None, *, digest: bool = True, **extra: str
) -> dict[str, str]:
    """The metadata every output carries: tofnav version, command line, configuration, input digest.

    ``digest=False`` leaves the input digest empty for the caller to fill in before the output closes
    (a run hashes its input on a thread of its own while it works: hashlib releases the GIL).
    """
    meta = {"tofnav_version": __version__, "command_line": " ".join(["tofnav", *sys.argv[1:]])}
    if config is not None:
        meta["configuration"] = json.dumps(config, sort_keys=True)
    if input_path is not None:
        meta["input"] = str(input_path)
        meta["input_digest"] = input_digest(Path(input_path)) if digest else ""
    meta.update(extra)
    return meta


def commit_path(tmp: Path, final: Path) -> None:
    """Move a completed temporary output into place, replacing an older output of the same name.

    A directory is replaced only when tofnav wrote it (commands check this and ``--force`` before any
    work; this is the last guard): it is moved aside, the new one renamed in, and the old one removed.
    """
    if not (final.is_dir() and not final.is_symlink()):
        tmp.replace(final)
        return
    if not is_tofnav_directory(final):
        raise InputError(f"{final}: is a directory tofnav did not write; tofnav never removes it")
    old = final.with_name(temporary_base(final) + ".old-" + str(os.getpid()))
    final.replace(old)
    try:
        tmp.replace(final)
    except BaseException:
        old.replace(final)
        raise
    shutil.rmtree(old, ignore_errors=True)


def discard_path(tmp: Path) -> None:
    if tmp.is_dir():
        shutil.rmtree(tmp, ignore_errors=True)
    elif tmp.exists():
        tmp.unlink()


def _rename_error(exc: BaseException | None, final: Path) -> None:
    """Raise an I/O error that names no file again with the output's final path."""
    if isinstance(exc, OSError):
        named = naming(exc, final)
        if named is not exc:
            raise named from exc


class RecordingWriter:
    """Writes ROS messages to an MCAP file, a rosbag2 directory or a ROS 1 bag; atomic on close.

    Use as a context manager. ``write(topic, msgtype, message, stamp_ns)`` takes a message object of
    ``self.msgs.store`` (build it with ``self.msgs``, a :class:`MessageFactory` of the right ROS version).
    """

    def __init__(
        self,
        path: Path | str,
        fmt: OutputFormat | None = None,
        metadata: dict[str, str] | None = None,
        compression: Compression = DEFAULT_COMPRESSION,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise InputError(f"--compression {compression}: expected {', '.join(COMPRESSIONS)}")
        self.compression = compression
        self.format: OutputFormat = fmt or output_format_for(path)
        self.final = Path(str(path).rstrip("/")) if self.format == "ros2" else Path(path)
        if self.final.parent and not self.final.parent.exists():
            self.final.parent.mkdir(parents=True, exist_ok=True)
        if self.format == "ros2":
            # rosbag2 names its storage file after the directory: keep the final name inside a hidden folder
            self._staging: Path | None = temporary_path(self.final)
            discard_path(self._staging)
            self._staging.mkdir()
            self.tmp = self._staging / self.final.name
        else:
            self._staging = None
            self.tmp = temporary_path(self.final)
            discard_path(self.tmp)
        self.metadata = dict(metadata or {})
        self.msgs = MessageFactory(1 if self.format == "ros1" else 2)
        self._channels: dict[str, Any] = {}
        self._schemas: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._open()

    def _open(self) -> None:
        if self.format == "mcap":
            self._stream = self.tmp.open("wb")
            self._mcap = McapWriter(
                self._stream, compression=_MCAP_COMPRESSION[self.compression], chunk_size=4 * 1024 * 1024
            )
            self._mcap.start(profile="ros2", library=f"tofnav {__version__}")
            # every call on the MCAP writer goes through this one thread, in order: chunks are compressed
            # there while the caller prepares the next messages
            self._worker = OrderedWorker(depth=BATCHES_IN_FLIGHT, name="tofnav-mcap")
            self._batch: list[tuple[int, int, bytes]] = []
            self._batch_bytes = 0
        elif self.format == "ros2":
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Ros2Writer

            self._bag2 = Ros2Writer(self.tmp, version=9, storage_plugin=StoragePlugin.MCAP)
            self._bag2.open()
        else:
            from rosbags.rosbag1 import Writer as Ros1Writer

            self._bag1 = Ros1Writer(self.tmp)
            self._bag1.set_compression(Ros1Writer.CompressionFormat.LZ4)
            self._bag1.open()

    @property
    def counts(self) -> dict[str, int]:
        return dict(self._counts)

    def _channel(self, topic: str, msgtype: str) -> Any:
        key = topic
        if key in self._channels:
            channel, known_type = self._channels[key]
            if known_type != msgtype:
                raise ValueError(f"topic {topic} already written as {known_type}, not {msgtype}")
            return channel
        store = self.msgs.store
        if self.format == "mcap":
            self._flush_batch()  # a schema or channel record goes after the messages before it
            if msgtype not in self._schemas:
                msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
                self._schemas[msgtype] = self._worker.call(
                    self._mcap.register_schema, msgtype, "ros2msg", msgdef.encode()
                )
            channel = self._worker.call(self._mcap.register_channel, topic, "cdr", self._schemas[msgtype])
        elif self.format == "ros2":
            channel = self._bag2.add_connection(topic, msgtype, typestore=store)
        else:
            # the connection header's recording node marks the bag as tofnav's (io/output_guard.py)
            channel = self._bag1.add_connection(topic, msgtype, typestore=store, callerid=ROS1_CALLERID)
        self._channels[key] = (channel, msgtype)
        return channel

    def write(self, topic: str, msgtype: str, message: Any, stamp_ns: int) -> None:
        channel = self._channel(topic, msgtype)
        store = self.msgs.store
        if self.format == "ros1":
            self._bag1.write(channel, int(stamp_ns), store.serialize_ros1(message, msgtype))
        else:
            data = store.serialize_cdr(message, msgtype)
            if self.format == "mcap":
                # the mcap writer takes any buffer; copying the message into bytes would cost per frame
                self._batch.append((channel, int(stamp_ns), cast(bytes, data)))
                self._batch_bytes += len(data)
                if self._batch_bytes >= BATCH_BYTES or len(self._batch) >= BATCH_MESSAGES:
                    self._flush_batch()
            else:
                self._bag2.write(channel, int(stamp_ns), data)
        self._counts[topic] = self._counts.get(topic, 0) + 1

    def _flush_batch(self) -> None:
        if self._batch:
            batch, self._batch, self._batch_bytes = self._batch, [], 0
            self._worker.submit(self._add_messages, batch)

    def _add_messages(self, batch: list[tuple[int, int, bytes]]) -> None:
        add = self._mcap.add_message
        for channel, stamp_ns, payload in batch:
            add(channel, stamp_ns, payload, stamp_ns)

    def close(self) -> None:
        """Finish the file and rename it into place."""
        if self.format == "mcap":
            try:
                self._flush_batch()
                self._worker.drain()
            finally:
                self._worker.close(cancel=True)
            self._mcap.add_metadata("tofnav", self.metadata)
            self._mcap.finish()  # type: ignore[no-untyped-call]
            self._stream.close()
        elif self.format == "ros2":
            for key, value in self.metadata.items():
                self._bag2.set_custom_data(f"tofnav.{key}", value)
            self._bag2.close()
        else:
            self._bag1.close()
        commit_path(self.tmp, self.final)
        if self._staging is not None:
            self._staging.rmdir()

    def abort(self) -> None:
        """Drop everything written so far; the final path is left as it was."""
        try:
            if self.format == "mcap":
                self._worker.close(cancel=True)
                self._stream.close()
            elif self.format == "ros2":
                self._bag2.close()
            else:
                self._bag1.close()
        except Exception:
            pass
        discard_path(self._staging or self.tmp)

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            try:
                self.close()
            except BaseException as error:
                self.abort()
                _rename_error(error, self.final)
                raise
        else:
            self.abort()
            _rename_error(exc, self.final)


class AtomicFile:
    """A text or binary file written under a temporary name and renamed on success (reports, CSV, YAML)."""

    def __init__(self, path: Path | str, mode: str = "w") -> None:
        self.final = Path(path)
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = temporary_path(self.final)
        self.mode = mode
        self._handle: Any = None

    def __enter__(self) -> Any:
        self._handle = self.tmp.open(self.mode, encoding=None if "b" in self.mode else "utf-8")
        return self._handle

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            self._handle.close()
            if exc_type is None:
                commit_path(self.tmp, self.final)
        except OSError as error:
            discard_path(self.tmp)
            _rename_error(error, self.final)
            raise
        if exc_type is not None:
            discard_path(self.tmp)
            _rename_error(exc, self.final)
