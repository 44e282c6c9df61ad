"""The summary of one processed run (what ``tofnav process --json`` prints and the summary CSV holds),
and the entry of a batch run that failed. Both turn into JSON and CSV rows only here."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from tofnav_cli.io.run_tables import SUMMARY_COLUMNS


@dataclass(frozen=True)
class CalibrationSources:
    """Where the run's intrinsics, camera transform and odometry came from; the ``--calib`` directory read."""

    intrinsics: str
    camera_transform: str
    odometry: str
    directory: dict[str, object] | None = None


@dataclass
class RunSummary:
    """The figures of one run; ``csv``, ``summary_csv`` and ``report`` are set for the files it wrote."""

    input: str
    format: str
    output: str
    frames: int
    seconds: float
    frames_per_s: float | None
    stages: list[str]
    skipped_stages: list[str]
    mean_points: dict[str, float]
    mean_ms: dict[str, float]
    mean_ms_total: float
    obstacle_points: int
    hole_frames: int
    hole_zone_frames: dict[str, int]
    lethal_cells_seen: int  # cells lethal at some time of the run (odometry frame), obstacles and holes
    lethal_cells_from_holes: int  # of those, the cells marked by holes only
    calibration: CalibrationSources
    topics: dict[str, int] = field(default_factory=dict)
    amplitude_filter: dict[str, object] | None = None  # how the amplitude filter applied (mode, threshold, reason)
    csv: str | None = None
    summary_csv: str | None = None
    report: str | None = None
    window_lethal_cells: list[tuple[int, int]] | None = None  # a window's own (``--split``), for the stitched run

    def to_json(self) -> dict[str, object]:
        """The JSON object; the keys of files not written are left out."""
        out = asdict(self)
        for key in ("csv", "summary_csv", "report", "amplitude_filter", "window_lethal_cells"):
            if out[key] is None:
                del out[key]
        return out

    def to_csv_row(self) -> list[str]:
        values: dict[str, object] = {
            "input": self.input,
            "output": self.output,
            "format": self.format,
            "frames": self.frames,
            "seconds": self.seconds,
            "frames_per_s": self.frames_per_s,
            "obstacle_points": self.obstacle_points,
            "hole_frames": self.hole_frames,
            "lethal_cells_seen": self.lethal_cells_seen,
            "lethal_cells_from_holes": self.lethal_cells_from_holes,
            "mean_ms_total": f"{self.mean_ms_total:.3f}",
            "intrinsics": self.calibration.intrinsics,
            "camera_transform": self.calibration.camera_transform,
            "skipped_stages": " ".join(self.skipped_stages),
        }
        return _row(values)


@dataclass(frozen=True)
class RunFailure:
    """A run of a batch that ended with an error (the batch goes on with the other inputs)."""

    input: str
    output: str
    error: str
    exit_code: int

    def to_json(self) -> dict[str, object]:
        return asdict(self)

    def to_csv_row(self) -> list[str]:
        return _row({"input": self.input, "output": self.output, "error": self.error})


def _row(values: dict[str, object]) -> list[str]:
    return ["" if values.get(c) is None else str(values[c]) for c in SUMMARY_COLUMNS]
