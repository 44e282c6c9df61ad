"""Self-contained HTML reports: figures embedded as PNG data URIs, no external resource, opens offline."""

from __future__ import annotations

import base64
import io
from dataclasses import dataclass, field
from typing import Any

from jinja2 import Environment, PackageLoader, select_autoescape


@dataclass
class Figure:
    title: str
    png: bytes
    caption: str = ""
    legend: list[str] = field(default_factory=list)  # legend entries drawn in the figure
    colorbars: list[str] = field(default_factory=list)  # labels of its colour bars

    @property
    def data_uri(self) -> str:
        return "data:image/png;base64," + base64.b64encode(self.png).decode("ascii")

    @property
    def alt(self) -> str:
        """The image's alternative text: the title, and the legend and colour bars the image shows."""
        parts = [self.title]
        if self.legend:
            parts.append("legend: " + ", ".join(self.legend))
        if self.colorbars:
            parts.append("colour bar: " + ", ".join(self.colorbars))
        return "; ".join(parts)


def legend_and_colorbars(fig: Any) -> tuple[list[str], list[str]]:
    """The legend entries and colour-bar labels of a matplotlib figure, read from its artists, so that a
    reader of the HTML (and a test) can check what the picture shows."""
    legend: list[str] = []
    colorbars: list[str] = []
    for leg in [ax.get_legend() for ax in fig.axes] + list(fig.legends):
        if leg is not None:
            legend += [t.get_text() for t in leg.get_texts()]
    for ax in fig.axes:
        if getattr(ax, "_colorbar", None) is not None:
            colorbars.append(ax.get_ylabel() or ax.get_xlabel() or "(no label)")
    return legend, colorbars


def matplotlib_figure(title: str, fig: Any, caption: str = "", dpi: int = 110) -> Figure:
    """A report figure from a matplotlib figure (closed): its PNG, and its legend and colour bars."""
    legend, colorbars = legend_and_colorbars(fig)
    return Figure(title, figure_png(fig, dpi), caption, legend, colorbars)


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
