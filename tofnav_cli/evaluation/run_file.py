"""A processed run's MCAP against ground truth, read with rosbags' AnyReader (not tofnav's reader).

Detections, all in the odometry frame of the run:
- obstacle cells: cells with value 100 (costmap_2d lethal 254) in any ``/tofnav/costmap`` of the run,
  minus the detected hole cells grown by ``hole_margin_cells`` (a hole is marked lethal too);
- hole cells: the cube centres of the ADD markers of ``/tofnav/holes``, frame by frame;
- per-pixel labels: the ``label`` field of ``/tofnav/filtered`` paired with the truth frame of the
  same stamp.
When the truth holds the true and the odometry poses per frame, every costmap and hole message is
moved by the odometry's drift at its stamp (true world <- odometry) before scoring: the score measures
detection, not odometry. Cell scores, hole detection and false-hole frames are defined in
:mod:`tofnav_cli.evaluation.score`.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.errors import InputError
from tofnav_cli.evaluation.matching import check_same_recording, run_identity, truth_identity
from tofnav_cli.evaluation.score import RunAccumulator
from tofnav_cli.evaluation.truth_files import load_truth
from tofnav_cli.evaluation.well_seen import WELL_SEEN_RETURNS, well_seen_cells
from tofnav_cli.io.run_metadata import tofnav_metadata

COSTMAP_TOPIC = "/tofnav/costmap"
HOLES_TOPIC = "/tofnav/holes"
FILTERED_TOPIC = "/tofnav/filtered"
MARKER_ADD = 0
POINTFIELD_UINT8 = 2


def lethal_centres(msg: Any) -> npt.NDArray[np.float64]:
    """Centres (x, y) of the cells of an OccupancyGrid whose value is 100, in its frame (no rotation)."""
    info = msg.info
    data = np.asarray(msg.data, np.int8).reshape(info.height, info.width)
    rows, cols = np.nonzero(data == 100)
    res = float(info.resolution)
    ox, oy = float(info.origin.position.x), float(info.origin.position.y)
    return np.column_stack([ox + (cols + 0.5) * res, oy + (rows + 0.5) * res])


def _resolution(msg: Any) -> float:
    return float(msg.info.resolution)


def marker_centres(msg: Any) -> npt.NDArray[np.float64]:
    xy = [(m.pose.position.x, m.pose.position.y) for m in msg.markers if m.action == MARKER_ADD]
    return np.asarray(xy, np.float64).reshape(-1, 2)


def cloud_labels(msg: Any) -> npt.NDArray[np.uint8] | None:
    """The ``label`` field of a PointCloud2 (uint8, or float32 in runs of older versions) as H x W uint8,
    None when it has no such field."""
    fields = {f.name: f for f in msg.fields}
    if "label" not in fields:
        return None
    raw = np.asarray(msg.data, np.uint8).reshape(msg.height, msg.width, msg.point_step)
    start = int(fields["label"].offset)
    if int(fields["label"].datatype) == POINTFIELD_UINT8:
        return raw[..., start].copy()
    labels = raw[..., start : start + 4].copy().view("<f4")[..., 0]
    out: npt.NDArray[np.uint8] = np.nan_to_num(labels, nan=0.0).astype(np.uint8)
    return out


def drift_corrections(meta: dict[str, Any]) -> list[npt.NDArray[np.float64]] | None:
    """Per truth frame, the 2D transform true world <- odometry (the truth's poses and odometry poses)."""
    true, odom = meta.get("poses"), meta.get("odometry_poses")
    if not true or not odom or len(true) != len(odom):
        return None
    out = []
    for (tx, ty, tyaw), (ox, oy, oyaw) in zip(true, odom, strict=True):
        world_from_base = _se2(tx, ty, tyaw)
        odom_from_base = _se2(ox, oy, oyaw)
        out.append(world_from_base @ np.linalg.inv(odom_from_base))
    return out


def _se2(x: float, y: float, yaw: float) -> npt.NDArray[np.float64]:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def _apply(m: npt.NDArray[np.float64] | None, xy: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    if m is None or xy.shape[0] == 0:
        return xy
    out: npt.NDArray[np.float64] = xy @ m[:2, :2].T + m[:2, 2]
    return out


def _stamp(msg: Any, topic: str) -> int | None:
    header = msg.markers[0].header if topic == HOLES_TOPIC and msg.markers else getattr(msg, "header", None)
    if header is None:
        return None
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def evaluate_run(
    run: Path,
    truth_dir: Path,
    tolerance_cells: int = 1,
    hole_margin_cells: int = 1,
    correct_drift: bool = True,
    new_cells_only: bool = True,
    force: bool = False,
    well_seen_returns: int = WELL_SEEN_RETURNS,
) -> dict[str, Any]:
    """Scores of a processed run (an MCAP written by ``tofnav process``) against a truth directory.

    A truth written for another recording than the run's input is refused (InputError) unless ``force``
    (:mod:`tofnav_cli.evaluation.matching`).

    ``new_cells_only``: a costmap contributes only the cells that were not lethal in the previous one,
    placed with the drift at its stamp (a cell keeps the place where it was first marked).

    A run of part of the recording (``tofnav process --max-frames``) is scored against what its frames
    could have seen: the truth's visibility (seen cells, obstacle cells seen above the step, hole
    ranges) is computed again from the truth frames whose stamps the run's messages carry.
    ``well_seen_returns``: the kept returns a true obstacle cell needs for the well-seen recall
    (:mod:`tofnav_cli.evaluation.well_seen`).
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    truth = load_truth(truth_dir)
    run = Path(run)
    if not run.exists():
        raise InputError(f"{run}: no such file")
    run_id, truth_id = run_identity(run), truth_identity(Path(truth_dir))
    if not force:
        check_same_recording(run_id, truth_id)
    acc = RunAccumulator(truth.grid, tolerance_cells, hole_margin_cells)
    index_of = {stamp: i for i, stamp in enumerate(truth.stamps_ns)}
    has_hole = (
        [bool((truth.labels[i] == truth.label_codes.get("hole", 3)).any()) for i in range(truth.labels.shape[0])]
        if truth.labels is not None
        else None
    )
    drift = drift_corrections(truth.meta) if correct_drift else None
    costmaps = paired = unpaired = 0
    covered: set[int] = set()  # truth frames the run's messages stand for
    previous: set[tuple[int, int]] = set()
    try:
        reader = AnyReader([run], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for unreadable files
        raise InputError(f"{run}: not a readable recording ({exc})") from None
    try:
        wanted = [c for c in reader.connections if c.topic in (COSTMAP_TOPIC, HOLES_TOPIC, FILTERED_TOPIC)]
        topics = {c.topic for c in wanted}
        for needed in (COSTMAP_TOPIC, HOLES_TOPIC):
            if needed not in topics:
                raise InputError(f"{run}: no {needed} topic (expected a run written by tofnav process)")
        for connection, _, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, connection.msgtype)
            stamp = _stamp(msg, connection.topic)
            i = index_of.get(stamp) if stamp is not None else None
            correction = drift[i] if drift is not None and i is not None else None
            if i is not None:
                covered.add(i)
            if connection.topic == COSTMAP_TOPIC:
                lethal = lethal_centres(msg)
                if new_cells_only:
                    lethal, previous = _newly_lethal(lethal, previous, _resolution(msg))
                acc.add_lethal(_apply(correction, lethal))
                costmaps += 1
                continue
            if connection.topic == HOLES_TOPIC:
                truth_hole = has_hole[i] if has_hole is not None and i is not None else None
                acc.add_frame(np.zeros((0, 2)), _apply(correction, marker_centres(msg)), truth_hole)
            elif truth.labels is not None:
                labels = cloud_labels(msg)
                if labels is None or i is None or labels.shape != truth.labels.shape[1:]:
                    unpaired += 1
                    continue
                acc.add_labels(labels, truth.labels[i])
                paired += 1
    finally:
        reader.close()
    frames, seen_by = _scored_frames(truth, covered)
    if frames is not None:
        acc.grid = replace(truth.grid, seen=_cells_seen(truth, frames))
    acc.obstacle_seen = _obstacle_seen(truth, frames)
    acc.hole_closest_m = _hole_closest(truth, frames)
    well_frames = frames if frames is not None else list(range(len(truth.stamps_ns)))
    run_meta = tofnav_metadata(run) or {}
    acc.well_seen, acc.well_seen_info = well_seen_cells(truth, run_meta, well_frames, well_seen_returns)
    result = acc.result()
    result["truth_frames"] = len(truth.stamps_ns)
    result["run_frames"] = len(covered)
    result["seen_by"] = seen_by
    result["seen_cells"] = int(acc.grid.seen.sum())
    result.update({"run": str(run), "truth": str(truth_dir), "costmaps": costmaps, "labelled_frames": paired})
    result["unpaired_frames"] = unpaired
    result["scene"] = truth.meta.get("scene")
    result["drift_corrected"] = drift is not None
    result["new_cells_only"] = new_cells_only
    result["input_digest"] = run_id.digest
    result["truth_recording_digest"] = truth_id.digest
    result["same_recording"] = run_id.digest == truth_id.digest if run_id.digest and truth_id.digest else None
    return result


def _newly_lethal(
    lethal: npt.NDArray[np.float64], previous: set[tuple[int, int]], resolution: float
) -> tuple[npt.NDArray[np.float64], set[tuple[int, int]]]:
    """The lethal cell centres not lethal in the previous costmap, and this costmap's cells."""
    keys = np.floor(lethal / resolution).astype(np.int64)
    current = {(int(a), int(b)) for a, b in keys}
    mask = np.array([(int(a), int(b)) not in previous for a, b in keys], bool).reshape(-1)
    return lethal[mask], current


def _scored_frames(truth: Any, covered: set[int]) -> tuple[list[int] | None, str]:
    """The truth frames to score against (None: the truth's own grids, of every frame) and why."""
    total = len(truth.stamps_ns)
    if not covered or len(covered) == total:
        return None, "every frame of the recording" if covered else "the whole recording (no run frame matched)"
    meta = truth.meta
    if truth.ranges is None or any(k not in meta for k in ("camera", "static_transforms", "poses", "view_range_m")):
        return None, "the whole recording (the truth holds no per-frame ranges and poses)"
    return sorted(covered), f"the run's {len(covered)} of {total} frames"


def _cells_seen(truth: Any, frames: list[int]) -> npt.NDArray[np.bool_]:
    from tofnav_cli.evaluation.visibility import cells_seen

    return cells_seen(
        truth.meta, truth.ranges, truth.grid.cells_of, truth.grid.shape, float(truth.meta["view_range_m"]), frames
    )


def _obstacle_seen(truth: Any, frames: list[int] | None = None) -> npt.NDArray[np.bool_] | None:
    """True obstacle cells seen above the step (in ``frames``, default all), when the truth holds what it
    takes (else None)."""
    from tofnav_cli.evaluation.visibility import truth_obstacle_returns

    returns = truth_obstacle_returns(truth, frames)
    return None if returns is None else returns > 0


def _hole_closest(truth: Any, frames: list[int] | None = None) -> dict[int, float] | None:
    """Per true hole (ids as the score labels them), the nearest true range of a ray seeing into it."""
    from scipy import ndimage

    from tofnav_cli.evaluation.score import _grow_labels
    from tofnav_cli.evaluation.visibility import hole_closest_ranges

    meta = truth.meta
    needed = ("camera", "static_transforms", "poses", "view_range_m")
    if truth.labels is None or truth.ranges is None or any(k not in meta for k in needed):
        return None
    if len(meta["poses"]) != truth.labels.shape[0]:
        return None
    ids, _ = ndimage.label(truth.grid.holes, structure=np.ones((3, 3), bool))
    return hole_closest_ranges(
        meta,
        truth.labels,
        truth.ranges,
        truth.grid,
        _grow_labels(ids.astype(np.int32), 1),
        float(meta["view_range_m"]),
        truth.label_codes.get("hole", 3),
        frames,
    )
