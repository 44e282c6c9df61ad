import re

from tofnav_cli.report.html import Link, Section, Table, render_report


def test_cells_are_escaped_once_and_links_are_relative() -> None:
    rows = [[Link("run <1>.mcap", "run%201.mcap")], ["<b>&"], [0.123456]]
    page = render_report("t", {"input": "a<b"}, [Section("s", "", [Table("x", ["a"], rows)])])
    cells = re.findall(r"<td>.*?</td>", page)
    assert '<td><a href="run%201.mcap">run &lt;1&gt;.mcap</a></td>' in cells
    assert "<td>&lt;b&gt;&amp;</td>" in cells
    assert "<td>0.1235</td>" in cells
    assert not re.search(r'(src|href)="https?:', page)
