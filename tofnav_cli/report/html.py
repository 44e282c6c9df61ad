"""Self-contained HTML reports: figures embedded as PNG data URIs, no external resource, opens offline."""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from jinja2 import Environment, PackageLoader, select_autoescape

UNKNOWN_COLOUR = "#c8c8e0"  # unknown costmap cells in every report's figures


@dataclass
class Figure:
    """A PNG with its title and caption; ``legend``, ``colorbars`` and ``unseen`` are read from the
    matplotlib figure by :func:`make_figure` (the page carries them as ``data-`` attributes of the image)."""

    title: str
    png: bytes
    caption: str = ""
    legend: tuple[str, ...] = ()
    colorbars: tuple[str, ...] = ()
    unseen: tuple[str, ...] = ()  # legend entries drawn in the legend's own background colour

    @property
    def data_uri(self) -> str:
        return "data:image/png;base64," + base64.b64encode(self.png).decode("ascii")

    @property
    def alt(self) -> str:
        """The title, then the legend entries and colour-bar labels, for readers that see no image."""
        parts = [self.title]
        if self.legend:
            parts.append("legend: " + ", ".join(self.legend))
        if self.colorbars:
            parts.append("colour bar: " + ", ".join(self.colorbars))
        return "; ".join(parts)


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


def _handle_colour(handle: Any) -> tuple[float, ...] | None:
    from matplotlib.colors import to_rgba

    for getter in ("get_color", "get_facecolor", "get_edgecolor"):
        if hasattr(handle, getter):
            colour = getattr(handle, getter)()
            if isinstance(colour, str):
                return tuple(to_rgba(colour))
            values = list(colour) if colour is not None else []
            if values and not isinstance(values[0], float | int):
                values = list(values[0])  # a collection's first colour
            if len(values) in (3, 4):
                return tuple(float(v) for v in values)
    return None


def figure_evidence(fig: Any) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """The legend entries, colour-bar labels and legend entries that cannot be seen (drawn in the
    legend's background colour) of a matplotlib figure, read from its artists."""
    from matplotlib.colors import to_rgba

    legend: list[str] = []
    unseen: list[str] = []
    colorbars: list[str] = []
    legends = [ax.get_legend() for ax in fig.axes] + list(fig.legends)
    for box in legends:
        if box is None:
            continue
        background = to_rgba(box.get_frame().get_facecolor())[:3]
        for handle, text in zip(box.legend_handles, box.get_texts(), strict=False):
            legend.append(text.get_text())
            colour = _handle_colour(handle)
            if colour is not None and math.dist(colour[:3], background) < 0.15:
                unseen.append(text.get_text())
    for ax in fig.axes:
        for artist in [*ax.images, *ax.collections]:
            bar = getattr(artist, "colorbar", None)
            if bar is not None:
                label = bar.ax.get_ylabel() if bar.orientation == "vertical" else bar.ax.get_xlabel()
                colorbars.append(label)
    return tuple(legend), tuple(colorbars), tuple(unseen)


def colour_bar_beside(fig: Any, ax: Any, mappable: Any, label: str) -> Any:
    """A colour bar exactly as tall as ``ax`` (an image axes of any aspect), to its right."""
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    bar_axes = make_axes_locatable(ax).append_axes("right", size="4%", pad=0.12)
    return fig.colorbar(mappable, cax=bar_axes, label=label)


def make_figure(fig: Any, title: str, caption: str = "", dpi: int = 110) -> Figure:
    """A report figure from a matplotlib figure (closed afterwards), with its legend and colour bars."""
    legend, colorbars, unseen = figure_evidence(fig)
    return Figure(title, figure_png(fig, dpi), caption, legend, colorbars, unseen)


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
    if value is None:
        return "\u2014"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return format_number(value)
    return str(value)


def format_number(value: float, digits: int = 4) -> str:
    """A float for a reader: ``digits`` significant digits, no exponent, rounding noise shown as 0."""
    if not math.isfinite(value):
        return "\u2014" if math.isnan(value) else ("unbounded" if value > 0 else "-unbounded")
    if abs(value) < 1e-9:
        return "0"
    if abs(value) >= 10**digits:
        return f"{value:,.0f}"
    text = f"{value:.{digits}g}"
    if "e" in text:
        text = f"{value:.6f}".rstrip("0").rstrip(".")
    return text


def render_report(title: str, header: dict[str, str], sections: list[Section]) -> str:
    """The whole report as one HTML string. ``header`` holds version, command, input digest, configuration."""
    env = Environment(loader=PackageLoader("tofnav_cli", "report/templates"), autoescape=select_autoescape(["html"]))
    env.filters["cell"] = format_cell
    shown = {key.replace("_", " "): value for key, value in header.items() if key != "configuration"}
    if "configuration" in header:
        shown["configuration"] = header["configuration"]
    return env.get_template("report.html").render(title=title, header=shown, sections=sections)
