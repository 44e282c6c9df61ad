"""What a run keeps across frames for its summary and report: a few numbers per frame, the lethal cells
(those marked by obstacles and those marked by holes), the trajectory and at most four frames."""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from tofnav_cli.chain.pipeline import FrameResult
from tofnav_cli.io.labels import Label
from tofnav_cli.mapping.costmap import CostmapGrid

# the stages whose count is the points they keep, and the likely cause when one keeps none
EMPTYING_CAUSES = {
    "amplitude": "no amplitude reaches amplitude_filter.threshold: an amplitude in other units than the "
    'CamCube\'s (amplitude_filter.mode = "noise" derives the threshold, applies = "never" turns it off)',
    "average": "no pixel agrees across the buffered frames: motion that odometry and TF do not give, or "
    "range noise beyond the average_filter tolerance",
    "jump_edge": "every pixel lies on a depth edge: ranges too noisy for jump_edge.min_jump_m",
    "pass_through": "no point within pass_through.min_m .. max_m: ranges in other units or a scene out of reach",
    "normals": "too few neighbours within normals.radius_m: a sparse cloud",
    "voxel": "no point left to downsample",
    "outliers": "too few voxels for outliers.neighbours",
}


@dataclass
class Snapshot:
    """One frame kept for the report."""

    why: str
    index: int
    stamp_ns: int
    amplitude: npt.NDArray[np.float32]
    labels: npt.NDArray[np.uint8]
    obstacles: int
    holes: dict[str, int]
    hole_pixels: npt.NDArray[np.bool_]  # H x W: the pixels that saw into a hole or missed the ground
    hole_cells: int


@dataclass
class RunRecord:
    """What a run keeps for its summary and report (bounded, apart from a few numbers per frame)."""

    stage_names: list[str]
    start_ns: int | None = None  # the recording's first message; report times count from it
    series: dict[str, array[float]] = field(default_factory=dict)
    lethal_cells: set[tuple[int, int]] = field(default_factory=set)  # marked by obstacle points
    hole_cells: set[tuple[int, int]] = field(default_factory=set)  # lethal, marked by hole points only
    resolution: float = math.nan  # the costmap's cell size, from the first frame added
    trajectory: array[float] = field(default_factory=lambda: array("d"))
    snapshots: dict[str, Snapshot] = field(default_factory=dict)
    final_costmap: CostmapGrid | None = None
    skipped: set[str] = field(default_factory=set)

    def add(self, result: FrameResult, amplitude: npt.NDArray[np.float32]) -> None:
        values: dict[str, float] = {"stamp_s": result.stamp_ns / 1e9}
        values.update({f"points_{k}": float(v) for k, v in result.counts.items()})
        values.update({f"ms_{k}": float(v) for k, v in result.ms.items()})
        values["lethal_cells"] = float(result.costmap.lethal.sum())
        for key, value in values.items():
            self.series.setdefault(key, array("d")).append(value)
        grid = result.costmap
        ox, oy = round(grid.origin_xy[0] / grid.resolution), round(grid.origin_xy[1] / grid.resolution)
        self.resolution = grid.resolution
        for cells, mask in ((self.lethal_cells, grid.lethal), (self.hole_cells, grid.holes)):
            rows, cols = np.nonzero(mask)
            cells.update(zip((cols + ox).tolist(), (rows + oy).tolist(), strict=True))
        self.trajectory.extend(result.odom_from_base[:2, 3].tolist())
        self.skipped.update(result.skipped)
        self._snapshot(result, amplitude)

    def _snapshot(self, result: FrameResult, amplitude: npt.NDArray[np.float32]) -> None:
        if result.labels.ndim != 2 or result.labels.shape[0] < 2:
            return
        holes = result.holes.counts
        obstacles = int((result.labels == Label.OBSTACLE).sum())
        hole_pixels = result.labels == Label.HOLE
        if result.holes.evidence.shape == hole_pixels.shape:
            hole_pixels |= result.holes.evidence
        cells = int(result.holes.cells_xy.shape[0])

        def keep(why: str) -> None:
            self.snapshots[why] = Snapshot(
                why,
                result.index,
                result.stamp_ns,
                amplitude.copy(),
                result.labels.copy(),
                obstacles,
                holes,
                hole_pixels,
                cells,
            )

        if "first" not in self.snapshots:
            keep("first")
        best = self.snapshots.get("most obstacles")
        if obstacles > 0 and (best is None or obstacles > best.obstacles):
            keep("most obstacles")
        # the frame whose detection shows most: hole cells found, and the most pixels that saw the hole
        shown = self.snapshots.get("most hole pixels")
        if cells > 0 and hole_pixels.any() and (shown is None or hole_pixels.sum() > shown.hole_pixels.sum()):
            keep("most hole pixels")
        keep("last")

    def emptying_stages(self) -> list[tuple[str, int, int]]:
        """(stage, frames it emptied, frames) for each stage that removed every point of most frames."""
        found = []
        before = self.column("points_input")
        for name in self.stage_names:
            after = self.column(f"points_{name}")
            if name in EMPTYING_CAUSES and after.size:
                emptied = int(((before > 0) & (after == 0)).sum())
                if emptied * 2 > after.size:
                    found.append((name, emptied, int(after.size)))
                before = after
        return found

    def emptying_warnings(self) -> list[str]:
        """One line per stage of :meth:`emptying_stages`, naming the stage and the likely cause."""
        return [
            f"stage {name} removed every point of {emptied} of {frames} frames: {EMPTYING_CAUSES[name]}"
            for name, emptied, frames in self.emptying_stages()
        ]

    def column(self, key: str) -> npt.NDArray[np.float64]:
        return np.frombuffer(self.series[key], dtype=np.float64) if key in self.series else np.zeros(0)

    def trajectory_xy(self) -> npt.NDArray[np.float64]:
        return np.frombuffer(self.trajectory, dtype=np.float64).reshape(-1, 2)

    def lethal_counts(self) -> tuple[int, int]:
        """Cells lethal at some time of the run: (marked by obstacles, marked by holes and never by an obstacle)."""
        return len(self.lethal_cells), len(self.hole_cells - self.lethal_cells)

    def lethal_xy(self, holes: bool = False) -> npt.NDArray[np.float64]:
        """Centres (odometry frame) of the cells of :meth:`lethal_counts`: obstacle cells, or hole cells."""
        chosen = self.hole_cells - self.lethal_cells if holes else self.lethal_cells
        if not chosen:
            return np.zeros((0, 2))
        cells = np.array(sorted(chosen), dtype=np.float64)
        out: npt.NDArray[np.float64] = (cells + 0.5) * self.resolution
        return out

    def time_origin(self) -> tuple[float, str]:
        """Where the report's times count from (s) and its words: the start of the recording, or the first
        frame when there is none or the frames' stamps come before it (a header clock that is not the
        recording's)."""
        stamps = self.column("stamp_s")
        if self.start_ns is not None and (not stamps.size or stamps[0] >= self.start_ns / 1e9 - 1.0):
            return self.start_ns / 1e9, "the start of the recording"
        return (float(stamps[0]) if stamps.size else 0.0), "the first frame"

    def seconds(self) -> npt.NDArray[np.float64]:
        """Each frame's time since :meth:`time_origin`."""
        out: npt.NDArray[np.float64] = self.column("stamp_s") - self.time_origin()[0]
        return out
