"""``tofnav info PATH``: what a capture, bag or MCAP holds, and which topic plays which role."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

import typer

from tofnav_cli.cli.common import guarded, load_config_option, print_json
from tofnav_cli.cli.flag_groups import Shared, with_shared
from tofnav_cli.cli.topic_options import ROLES, InputPath, with_topics

if TYPE_CHECKING:
    from tofnav_cli.io.reader import TopicSelection


def register(app: typer.Typer) -> None:
    @app.command("info")
    @guarded
    @with_topics(*ROLES)
    @with_shared("json", "config", "strict")
    def info(path: InputPath, *, topics: TopicSelection, shared: Shared) -> None:
        """Format, duration, topics (type, count, rate), frame size, topic roles and TF frames."""
        from tofnav_cli.io.reader import open_recording

        load_config_option(shared.config)
        with open_recording(path, topics) as recording:
            summary = recording.info()
        if shared.json_out:
            print_json(summary)
        else:
            render(summary)


def _number(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def damage_text(damage: dict[str, Any]) -> str:
    """The damage a reader read past, in one line."""
    where = f"cut at byte {damage['offset']} of {damage['size']}" if damage["offset"] is not None else damage["kind"]
    text = f"{where} ({damage['detail']}), {damage['messages']} complete messages"
    if damage["skipped"]:
        text += f"; skipped {', '.join(damage['skipped'])}"
    return text


def render(summary: dict[str, Any]) -> None:
    """The summary as rich tables on stdout; every value is escaped (recordings name topics and frames)."""
    from rich.console import Console
    from rich.table import Table

    from tofnav_cli.text import for_rich

    def row(table: Table, *cells: object) -> None:
        table.add_row(*(for_rich(cell) for cell in cells))

    console = Console(emoji=False) if sys.stdout.isatty() else Console(width=160, emoji=False)
    head = Table.grid(padding=(0, 2))
    row(head, "path", summary["path"])
    row(head, "format", summary["format"])
    if summary.get("written_by"):
        row(head, "written by", summary["written_by"])
    if summary.get("note"):
        row(head, "note", summary["note"])
    row(head, "duration", f"{_number(summary['duration_s'], 3)} s")
    row(head, "messages", summary["message_count"])
    size = summary.get("frame_size")
    if size:
        kind = "organized" if size["organized"] else "unorganized"
        row(head, "frames", f"{summary['frame_count']} x {size['width']}x{size['height']} ({kind})")
    if summary.get("frame_topic"):
        row(head, "frames from", f"{summary['frame_source']} {summary['frame_topic']}")
    camera = summary.get("camera")
    if camera:
        row(
            head,
            "camera",
            f"{camera['width']}x{camera['height']} fx {camera['fx']:.3f} fy {camera['fy']:.3f} "
            f"cx {camera['cx']:.3f} cy {camera['cy']:.3f} "
            f"{camera['distortion_model']} {camera['distortion']}",
        )
    for key in ("frame_kind", "modulation_frequency_hz", "integration_time_us", "camera_name"):
        if key in summary:
            row(head, key.replace("_", " "), summary[key])
    damage = summary.get("damage")
    if damage:
        row(head, "damage", damage_text(damage))
    console.print(head)
    if summary["topics"]:
        table = Table(title="Topics")
        for column in ("topic", "type", "count", "rate (Hz)", "role"):
            table.add_column(column, justify="right" if column in ("count", "rate (Hz)") else "left")
        role_of = {topic: role for role, topic in summary["roles"].items() if topic}
        for role, candidates in summary["ambiguous"].items():
            for topic in candidates:
                role_of.setdefault(topic, f"{role}?")
        for topic in summary["topics"]:
            name = topic["topic"]
            row(table, name, topic["type"], topic["count"], _number(topic["rate_hz"]), role_of.get(name, ""))
        console.print(table)
    if summary["tf_edges"]:
        tf = Table(title="TF")
        for column in ("parent", "child", "kind"):
            tf.add_column(column)
        for edge in summary["tf_edges"]:
            row(tf, edge["parent"], edge["child"], "static" if edge["static"] else "dynamic")
        console.print(tf)
    for role, candidates in summary["ambiguous"].items():
        console.print(for_rich(f"ambiguous {role}: {', '.join(candidates)}"))
    for problem in summary["problems"]:
        console.print(for_rich(f"problem: {problem}"))
