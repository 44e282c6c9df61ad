"""Ground truth of a synthetic recording, in the directory ``OUT.truth/`` beside it (docs/synthetic.md).

truth.json (scene, seed, stamps, label codes, camera, static transforms, true poses, grid metadata),
labels.npy uint8 (N, H, W), range.npy float32 (N, H, W) and grid.npz (obstacles, holes, seen). The
per-frame arrays are written one frame at a time into preallocated .npy files, so memory stays flat.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.errors import InputError
from tofnav_cli.synth.raycast import LABEL_CODES, LABEL_HOLE, LABEL_OBSTACLE, SceneGeometry, sample_surface

TRUTH_FORMAT_VERSION = 1
ZIP_EPOCH = (2012, 1, 1, 0, 0, 0)  # fixed member time: the same content gives the same bytes


def save_npz_deterministic(path: Path, arrays: dict[str, npt.NDArray[Any]]) -> None:
    """As ``np.savez_compressed`` but with fixed member times (byte-identical for identical arrays)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asanyarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, buffer.getvalue())


@dataclass
class GridSpec:
    """A 2D grid in the odom frame: rows = y, cols = x, as nav_msgs/OccupancyGrid."""

    resolution: float
    origin: tuple[float, float]
    shape: tuple[int, int]
    frame: str = "odom"

    def cells(self, xy: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        """Row and column indices of the points inside the grid."""
        cols = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.intp)
        rows = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.intp)
        inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        return rows[inside], cols[inside]

    def to_json(self) -> dict[str, Any]:
        return {
            "frame": self.frame,
            "resolution": self.resolution,
            "origin": list(self.origin),
            "shape": list(self.shape),
        }


def grid_for(geometry: SceneGeometry, poses: npt.NDArray[np.float64], resolution: float, margin: float) -> GridSpec:
    """A grid covering every object and the robot's path, ``margin`` metres around them."""
    boxes = [s.vertices[:, :2] for s in geometry.surfaces if s.name != "ground"]
    points = np.vstack([*boxes, poses[:, :2]])
    low = np.floor((points.min(axis=0) - margin) / resolution) * resolution
    high = np.ceil((points.max(axis=0) + margin) / resolution) * resolution
    cols, rows = np.round((high - low) / resolution).astype(int)
    return GridSpec(resolution, (float(low[0]), float(low[1])), (int(rows), int(cols)))


def footprint_grids(geometry: SceneGeometry, grid: GridSpec) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """Cells under any obstacle surface and under any hole surface (surfaces sampled at half a cell)."""
    obstacles = np.zeros(grid.shape, bool)
    holes = np.zeros(grid.shape, bool)
    for surface in geometry.surfaces:
        target = obstacles if surface.label == LABEL_OBSTACLE else holes if surface.label == LABEL_HOLE else None
        if target is None:
            continue
        rows, cols = grid.cells(sample_surface(surface, grid.resolution / 2.0)[:, :2])
        target[rows, cols] = True
    return obstacles, holes


