"""tofnav process bag / capture and tofnav evaluate through the CLI, outputs read back independently."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner

from tests.chain.recordings import write_recording
from tests.chain.scenes import Box, Pit, Scene, make_frame, pose
from tests.cli.lidar_inputs import REAL_LIDAR, lidar_flags
from tofnav_cli.cli.app import app
from tofnav_cli.core.frames import StampedTransform
from tofnav_cli.core.transforms import TransformBuffer
from tofnav_cli.io.camcube import CamCubeWriter, CaptureInfo
from tofnav_cli.io.writer import RecordingWriter

SCENE = Scene(
    boxes=[Box((1.2, -0.5, 0.0), (1.5, -0.2, 0.3)), Box((1.6, 0.4, 0.0), (1.7, 0.5, 0.8))],
    pits=[Pit((0.9, 0.1), (1.3, 0.5), 0.3)],
)
runner = CliRunner()


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "scene.mcap"
    write_recording(out, SCENE, 4)
    return out


@pytest.fixture(scope="module")
def processed(recording: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, Path, Path]:
    d = tmp_path_factory.mktemp("run")
    out, csv_path, report = d / "run.mcap", d / "run.csv", d / "report"
    r = runner.invoke(
        app,
        ["process", "bag", str(recording), "-o", str(out), "--csv", str(csv_path), "--report", str(report), "--json"],
    )
    assert r.exit_code == 0, r.output
    return out, json.loads(r.stdout), csv_path, report


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


def _frame_ids_resolve(path: Path) -> tuple[dict[str, int], set[str], TransformBuffer]:
    tf = TransformBuffer()
    counts: dict[str, int] = {}
    frame_ids: set[str] = set()
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.msgtype == "tf2_msgs/msg/TFMessage":
                for t in msg.transforms:
                    q, v = t.transform.rotation, t.transform.translation
                    stamp = t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
                    tf.add(
                        StampedTransform(
                            stamp,
                            t.header.frame_id,
                            t.child_frame_id,
                            np.array([v.x, v.y, v.z]),
                            np.array([q.x, q.y, q.z, q.w]),
                            conn.topic == "/tf_static",
                        )
                    )
            elif conn.msgtype == "visualization_msgs/msg/MarkerArray":
                frame_ids.update(m.header.frame_id for m in msg.markers)
            elif hasattr(msg, "header"):
                frame_ids.add(msg.header.frame_id)
    return counts, frame_ids, tf


def test_process_bag_writes_every_topic_with_resolvable_frames(processed) -> None:
    out, summary, _, _ = processed
    counts, frame_ids, tf = _frame_ids_resolve(out)
    for topic in ("/tofnav/filtered", "/tofnav/obstacles", "/tofnav/traversable", "/tofnav/holes"):
        assert counts[topic] == 4
    assert counts["/tofnav/costmap"] == 2  # frame 0 and the last frame (every 5 frames by default)
    for topic in ("/scan", "/odom", "/tf", "/tf_static"):
        assert counts[topic] >= 1
    # --inputs none by default: the camera's messages stay in the input
    assert "/tof/points" not in counts and "/tof/camera_info" not in counts
    assert {"camera", "base_footprint", "odom"} <= frame_ids
    for frame_id in frame_ids:
        assert tf.can_lookup("odom", frame_id), frame_id
    assert summary["frames"] == 4
    assert summary["calibration"]["camera_transform"] == "recording /tf_static"
    assert summary["calibration"]["intrinsics"] == "recording camera info"


def test_outputs_decode_with_the_mcap_reader(processed) -> None:
    out, _, _, _ = processed
    seen: dict[str, object] = {}
    with out.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for _, channel, _, msg in reader.iter_decoded_messages(topics=["/tofnav/costmap", "/tofnav/filtered"]):
            seen[channel.topic] = msg
    grid = seen["/tofnav/costmap"]
    data = np.asarray(grid.data, np.int8)
    assert grid.header.frame_id == "odom" and data.size == grid.info.width * grid.info.height
    assert set(np.unique(data)) <= set(range(-1, 101))
    assert (data == 100).any()
    cloud = seen["/tofnav/filtered"]
    assert [(f.name, f.datatype) for f in cloud.fields] == [("x", 7), ("y", 7), ("z", 7), ("label", 2)]
    assert (cloud.height, cloud.width) == (204, 204)
    assert any("configuration" in m and "input_digest" in m for m in meta.values())


def test_per_frame_csv_and_summary_csv(processed) -> None:
    _, summary, csv_path, _ = processed
    rows = _rows(csv_path)
    assert len(rows) == 4
    for column in (
        "stamp_ns",
        "points_input",
        "points_amplitude",
        "points_voxel",
        "obstacle_points",
        "hole_left",
        "hole_centre",
        "hole_right",
        "ms_normals",
        "ms_costmap",
        "ms_total",
    ):
        assert column in rows[0]
    assert int(rows[0]["points_amplitude"]) <= int(rows[0]["points_input"])
    runs = _rows(Path(summary["summary_csv"]))
    assert len(runs) == 1 and runs[0]["frames"] == "4"


def test_report_is_self_contained(processed) -> None:
    _, summary, _, report = processed
    html = Path(summary["report"]).read_text()
    assert Path(summary["report"]).parent == report
    assert not re.search(r"""(src|href)\s*=\s*["']?https?:""", html)
    assert html.count("data:image/png;base64,") >= 5
    assert "input_digest" in html or "sha256:" in html


