"""zstd speed and ratio on the chunks of a processed run's MCAP, at the mcap writer's level (3) and others.

The chunks are read and decompressed from RUN.mcap (the output of ``tofnav process bag``), then
compressed again at each level, in this process; MB/s is uncompressed bytes per second.

    python benchmarks/compression.py RUN.mcap [--chunks 10]
"""

from __future__ import annotations

import argparse
import io
import time
from pathlib import Path

import zstandard
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader


def chunk_payloads(path: Path, count: int) -> list[bytes]:
    out: list[bytes] = []
    with path.open("rb") as handle:
        summary = make_reader(handle).get_summary()
        assert summary is not None, f"{path}: no summary section"
        for index in summary.chunk_indexes[:count]:
            handle.seek(index.chunk_start_offset)
            raw = handle.read(index.chunk_length)
            for record in StreamReader(io.BytesIO(raw), skip_magic=True, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    out.append(
                        zstandard.ZstdDecompressor().decompress(record.data, max_output_size=record.uncompressed_size)
                    )
                break
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--chunks", type=int, default=10)
    args = parser.parse_args()
    data = chunk_payloads(args.run, args.chunks)
    total = sum(map(len, data))
    print(f"{len(data)} chunks, {total / 1e6:.1f} MB uncompressed")
    print("| level | ratio | ms | MB/s |")
    print("|---|---|---|---|")
    for level in (-3, 1, 3):
        compressor = zstandard.ZstdCompressor(level=level)
        start = time.perf_counter()
        packed = [compressor.compress(d) for d in data]
        seconds = time.perf_counter() - start
        print(f"| {level} | {total / sum(map(len, packed)):.3f} | {seconds * 1e3:.0f} | {total / seconds / 1e6:.0f} |")


if __name__ == "__main__":
    main()
