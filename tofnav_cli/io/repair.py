"""Readable copies of cut recordings: what ``mcap recover`` and ``rosbag reindex`` do, as far as the
complete records go.

- MCAP: the records are read sequentially with the mcap library's StreamReader (chunks as they are,
  decompressed here within bounds to count their messages); the copy is the complete data section
  followed by a new summary (schemas, channels, chunk indexes, statistics) and footer.
- ROS 1: the chunks are read sequentially and their messages written again with rosbags' writer,
  which writes the index.
- rosbag2 sqlite3: the rows sqlite can still reach are copied, in id order.

Each returns a :class:`Damage` describing the cut; an input with no complete message is an InputError.
"""

from __future__ import annotations

import io
import struct
from pathlib import Path
from typing import Any

from tofnav_cli.errors import InputError
from tofnav_cli.io.damage import Damage, decompress_bounded

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"
# what a cut or damaged record raises inside the libraries' readers
READ_ERRORS: tuple[type[BaseException], ...] = (
    EOFError,
    struct.error,
    ValueError,
    KeyError,
    UnicodeDecodeError,
    IndexError,
    OverflowError,
)


class NotRepairable(InputError):
    """The file is not of the format at all (another format, random bytes): nothing to read past."""


def _mcap_errors() -> tuple[type[BaseException], ...]:
    from mcap.exceptions import McapError

    return (*READ_ERRORS, McapError)


