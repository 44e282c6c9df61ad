import re

import numpy as np

from tofnav_cli.report.html import Link, Section, Table, format_cell, make_figure, new_figure, render_report


def test_cells_are_escaped_once_and_links_are_relative() -> None:
    rows = [[Link("run <1>.mcap", "run%201.mcap")], ["<b>&"], [0.123456]]
    page = render_report("t", {"input": "a<b"}, [Section("s", "", [Table("x", ["a"], rows)])])
    cells = re.findall(r"<td>.*?</td>", page)
    assert '<td><a href="run%201.mcap">run &lt;1&gt;.mcap</a></td>' in cells
    assert "<td>&lt;b&gt;&amp;</td>" in cells
    assert "<td>0.1235</td>" in cells
    assert not re.search(r'(src|href)="https?:', page)


def test_numbers_read_as_numbers() -> None:
    assert [format_cell(v) for v in (1.476e-12, -3e-13, 20000000.0, 0.000123, float("nan"), None, True)] == [
        "0",
        "0",
        "20,000,000",
        "0.000123",
        "\u2014",
        "\u2014",
        "yes",
    ]


def test_a_figure_carries_its_legend_and_colour_bars() -> None:
    fig = new_figure()
    ax = fig.add_subplot(111)
    image = ax.imshow(np.arange(4.0).reshape(2, 2))
    fig.colorbar(image, ax=ax, label="cost")
    ax.plot([0, 1], [0, 1], color="white", label="path")
    ax.plot([0, 1], [1, 0], color="tab:orange", label="plan")
    ax.legend()
    figure = make_figure(fig, "map")
    assert figure.legend == ("path", "plan") and figure.colorbars == ("cost",) and figure.unseen == ("path",)
    page = render_report("t", {}, [Section("s", figures=[figure])])
    assert 'alt="map; legend: path, plan; colour bar: cost"' in page and 'data-legend-unseen="path"' in page
