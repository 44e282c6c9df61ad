"""What a reader of a rendered report sees, checked the same way for every report (tests/browser.py)."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

from tests.browser import Image, Rendered, render

# a raw identifier: lower-case words joined by underscores (mean_curvature_1pm, lethal_cells_seen)
SNAKE = re.compile(r"\b[a-z][a-z0-9]*(?:_[a-z0-9]+)+\b")
NOT_A_NUMBER = re.compile(r"\b(?:nan|inf|infinity)\b", re.IGNORECASE)


class _Cells(HTMLParser):
    """The text of each table cell, per table, with the table's heading (the <h3> before it)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tables: list[tuple[str, list[str]]] = []
        self._heading = ""
        self._in: str | None = None
        self._text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "h3":
            self._in, self._text = "h3", []
        elif tag == "table":
            self.tables.append((self._heading, []))
        elif tag in ("td", "th"):
            self._in, self._text = "cell", []

    def handle_endtag(self, tag: str) -> None:
        if tag == "h3" and self._in == "h3":
            self._heading, self._in = "".join(self._text).strip(), None
        elif tag in ("td", "th") and self._in == "cell":
            self.tables[-1][1].append("".join(self._text).strip())
            self._in = None

    def handle_data(self, data: str) -> None:
        if self._in:
            self._text.append(data)


def table_cells(rendered: Rendered) -> list[tuple[str, list[str]]]:
    """(heading, cells) of every table of the rendered page."""
    parser = _Cells()
    parser.feed(rendered.dom)
    return parser.tables


def check_page(page: Path, work: Path, *, keys_allowed: tuple[str, ...] = (), figures: bool = True) -> Rendered:
    """Render ``page`` and assert what every report owes its reader: each image decodes (and there is
    one, unless ``figures`` is False), no legend entry is drawn in its legend's background colour,
    neither the visible text nor any table holds a NaN or an infinity, and no table but those titled
    in ``keys_allowed`` shows a raw snake_case key."""
    rendered = render(page, work)
    assert rendered.images or not figures, f"{page}: no figure"
    for image in rendered.images:
        assert image.decoded and image.width > 50 and image.height > 50, f"{page}: {image.alt!r} did not decode"
        assert "data-legend-unseen" not in image.attrs, f"{image.alt!r}: {image.attrs['data-legend-unseen']} unseen"
    assert not NOT_A_NUMBER.search(rendered.text), NOT_A_NUMBER.search(rendered.text)
    for heading, cells in table_cells(rendered):
        if heading in keys_allowed:
            continue
        keys = [cell for cell in cells if SNAKE.fullmatch(cell)]
        assert not keys, f"table {heading!r} shows raw keys {keys}"
    return rendered


def figure(rendered: Rendered, title: str) -> Image:
    """The first image whose alt text (its title, legend and colour bars) holds ``title``."""
    found = [image for image in rendered.images if title in image.alt]
    assert found, f"no figure {title!r} among {[i.alt for i in rendered.images]}"
    return found[0]


def legend(image: Image) -> list[str]:
    return [entry for entry in image.attrs.get("data-legend", "").split(" | ") if entry]


def colour_bars(image: Image) -> list[str]:
    return [entry for entry in image.attrs.get("data-colorbar", "").split(" | ") if entry]