def test_evaluate_scores_and_gate(processed, recording: Path) -> None:
    out, _, _, _ = processed
    truth = Path(str(recording) + ".truth")
    r = runner.invoke(app, ["evaluate", str(out), "--truth", str(truth), "--json"])
    assert r.exit_code == 0, r.output
    result = json.loads(r.stdout)
    f1 = result["obstacle_cells"]["f1"]
    assert result["obstacle_cells"]["precision"] >= 0.9 and f1 > 0.5
    assert result["holes"]["detected"] == result["holes"]["in_view"] == 1
    assert result["labelled_frames"] == 4 and result["costmaps"] == 2
    assert result["pixel_obstacle"]["precision"] >= 0.9
    gate = runner.invoke(app, ["evaluate", str(out), "--truth", str(truth), "--min-f1", f"{min(1.0, f1 + 0.01)}"])
    assert gate.exit_code == 1 and "below --min-f1" in gate.stderr
    table = runner.invoke(app, ["evaluate", str(out), "--truth", str(truth), "--min-f1", f"{f1 - 0.01}"])
    assert table.exit_code == 0 and "obstacle cells" in table.stdout


def test_evaluate_bad_inputs(processed, tmp_path: Path) -> None:
    out, _, _, _ = processed
    r = runner.invoke(app, ["evaluate", str(out), "--truth", str(tmp_path)])
    assert r.exit_code == 2 and "truth.json" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_missing_transform_exits_2_naming_frames_and_leaves_nothing(tmp_path: Path) -> None:
    rec = tmp_path / "no_tf.mcap"
    write_recording(rec, SCENE, 2, with_tf_static=False)
    out = tmp_path / "out" / "run.mcap"
    r = runner.invoke(app, ["process", "bag", str(rec), "-o", str(out), "--csv", str(tmp_path / "out" / "f.csv")])
    assert r.exit_code == 2
    assert "base_footprint" in r.stderr and "camera" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists() and not list((tmp_path / "out").glob("*"))