@dataclass
class GroundTruth:
    """The truth of one recording. ``labels`` and ``range`` are memory-mapped when loaded."""

    scene: str
    seed: int
    stamps_ns: list[int]
    camera: dict[str, Any]
    static_transforms: list[dict[str, Any]]
    poses: npt.NDArray[np.float64]  # N x 3 true base_footprint in odom: x, y, yaw
    grid: GridSpec
    max_step_m: float
    obstacles: npt.NDArray[np.bool_]
    holes: npt.NDArray[np.bool_]
    seen: npt.NDArray[np.bool_]
    labels: npt.NDArray[np.uint8] | None = None
    range: npt.NDArray[np.float32] | None = None
    label_codes: dict[str, int] = field(default_factory=lambda: dict(LABEL_CODES))
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        return len(self.stamps_ns)

    def to_json(self) -> dict[str, Any]:
        return {
            "format_version": TRUTH_FORMAT_VERSION,
            "scene": self.scene,
            "seed": self.seed,
            "frames": self.frames,
            "stamps_ns": [int(s) for s in self.stamps_ns],
            "label_codes": self.label_codes,
            "camera": self.camera,
            "static_transforms": self.static_transforms,
            "poses": [[round(float(v), 9) for v in pose] for pose in self.poses],
            "grid": self.grid.to_json(),
            "max_step_m": self.max_step_m,
            **self.extra,
        }

    def save(self, directory: Path) -> None:
        """Write truth.json and grid.npz (and labels/range when held in memory) into ``directory``."""
        directory.mkdir(parents=True, exist_ok=True)
        (directory / "truth.json").write_text(
            json.dumps(self.to_json(), indent=1, sort_keys=True) + "\n", encoding="utf-8"
        )
        save_npz_deterministic(
            directory / "grid.npz", {"obstacles": self.obstacles, "holes": self.holes, "seen": self.seen}
        )
        for name, array in (("labels", self.labels), ("range", self.range)):
            target = directory / f"{name}.npy"
            if array is not None and not (
                isinstance(array, np.memmap) and Path(str(array.filename)) == target.resolve()
            ):
                np.save(target, array)

    @staticmethod
    def load(directory: Path | str) -> GroundTruth:
        """Read a truth directory; InputError naming the file when something is missing or malformed."""
        folder = Path(directory)
        meta_path = folder / "truth.json"
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise InputError(f"{meta_path}: missing (expected a synthetic recording's truth directory)") from exc
        except json.JSONDecodeError as exc:
            raise InputError(f"{meta_path}: not valid JSON ({exc})") from exc
        try:
            grid_meta = meta["grid"]
            grid = GridSpec(
                float(grid_meta["resolution"]),
                (float(grid_meta["origin"][0]), float(grid_meta["origin"][1])),
                (int(grid_meta["shape"][0]), int(grid_meta["shape"][1])),
                str(grid_meta.get("frame", "odom")),
            )
            known = {
                "format_version",
                "scene",
                "seed",
                "frames",
                "stamps_ns",
                "label_codes",
                "camera",
                "static_transforms",
                "poses",
                "grid",
                "max_step_m",
            }
            truth = GroundTruth(
                scene=str(meta["scene"]),
                seed=int(meta["seed"]),
                stamps_ns=[int(s) for s in meta["stamps_ns"]],
                camera=dict(meta["camera"]),
                static_transforms=list(meta["static_transforms"]),
                poses=np.asarray(meta["poses"], np.float64).reshape(-1, 3),
                grid=grid,
                max_step_m=float(meta["max_step_m"]),
                obstacles=np.zeros(0, bool),
                holes=np.zeros(0, bool),
                seen=np.zeros(0, bool),
                label_codes={str(k): int(v) for k, v in meta["label_codes"].items()},
                extra={k: v for k, v in meta.items() if k not in known},
            )
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise InputError(f"{meta_path}: missing or malformed entry {exc}") from exc
        grid_path = folder / "grid.npz"
        try:
            with np.load(grid_path) as data:
                truth.obstacles, truth.holes, truth.seen = (
                    np.asarray(data[k], bool) for k in ("obstacles", "holes", "seen")
                )
        except (FileNotFoundError, KeyError, ValueError, zipfile.BadZipFile) as exc:
            raise InputError(f"{grid_path}: missing or without obstacles/holes/seen ({exc})") from exc
        for name, dtype in (("labels", np.uint8), ("range", np.float32)):
            path = folder / f"{name}.npy"
            try:
                array = np.load(path, mmap_mode="r")
            except (FileNotFoundError, ValueError) as exc:
                raise InputError(f"{path}: missing or not a .npy array ({exc})") from exc
            if array.dtype != dtype or array.ndim != 3 or array.shape[0] != truth.frames:
                raise InputError(
                    f"{path}: {array.dtype} {array.shape}, expected {np.dtype(dtype)} ({truth.frames}, H, W)"
                )
            setattr(truth, name, array)
        return truth


class FrameArrayWriter:
    """A preallocated (N, H, W) .npy file filled one frame at a time (nothing kept in memory)."""

    def __init__(self, path: Path, frames: int, height: int, width: int, dtype: npt.DTypeLike) -> None:
        array = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=(frames, height, width))
        self._offset = int(array.offset)
        self._frame_bytes = height * width * np.dtype(dtype).itemsize
        self._dtype = np.dtype(dtype)
        del array
        self._handle = path.open("r+b")

    def write(self, index: int, image: npt.NDArray[Any]) -> None:
        data = np.ascontiguousarray(image, self._dtype).tobytes()
        if len(data) != self._frame_bytes:
            raise ValueError(f"frame of {len(data)} bytes, expected {self._frame_bytes}")
        self._handle.seek(self._offset + index * self._frame_bytes)
        self._handle.write(data)

    def close(self) -> None:
        self._handle.close()
