"""Size and CPU time of the raw CamCube frame archives (``io/camcube.save_frame_archive``) at deflate
level 1 (tofnav's) against level 6 (zlib's default), on the frames of a recording or of a raw
capture's archives, in one process, alternating, best of 3; the arrays read back from each archive
are asserted equal to the written ones:

    python benchmarks/frame_archives.py RECORDING.mcap [--frames 60]
    python benchmarks/frame_archives.py CAPTURE_DIR [--frames 60]   # a raw CamCube capture
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from tofnav_cli.io import camcube
from tofnav_cli.io.reader import open_recording

Arrays = dict[str, camcube.Image]


def frames_of(recording: Path, count: int) -> list[Arrays]:
    """The range, amplitude and intensity images of the first frames, as a capture writes them (a
    capture directory: its archives' arrays)."""
    out: list[Arrays] = []
    if recording.is_dir():
        for path in sorted((recording / "frames").glob("*.npz"))[:count]:
            with np.load(path) as archive:
                out.append({k: archive[k] for k in archive.files})
        return out
    with open_recording(recording) as rec:
        for frame in rec.frames(max_frames=count):
            distance = np.linalg.norm(frame.points, axis=-1).astype(np.float32)
            amplitude = np.asarray(frame.amplitude, np.float32)
            intensity = np.asarray(frame.intensity, np.float32)
            out.append({"distance": distance, "amplitude": amplitude, "intensity": intensity})
    return out


def write_all(frames: list[Arrays], directory: Path, level: int) -> tuple[float, int]:
    """CPU seconds and bytes of writing every frame's archive at ``level``."""
    camcube.ZIP_LEVEL = level  # the module's constant, read at each write
    c0 = time.process_time()
    for i, arrays in enumerate(frames):
        camcube.save_frame_archive(directory / f"{i:06d}.npz", arrays)
    seconds = time.process_time() - c0
    return seconds, sum(p.stat().st_size for p in directory.glob("*.npz"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path)
    parser.add_argument("--frames", type=int, default=60)
    args = parser.parse_args()
    frames = frames_of(args.recording, args.frames)
    raw = sum(a.nbytes for f in frames for a in f.values())
    shipped = camcube.ZIP_LEVEL
    best: dict[int, tuple[float, int]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(3):
            for level in (shipped, 6):
                directory = Path(tmp) / str(level)
                directory.mkdir(exist_ok=True)
                seconds, size = write_all(frames, directory, level)
                if level not in best or seconds < best[level][0]:
                    best[level] = (seconds, size)
                with np.load(directory / "000000.npz") as back:
                    assert all(np.array_equal(back[k], v) for k, v in frames[0].items())
    camcube.ZIP_LEVEL = shipped
    print(f"{len(frames)} frames, {raw / 1e6:.1f} MB of float32 arrays; CPU s best of 3")
    print("| deflate level | CPU ms per frame | MB | share of the raw bytes |")
    print("|---|---|---|---|")
    for level, (seconds, size) in best.items():
        print(f"| {level} | {1000 * seconds / len(frames):.1f} | {size / 1e6:.2f} | {size / raw:.3f} |")


if __name__ == "__main__":
    main()