def test_degenerate_frames_pass_through_counted(tmp_path: Path) -> None:
    rec = tmp_path / "degenerate.mcap"
    f, _, _ = make_frame(SCENE, pose(0, 0, 0))
    with RecordingWriter(rec) as w:
        m = w.msgs
        from tofnav_cli.config import Config
        from tofnav_cli.core.transforms import matrix_from_rpy, quaternion_from_matrix
        from tofnav_cli.io import normalized

        static = [
            StampedTransform(
                0,
                t.parent,
                t.child,
                np.asarray(t.translation, float),
                quaternion_from_matrix(matrix_from_rpy(t.translation, t.rpy)),
                True,
            )
            for t in Config().frames.tf_chain
        ]
        normalized.write_transforms(w, static, stamp_ns=1)
        depth = np.where(f.valid, f.points[..., 2], np.nan).astype(np.float32)
        cases = [
            (np.full_like(depth, np.nan), f.amplitude),  # no return anywhere
            (depth, np.zeros_like(f.amplitude)),  # zero amplitude
            (depth, f.amplitude),
        ]
        for i, (d, a) in enumerate(cases):
            stamp = (i + 1) * 100_000_000
            w.write("/camcube/depth", "sensor_msgs/msg/Image", m.image(stamp, "camera", d, "32FC1"), stamp)
            w.write(
                "/camcube/amplitude",
                "sensor_msgs/msg/Image",
                m.image(stamp, "camera", a.astype(np.float32), "32FC1"),
                stamp,
            )
            w.write(
                "/camcube/camera_info", "sensor_msgs/msg/CameraInfo", m.camera_info(stamp, "camera", f.camera), stamp
            )
            normalized.write_transforms(
                w, [StampedTransform(stamp, "odom", "base_footprint", np.zeros(3), np.array([0, 0, 0, 1.0]))]
            )
    csv_path = tmp_path / "d.csv"
    r = runner.invoke(app, ["process", "bag", str(rec), "-o", str(tmp_path / "d.mcap"), "--csv", str(csv_path)])
    assert r.exit_code == 0, r.output
    rows = _rows(csv_path)
    assert [int(row["points_pass_through"]) for row in rows[:2]] == [0, 0]
    assert int(rows[0]["points_input"]) == 0 and int(rows[1]["points_amplitude"]) == 0
    # a static camera: the average filter keeps only pixels valid in every buffered frame (section 3.2.2)
    assert int(rows[2]["points_amplitude"]) > 0 and int(rows[2]["points_average"]) == 0


