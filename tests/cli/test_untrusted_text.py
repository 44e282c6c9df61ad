"""Names from recordings and file names are shown as data: no markup, no control codes, no mathtext."""

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.io.bagfactory import pointcloud, write_bag
from tests.io.test_reader_roundtrip import LAYOUT, STEP, T0, H, W, cloud_arrays, cloud_bytes
from tofnav_cli.cli.app import app
from tofnav_cli.core.frames import StampedTransform
from tofnav_cli.io.writer import RecordingWriter
from tofnav_cli.mapping.inflation import to_occupancy
from tofnav_cli.text import for_figure, for_rich, printable

runner = CliRunner()
BAD = "[/red][bold]\x1b[31m\x1b]0;title\x07\nforged row\r\u202e $\\notacommand{$ :smile:"


def assert_inert(text: str) -> None:
    assert "\x1b" not in text and "\x07" not in text and "\r" not in text and "\u202e" not in text
    assert not any(line.lstrip("│ ").startswith("forged") for line in text.splitlines())
    assert "Traceback" not in text


def test_printable_escapes_controls_and_keeps_text() -> None:
    assert printable("a\nb\x1b[0m\t\x7f\u2028é") == "a\\nb\\x1b[0m\\t\\x7f\\u2028é"
    assert printable("/cam/points") == "/cam/points"
    assert for_rich("[/red]x") == "\\[/red]x"
    assert for_figure("a $x$ \n") == "a \\$x\\$ \\n"


def test_for_figure_never_parses_mathtext() -> None:
    from tofnav_cli.report.html import figure_png, new_figure

    fig = new_figure(2.0, 2.0)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_xlabel(for_figure(BAD))
    ax.set_title(for_figure("$\\frac{"))
    assert figure_png(fig).startswith(b"\x89PNG")


def build(msgs) -> list:
    static = StampedTransform(
        T0, "base_link" + BAD, "camera" + BAD, np.array([0.1, 0, 0.3]), np.array([0, 0, 0, 1.0]), True
    )
    out = [("/tf_static", "tf2_msgs/msg/TFMessage", msgs.tf_message([static]), T0)]
    for i in range(3):
        t = T0 + i * STEP
        cloud = pointcloud(msgs, t, LAYOUT, cloud_bytes(cloud_arrays(i)), H, W, 24)
        out.append(("/cam/points" + BAD, "sensor_msgs/msg/PointCloud2", cloud, t))
    return out


@pytest.mark.parametrize("kind", ["mcap", "ros1-none"])
def test_info_shows_hostile_topic_and_frame_names_escaped(tmp_path: Path, kind: str) -> None:
    path = write_bag(tmp_path, kind, build)
    hostile = path.with_name("rec" + BAD.replace("/", "_") + path.suffix)
    path.rename(hostile)
    result = runner.invoke(app, ["info", str(hostile)])
    assert result.exit_code == 0, result.output
    assert_inert(result.stdout)
    assert "[/red][bold]\\x1b[31m" in result.stdout and "\\nforged row" in result.stdout
    assert ":smile:" in result.stdout and "$\\notacommand{" in result.stdout
    assert "base_link[/red]" in result.stdout and "camera[/red]" in result.stdout


def test_errors_name_hostile_topics_on_one_line(tmp_path: Path) -> None:
    path = write_bag(tmp_path, "mcap", build)
    result = runner.invoke(app, ["info", str(path), "--cloud-topic", "/nope" + BAD])
    assert result.exit_code == 2
    assert_inert(result.stderr)
    assert len(result.stderr.strip().splitlines()) == 1 and result.stderr.startswith("tofnav: error: ")


def test_plan_report_and_output_lines_with_a_hostile_frame_and_file_name(tmp_path: Path) -> None:
    run = tmp_path / ("run" + BAD.replace("/", "_") + ".mcap")
    with RecordingWriter(run) as writer:
        grid = to_occupancy(np.zeros((40, 60), np.uint8))
        msg = writer.msgs.occupancy_grid(T0, "odom" + BAD, grid, 0.05, (0.0, 0.0))
        writer.write("/tofnav/costmap", "nav_msgs/msg/OccupancyGrid", msg, T0)
    out = tmp_path / ("plan" + BAD.replace("/", "_") + ".mcap")
    args = ["plan", "--from", str(run), "--start", "0.5,1,0", "--goal", "2.5,1,0", "--local", "none"]
    result = runner.invoke(app, [*args, "-o", str(out), "--report", str(tmp_path / "report")])
    assert result.exit_code == 0, result.output
    assert_inert(result.stdout + result.stderr)
    assert "\\nforged row" in result.stdout
    assert "data:image/png;base64" in (tmp_path / "report" / "plan.html").read_text()
