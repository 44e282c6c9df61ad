"""Self-contained HTML reports: figures embedded as PNG data URIs, no external resource, opens offline."""

from __future__ import annotations

import base64
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from jinja2 import Environment, PackageLoader, select_autoescape


@dataclass
class Figure:
    title: str
    png: bytes
    caption: str = ""

    @property
    def data_uri(self) -> str:
        return "data:image/png;base64," + base64.b64encode(self.png).decode("ascii")


@dataclass
class Table:
    title: str
    columns: list[str]
    rows: list[list[Any]]


@dataclass
class Section:
    title: str
    text: str = ""
    tables: list[Table] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)


def figure_png(fig: Any, dpi: int = 110) -> bytes:
    """A matplotlib figure as PNG bytes (the figure is closed)."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buffer.getvalue()


def grid_extent(origin_xy: Sequence[float], shape: tuple[int, ...], resolution: float) -> tuple[float, ...]:
    """imshow's extent (left, right, bottom, top) of a grid of ``shape`` (rows, cols) cells."""
    rows, cols = shape[:2]
    x, y = float(origin_xy[0]), float(origin_xy[1])
    return (x, x + cols * resolution, y, y + rows * resolution)


def new_figure(width: float = 6.0, height: float = 4.0) -> Any:
    """A matplotlib figure on the non-interactive backend."""
    import matplotlib

    matplotlib.use("Agg")
    # a user's matplotlibrc must not hand recording names to LaTeX
    matplotlib.rcParams["text.usetex"] = False
    import matplotlib.pyplot as plt

    return plt.figure(figsize=(width, height))


@dataclass
class Link:
    """A table cell that links to another file of the report (a relative path)."""

    text: str
    href: str


def format_cell(value: Any) -> Any:
    """A table value for the template, which escapes what this returns unless it is a link."""
    from markupsafe import Markup

    if isinstance(value, Link):
        return Markup('<a href="{}">{}</a>').format(value.href, value.text)
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def render_report(title: str, header: dict[str, str], sections: list[Section]) -> str:
    """The whole report as one HTML string. ``header`` holds version, command, input digest, configuration."""
    env = Environment(loader=PackageLoader("tofnav_cli", "report/templates"), autoescape=select_autoescape(["html"]))
    env.filters["cell"] = format_cell
    return env.get_template("report.html").render(title=title, header=header, sections=sections)