def repair_mcap(src: Path, dst: Path) -> Damage:
    """Write to ``dst`` the complete records of the MCAP ``src`` with a new summary and footer."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import (
        Channel,
        Chunk,
        ChunkIndex,
        DataEnd,
        Footer,
        Header,
        Message,
        Schema,
        Statistics,
    )
    from mcap.stream_reader import StreamReader, breakup_chunk

    size = src.stat().st_size
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    chunk_indexes: list[ChunkIndex] = []
    counts: dict[int, int] = {}
    first_ns: int | None = None
    last_ns: int | None = None
    loose_messages = False
    data_end = 0
    reason = "no summary or footer"

    def note(record: Any) -> None:
        nonlocal first_ns, last_ns
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
            first_ns = record.log_time if first_ns is None else min(first_ns, record.log_time)
            last_ns = record.log_time if last_ns is None else max(last_ns, record.log_time)

    with src.open("rb") as handle:
        reader = StreamReader(handle, emit_chunks=True, record_size_limit=size)
        records = reader.records
        start = len(MCAP_MAGIC)
        try:
            for record in records:
                end = handle.tell()
                if isinstance(record, DataEnd | Footer):
                    break
                if isinstance(record, Header):
                    if record.profile != "ros2":
                        raise NotRepairable(f"{src}: MCAP profile '{record.profile}', expected ros2")
                elif isinstance(record, Chunk):
                    plain = decompress_bounded(
                        record.data, record.compression, record.uncompressed_size, f"{src} byte {start}"
                    )
                    inner = breakup_chunk(
                        Chunk(
                            compression="",
                            data=plain,
                            message_end_time=record.message_end_time,
                            message_start_time=record.message_start_time,
                            uncompressed_crc=record.uncompressed_crc,
                            uncompressed_size=len(plain),
                        ),
                        validate_crc=True,
                    )
                    in_chunk: dict[int, int] = {}
                    for item in inner:
                        note(item)
                        if isinstance(item, Message):
                            in_chunk[item.channel_id] = in_chunk.get(item.channel_id, 0) + 1
                    # the offsets of the message index records a writer puts right after the chunk
                    # (15 + 16 bytes per message each); rosbags takes each channel's count from them
                    offsets: dict[int, int] = {}
                    at = end
                    for channel_id, count in sorted(in_chunk.items()):
                        offsets[channel_id] = at
                        at += 15 + 16 * count
                    chunk_indexes.append(
                        ChunkIndex(
                            message_start_time=record.message_start_time,
                            message_end_time=record.message_end_time,
                            chunk_start_offset=start,
                            chunk_length=end - start,
                            message_index_offsets=offsets,
                            message_index_length=at - end,
                            compression=record.compression,
                            compressed_size=len(record.data),
                            uncompressed_size=record.uncompressed_size,
                        )
                    )
                else:
                    if isinstance(record, Message):
                        loose_messages = True
                    note(record)
                data_end = end
                start = end
        except InputError:
            raise
        except _mcap_errors() as error:
            reason = (
                "the file ends inside a record, no summary or footer"
                if type(error).__name__ == "EndOfFile"
                else f"{type(error).__name__}: {error} after the last complete record"
            )
        if data_end == 0:
            raise NotRepairable(f"{src}: not an MCAP file, or cut inside its header ({reason})")
        if data_end >= size:
            reason = "no summary or footer"
        handle.seek(0)
        message_count = sum(counts.values())
        if message_count == 0:
            raise InputError(f"{src}: cut at byte {data_end} of {size}, before its first complete message")
        with dst.open("wb") as out:
            _copy_prefix(handle, out, data_end)
            builder = RecordBuilder()
            DataEnd(data_section_crc=0).write(builder)
            summary_start = data_end + builder.count
            for schema in schemas.values():
                schema.write(builder)
            for channel in channels.values():
                channel.write(builder)
            for index in [] if loose_messages else chunk_indexes:
                index.write(builder)
            Statistics(
                message_count=message_count,
                schema_count=len(schemas),
                channel_count=len(channels),
                attachment_count=0,
                metadata_count=0,
                chunk_count=len(chunk_indexes),
                message_start_time=first_ns or 0,
                message_end_time=last_ns or 0,
                channel_message_counts=counts,
            ).write(builder)
            Footer(summary_start=summary_start, summary_offset_start=0, summary_crc=0).write(builder)
            out.write(builder.end())  # type: ignore[no-untyped-call]
            out.write(MCAP_MAGIC)
    return Damage(src, "cut", reason, offset=data_end, size=size, messages=message_count, last_ns=last_ns)


def _copy_prefix(src: Any, dst: Any, length: int) -> None:
    left = length
    while left > 0:
        block = src.read(min(left, 1 << 20))
        if not block:
            break
        dst.write(block)
        left -= len(block)


def repair_ros1(src: Path, dst: Path) -> Damage:
    """Write to ``dst`` (indexed, by rosbags' writer) the messages of the complete chunks of ``src``."""
    from rosbags.rosbag1 import Writer
    from rosbags.rosbag1.reader import Header, ReaderError, RecordType, read_bytes, read_uint32
    from rosbags.typesys.msg import normalize_msgtype

    size = src.stat().st_size
    errors: tuple[type[BaseException], ...] = (*READ_ERRORS, ReaderError)
    messages = 0
    last_ns: int | None = None
    reason = "no index"
    with src.open("rb") as bio:
        if bio.readline() != ROS1_MAGIC:
            raise NotRepairable(f"{src}: not a ROS 1 bag (no '#ROSBAG V2.0' line)")
        try:
            Header.read(bio, RecordType.BAGHEADER)
            read_bytes(bio, read_uint32(bio))
        except errors as error:
            raise NotRepairable(f"{src}: cut or damaged inside the bag header ({error})") from None
        good_end = bio.tell()
        writer = Writer(dst)
        writer.open()
        try:
            connections: dict[int, Any] = {}
            known: dict[tuple[str, str, str], Any] = {}

            def connect(conn_id: int, header: Any, data: bytes) -> None:
                if conn_id in connections:
                    return
                # the record's data is a connection header: its fields without the length in front
                fields = Header.read(io.BytesIO(struct.pack("<I", len(data)) + data))
                topic = header.get_string("topic")
                msgtype = fields.get_string("type")
                md5sum = fields.get_string("md5sum")
                key = (topic, msgtype, md5sum)
                if key not in known:
                    known[key] = writer.add_connection(
                        topic,
                        normalize_msgtype(msgtype),
                        msgdef=fields.get_string("message_definition"),
                        md5sum=md5sum,
                        callerid=fields.get_string("callerid") if "callerid" in fields else None,
                    )
                connections[conn_id] = known[key]

            def records(stream: Any, end: int) -> list[tuple[int, Any, bytes]]:
                out = []
                while stream.tell() < end:
                    header = Header.read(stream)
                    op = header.get_uint8("op")
                    out.append((op, header, read_bytes(stream, read_uint32(stream))))
                return out

            try:
                while bio.tell() < size:
                    header = Header.read(bio)
                    op = header.get_uint8("op")
                    data = read_bytes(bio, read_uint32(bio))
                    if op == RecordType.CHUNK:
                        where = f"{src} byte {good_end}"
                        plain = decompress_bounded(
                            data, header.get_string("compression"), header.get_uint32("size"), where
                        )
                        inner = records(io.BytesIO(plain), len(plain))
                    else:
                        inner = [(op, header, data)]
                    for kind, record, payload in inner:
                        if kind == RecordType.CONNECTION:
                            connect(record.get_uint32("conn"), record, payload)
                        elif kind == RecordType.MSGDATA:
                            conn = connections.get(record.get_uint32("conn"))
                            if conn is None:
                                raise ReaderError("message before its connection record")
                            stamp = record.get_time("time")
                            writer.write(conn, stamp, payload)
                            messages += 1
                            last_ns = stamp if last_ns is None else max(last_ns, stamp)
                    good_end = bio.tell()
            except InputError:
                raise
            except errors as error:
                reason = f"no index, {error}" if isinstance(error, ReaderError) else f"{type(error).__name__}: {error}"
        finally:
            writer.close()
    if messages == 0:
        raise InputError(f"{src}: cut at byte {good_end} of {size}, before its first complete message ({reason})")
    return Damage(src, "cut", reason, offset=good_end, size=size, messages=messages, last_ns=last_ns)


SQLITE_MAGIC = b"SQLite format 3\x00"


def sqlite3_cut(path: Path) -> tuple[int, int] | None:
    """(file size, size the database header declares) when a sqlite3 file is shorter than its header
    says, else None. The header's page count is valid when its version-valid-for number equals the
    change counter."""
    with path.open("rb") as handle:
        header = handle.read(100)
    if len(header) < 100 or not header.startswith(SQLITE_MAGIC):
        return None
    page_size = int.from_bytes(header[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    pages = int.from_bytes(header[28:32], "big")
    if header[24:28] != header[92:96] or pages == 0:
        return None
    size = path.stat().st_size
    declared = page_size * pages
    return (size, declared) if size < declared else None


def repair_sqlite3(src: Path, dst: Path) -> Damage:
    """Copy to ``dst`` the rows of a cut rosbag2 sqlite3 file that can still be read, in id order."""
    import sqlite3

    cut = sqlite3_cut(src)
    if cut is None:
        raise NotRepairable(f"{src}: not a cut sqlite3 file")
    size, declared = cut
    messages = 0
    last_ns: int | None = None
    reason = f"the database declares {declared} bytes"
    source = sqlite3.connect(f"file:{src}?mode=ro&immutable=1", uri=True)
    target = sqlite3.connect(dst)
    try:
        try:
            tables = source.execute(
                "SELECT name, sql FROM sqlite_master WHERE type = 'table' AND sql IS NOT NULL"
            ).fetchall()
        except sqlite3.DatabaseError as error:
            raise InputError(f"{src}: cut at byte {size} of {declared}, inside its schema ({error})") from None
        for name, sql in tables:
            target.execute(sql)
            if name == "messages":
                continue
            try:
                for row in source.execute(f'SELECT * FROM "{name}"'):
                    target.execute(f'INSERT INTO "{name}" VALUES ({",".join("?" * len(row))})', row)
            except sqlite3.DatabaseError:
                pass  # the rows read so far are kept
        if "messages" in {name for name, _ in tables}:
            columns = [c[1] for c in source.execute('PRAGMA table_info("messages")')]
            stamp_at = columns.index("timestamp") if "timestamp" in columns else None
            insert = f"INSERT INTO messages VALUES ({','.join('?' * len(columns))})"
            try:
                for row in source.execute("SELECT * FROM messages ORDER BY id"):
                    target.execute(insert, row)
                    messages += 1
                    if stamp_at is not None:
                        stamp = int(row[stamp_at])
                        last_ns = stamp if last_ns is None else max(last_ns, stamp)
            except sqlite3.DatabaseError as error:
                reason += f"; {error} after the last readable message"
        target.commit()
    finally:
        source.close()
        target.close()
    if messages == 0:
        raise InputError(f"{src}: cut at byte {size} of {declared}, before its first readable message")
    return Damage(src, "cut", reason, offset=size, size=declared, messages=messages, last_ns=last_ns)