def test_real_unorganized_lidar_bag(tmp_path: Path) -> None:
    out = tmp_path / "lidar.mcap"
    refused = runner.invoke(app, ["process", "bag", str(REAL_LIDAR), "-o", str(out), "--max-frames", "2"])
    assert refused.exit_code == 2 and "luminar_lidar" in refused.stderr and not out.exists()
    assert "frame 0 (" in refused.stderr and " s since the start, @" in refused.stderr  # one time convention
    command = ["process", "bag", str(REAL_LIDAR), "-o", str(out), "--max-frames", "2", *lidar_flags(tmp_path)]
    r = runner.invoke(app, [*command, "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert {"average", "jump_edge", "normals(grid)", "missing_ground"} <= set(summary["skipped_stages"])
    assert summary["calibration"]["camera_transform"].endswith("extrinsics.yaml")
    assert summary["calibration"]["intrinsics"].startswith("none")


def test_process_capture_uses_the_configured_chain(tmp_path: Path) -> None:
    f, _, _ = make_frame(SCENE, pose(0, 0, 0))
    info = CaptureInfo(204, 204, 20e6, 800.0, "distance", f.camera)
    with CamCubeWriter(tmp_path / "cap", info) as cap:
        for i in range(2):
            cap.write_distance((i + 1) * 100_000_000, np.linalg.norm(f.points, axis=-1), f.amplitude, f.intensity)
    out = tmp_path / "cap.mcap"
    r = runner.invoke(app, ["process", "capture", str(tmp_path / "cap"), "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["calibration"]["camera_transform"] == "configuration frames.tf_chain"
    assert s["calibration"]["odometry"].startswith("none")
    counts, frame_ids, tf = _frame_ids_resolve(out)
    assert counts["/tofnav/filtered"] == 2
    assert all(tf.can_lookup("odom", fid) for fid in frame_ids)
    bad = runner.invoke(app, ["process", "capture", str(tmp_path / "cap.mcap"), "-o", str(tmp_path / "x.mcap")])
    assert bad.exit_code == 2 and "not a CamCube capture" in bad.stderr


def test_calibration_directory_overrides_intrinsics(recording: Path, tmp_path: Path) -> None:
    calib = tmp_path / "calib"
    calib.mkdir()
    (calib / "camera.yaml").write_text(
        "image_width: 204\nimage_height: 204\ncamera_name: camcube\n"
        "camera_matrix: {rows: 3, cols: 3, data: [281.0, 0, 95.0, 0, 283.0, 115.0, 0, 0, 1]}\n"
        "distortion_model: plumb_bob\n"
        "distortion_coefficients: {rows: 1, cols: 5, data: [-0.42, 0.22, 0, 0, 0]}\n"
    )
    (calib / "depth.yaml").write_text("coefficients: [0.0, 1.0]\n")
    r = runner.invoke(
        app,
        [
            "process",
            "bag",
            str(recording),
            "-o",
            str(tmp_path / "c.mcap"),
            "--calib",
            str(calib),
            "--max-frames",
            "1",
            "--json",
        ],
    )
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["calibration"]["intrinsics"].endswith("camera.yaml")
    assert s["calibration"]["directory"]["not_applied"][0].endswith("depth.yaml")
    (calib / "camera.yaml").write_text("camera_matrix: [1, 2]\n")
    bad = runner.invoke(app, ["process", "bag", str(recording), "-o", str(tmp_path / "d.mcap"), "--calib", str(calib)])
    assert bad.exit_code == 2 and "camera.yaml" in bad.stderr and not (tmp_path / "d.mcap").exists()


def test_batch_runs_in_parallel_with_a_summary(
    recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tofnav_cli.app import batch

    # worker processes belong in subprocess tests (tests/app/test_batch.py); threads give the same outputs
    local_cluster = batch._local_cluster
    monkeypatch.setattr(batch, "_local_cluster", lambda jobs, processes, **kw: local_cluster(jobs, False, **kw))
    second = tmp_path / "second.mcap"
    write_recording(second, SCENE, 2)
    outdir = tmp_path / "batch"
    r = runner.invoke(
        app, ["process", "bag", str(recording), str(second), "-o", f"{outdir}/", "--jobs", "2", "--max-frames", "2"]
    )
    assert r.exit_code == 0, r.output
    assert (outdir / "scene.mcap").is_file() and (outdir / "second.mcap").is_file()
    runs = _rows(outdir / "summary.csv")
    assert [row["frames"] for row in runs] == ["2", "2"]
    assert (outdir / "scene.csv").is_file() and (outdir / "index.html").is_file()


def test_an_unreachable_scheduler_is_one_line(recording: Path, tmp_path: Path) -> None:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    outdir = tmp_path / "runs"
    r = runner.invoke(
        app, ["process", "bag", str(recording), "-o", f"{outdir}/", "--scheduler", f"tcp://127.0.0.1:{port}"]
    )
    assert r.exit_code == 2, r.output
    assert r.stderr.startswith(f"tofnav: error: --scheduler tcp://127.0.0.1:{port}: cannot connect")
    assert len(r.stderr.splitlines()) == 1 and not list(outdir.glob("*.mcap"))


def test_a_run_is_recognised_by_its_metadata_record(processed: tuple[Path, dict, Path, Path], tmp_path: Path) -> None:
    run = processed[0]
    info = runner.invoke(app, ["info", str(run), "--json"])
    assert info.exit_code == 0, info.output
    summary = json.loads(info.stdout)
    assert summary["written_by"].startswith("a processed run written by tofnav ")
    assert summary["roles"]["cloud"] is None and summary["ambiguous"] == {} and summary["problems"] == []
    assert summary["note"] == "its frames stay in its input (written with --inputs none)"
    table = runner.invoke(app, ["info", str(run)])
    assert "written by" in table.stdout and "ambiguous" not in table.stdout and "problem" not in table.stdout
    again = runner.invoke(app, ["process", "bag", str(run), "-o", str(tmp_path / "again.mcap")])
    assert again.exit_code == 2
    assert again.stderr.strip().splitlines() == [
        f"tofnav: error: {run}: {summary['written_by']}; process the input instead (a run written with --inputs "
        "copy holds its frames: give --cloud-topic to run the chain over them)"
    ]
    assert list(tmp_path.iterdir()) == []


def test_the_naive_open3d_chain_says_it_is_a_baseline(recording: Path, tmp_path: Path) -> None:
    config = tmp_path / "o3d.toml"
    config.write_text('[normals]\nmethod = "open3d"\n')
    out = tmp_path / "o3d.mcap"
    result = runner.invoke(app, ["process", "bag", str(recording), "-o", str(out), "--config", str(config)])
    assert result.exit_code == 0, result.output
    assert "the thesis chain called naively through Open3D, kept as a baseline" in result.stderr
    assert "docs/quality.md" in result.stderr and out.is_file()
    grid = runner.invoke(app, ["process", "bag", str(recording), "-o", str(tmp_path / "grid.mcap")])
    assert grid.exit_code == 0 and "baseline" not in grid.stderr
