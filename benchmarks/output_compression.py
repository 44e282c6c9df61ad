"""The run's MCAP written with lz4, zstd and no chunk compression: write time, size and read time.

Every message of RUN.mcap (the output of ``tofnav process bag``) is read into memory once, then
written again with the mcap writer at tofnav's chunk size for each compression, into a file in a
temporary directory (write time: from the first message to the closed file), and read back with
mcap's reader, every chunk decompressed and every message's bytes touched (read time). The best of
``--repeat`` runs of each.

    python benchmarks/output_compression.py RUN.mcap [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

CHUNK_SIZE = 4 * 1024 * 1024  # as tofnav_cli/io/writer.py
Loaded = tuple[dict[int, tuple[str, str, bytes]], dict[int, tuple[str, int]], list[tuple[int, int, bytes]]]
KINDS = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD, "none": CompressionType.NONE}


def load(path: Path) -> Loaded:
    schemas: dict[int, tuple[str, str, bytes]] = {}
    channels: dict[int, tuple[str, int]] = {}
    messages: list[tuple[int, int, bytes]] = []
    with path.open("rb") as handle:
        for schema, channel, message in make_reader(handle).iter_messages(log_time_order=False):
            if schema is not None:
                schemas[schema.id] = (schema.name, schema.encoding, schema.data)
            channels[channel.id] = (channel.topic, channel.schema_id)
            messages.append((channel.id, message.log_time, message.data))
    return schemas, channels, messages


def write(path: Path, kind: str, loaded: Loaded) -> float:
    schemas, channels, messages = loaded
    start = time.perf_counter()
    with path.open("wb") as handle:
        writer = Writer(handle, compression=KINDS[kind], chunk_size=CHUNK_SIZE)
        writer.start(profile="ros2", library="benchmark")
        schema_ids = {old: writer.register_schema(*schemas[old]) for old in schemas}
        channel_ids = {
            old: writer.register_channel(topic, "cdr", schema_ids[schema]) for old, (topic, schema) in channels.items()
        }
        for channel, stamp, data in messages:
            writer.add_message(channel_ids[channel], stamp, data, stamp)
        writer.finish()  # type: ignore[no-untyped-call]
    return time.perf_counter() - start


def read(path: Path) -> float:
    start = time.perf_counter()
    total = 0
    with path.open("rb") as handle:
        for _, _, message in make_reader(handle).iter_messages(log_time_order=False):
            total += len(message.data)
    assert total > 0
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    loaded = load(args.run)
    raw = sum(len(m[2]) for m in loaded[2])
    print(f"{args.run.name}: {len(loaded[2])} messages, {raw / 1e6:.1f} MB of messages; load average {os.getloadavg()}")
    print("| compression | size MB | ratio | write s | read s |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for kind in KINDS:
            out = Path(tmp) / f"{kind}.mcap"
            wrote = min(write(out, kind, loaded) for _ in range(args.repeat))
            got = min(read(out) for _ in range(args.repeat))
            size = out.stat().st_size
            print(f"| {kind} | {size / 1e6:.1f} | {raw / size:.2f} | {wrote:.2f} | {got:.2f} |")


if __name__ == "__main__":
    main()
