"""PNG pictures of a synthetic recording's frames (amplitude, depth, truth labels) for HTML pages."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np

from tofnav_cli.io.truth_layout import truth_dir_for
from tofnav_cli.report.html import Figure, make_figure, new_figure
from tofnav_cli.synth.raycast import LABEL_HOLE, LABEL_OBSTACLE
from tofnav_cli.synth.truth import GroundTruth

LABEL_COLOURS = np.array([[0.1, 0.1, 0.1], [0.35, 0.7, 0.35], [0.85, 0.25, 0.2], [0.25, 0.35, 0.9]])
LABEL_WORDS = ("no surface", "ground", "obstacle", "hole")


def _frames_of(path: Path, indices: list[int]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Amplitude and z-depth images of the chosen frames of a synthetic recording (any format)."""
    from tofnav_cli.io.camcube import CamCubeCapture, is_capture

    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    if is_capture(path):
        capture = CamCubeCapture(path)
        for frame in capture.frames():  # a damaged frame is skipped: its index says which one this is
            if frame.index in indices:
                out[frame.index] = (frame.amplitude, frame.points[..., 2])
        return out
    from rosbags.highlevel import AnyReader

    wanted = {"/camcube/amplitude": 0, "/camcube/depth": 1}
    images: dict[int, list[np.ndarray | None]] = {}
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic in wanted]
        counters = dict.fromkeys(wanted, 0)
        for connection, _, raw in reader.messages(connections=connections):
            index = counters[connection.topic]
            counters[connection.topic] += 1
            if index not in indices:
                continue
            msg: Any = reader.deserialize(raw, connection.msgtype)
            image = np.frombuffer(msg.data, "<f4").reshape(msg.height, msg.width)
            images.setdefault(index, [None, None])[wanted[connection.topic]] = image
    for index, (amp, depth) in images.items():
        if amp is not None and depth is not None:
            out[index] = (amp, depth)
    return out


def _interesting_frames(truth: GroundTruth, count: int) -> list[int]:
    if truth.labels is None:
        return []
    n = truth.frames
    bounds = np.linspace(0, n, min(count, n) + 1).astype(int)
    chosen = []
    for lo, hi in itertools.pairwise(bounds):
        labels = np.asarray(truth.labels[lo:hi])
        score = ((labels == LABEL_OBSTACLE) | (labels == LABEL_HOLE)).reshape(hi - lo, -1).sum(axis=1)
        chosen.append(lo + int(np.argmax(score)))
    return sorted(set(chosen))


def preview_figures(recording: Path | str, count: int = 4) -> list[Figure]:
    """One figure per chosen frame: amplitude, z-depth and the truth labels side by side.

    The frames are the ones that show the most obstacle and hole pixels, one from each stretch of the
    recording, so the pictures show what the chain has to find rather than bare ground.

    Args:
        recording: a recording written by ``tofnav datasets synth`` (its truth directory beside it).
        count: how many frames to show.
    """
    from matplotlib.patches import Patch

    path = Path(str(recording).rstrip("/"))
    truth = GroundTruth.load(truth_dir_for(path))
    indices = _interesting_frames(truth, count)
    frames = _frames_of(path, indices)
    figures = []
    for index in indices:
        if index not in frames:
            continue
        amplitude, depth = frames[index]
        assert truth.labels is not None
        labels = np.asarray(truth.labels[index])
        fig = new_figure(11.0, 3.4)
        fig.set_layout_engine("constrained")  # keeps each colour bar and its label clear of the next panel
        axes = fig.subplots(1, 3)
        shown = axes[0].imshow(amplitude, cmap="gray", vmin=0, vmax=float(np.nanpercentile(amplitude, 99)))
        fig.colorbar(shown, ax=axes[0], fraction=0.046, label="amplitude")
        axes[0].set_title("amplitude")
        shown = axes[1].imshow(depth, cmap="viridis", vmin=0, vmax=max(1.0, float(np.nanpercentile(depth, 99))))
        fig.colorbar(shown, ax=axes[1], fraction=0.046, label="depth z [m]")
        axes[1].set_title("depth (z)")
        axes[2].imshow(LABEL_COLOURS[np.clip(labels, 0, 3)], interpolation="nearest")
        axes[2].set_title("true labels")
        handles = [Patch(facecolor=colour, label=word) for colour, word in zip(LABEL_COLOURS, LABEL_WORDS, strict=True)]
        axes[2].legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
        for ax in axes:
            ax.set_xticks([])
            ax.set_yticks([])
        x, y, yaw = truth.poses[index]
        t = (truth.stamps_ns[index] - truth.stamps_ns[0]) / 1e9
        caption = f"frame {index}, t = {t:.2f} s, pose x {x:.2f} y {y:.2f} yaw {np.degrees(yaw):.0f} deg"
        figures.append(make_figure(fig, f"{truth.scene}: frame {index}", caption))
    return figures


def write_preview_pngs(recording: Path | str, out_dir: Path | str, count: int = 4) -> list[Path]:
    """The figures of :func:`preview_figures` as PNG files in ``out_dir``."""
    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, figure in enumerate(preview_figures(recording, count)):
        target = folder / f"frame_{i}.png"
        target.write_bytes(figure.png)
        paths.append(target)
    return paths
