"""Render an HTML report in headless Chromium and read back what a reader would see.

Chromium decodes every image and runs the page; a small script appended to a copy of the
page records, per <img>, whether it decoded and its size, and the DOM after that script is
returned together with a screenshot. The copy sits beside the original so that relative
links to figures resolve exactly as they do for a user.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from html.parser import HTMLParser
from pathlib import Path

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")

_PROBE = """
<script>
window.addEventListener('load', () => {
  for (const img of document.images) {
    img.setAttribute('data-decoded', img.complete && img.naturalWidth > 0 ? '1' : '0');
    img.setAttribute('data-natural', img.naturalWidth + 'x' + img.naturalHeight);
  }
  document.body.setAttribute('data-probed', '1');
});
</script>
"""


def chromium() -> str:
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    raise RuntimeError("no Chromium on PATH: `make system-deps` installs it (apt package chromium)")


def _flags(profile: Path) -> list[str]:
    return [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        "--virtual-time-budget=10000",
    ]


@dataclass(frozen=True)
class Image:
    src: str
    alt: str
    decoded: bool
    width: int
    height: int
    attrs: dict[str, str]


@dataclass(frozen=True)
class Rendered:
    dom: str
    text: str
    images: list[Image]
    screenshot: Path


class _Collector(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.images: list[Image] = []
        self.chunks: list[str] = []
        self._skip = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = {key: value or "" for key, value in attrs}
        if tag in ("script", "style"):
            self._skip += 1
        if tag == "img":
            width, _, height = values.get("data-natural", "0x0").partition("x")
            self.images.append(
                Image(
                    src=values.get("src", "")[:80],
                    alt=values.get("alt", ""),
                    decoded=values.get("data-decoded") == "1",
                    width=int(width or 0),
                    height=int(height or 0),
                    attrs=values,
                )
            )

    def handle_endtag(self, tag: str) -> None:
        if tag in ("script", "style") and self._skip:
            self._skip -= 1

    def handle_data(self, data: str) -> None:
        if not self._skip:
            self.chunks.append(data)


def render(page: Path, work: Path, *, width: int = 1280, height: int = 2400) -> Rendered:
    """Render `page`; `work` receives the Chromium profile and the screenshot."""
    binary = chromium()
    probe = page.with_name(f".render-{page.stem}.html")
    html = page.read_text(encoding="utf-8")
    at = html.lower().rfind("</body>")
    probe.write_text(html[:at] + _PROBE + html[at:] if at >= 0 else html + _PROBE, encoding="utf-8")
    try:
        work.mkdir(parents=True, exist_ok=True)
        shot = work / f"{page.stem}.png"
        dom = subprocess.run(
            [binary, *_flags(work / "profile-dom"), "--dump-dom", probe.as_uri()],
            capture_output=True,
            text=True,
            timeout=120,
            check=True,
        ).stdout
        subprocess.run(
            [
                binary,
                *_flags(work / "profile-shot"),
                f"--window-size={width},{height}",
                f"--screenshot={shot}",
                probe.as_uri(),
            ],
            capture_output=True,
            timeout=120,
            check=True,
        )
    finally:
        probe.unlink(missing_ok=True)
    if 'data-probed="1"' not in dom:
        raise AssertionError(f"{page}: the page never finished loading in Chromium")
    collector = _Collector()
    collector.feed(dom)
    text = " ".join(" ".join(collector.chunks).split())
    return Rendered(dom=dom, text=text, images=collector.images, screenshot=shot)
