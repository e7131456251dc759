"""End to end: the gallery's comparison page (table1.html) in a real headless Chromium (Debian's).

The page is opened from a file with every request that is not that file refused, so it is shown to need
nothing else. `python -m tests.e2e.test_gallery docs/gallery` takes the gallery's screenshots (the
files gallery.SCREENSHOTS names) with the same browser, from the page `make gallery` wrote there.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, FloatRect, Page, Route, ViewportSize

from asymface import gallery
from asymface.core.samples import TABLE1_SAMPLES

from .test_editor import WAIT_MS, chromium

pytestmark = pytest.mark.e2e

#: Wide enough for the page's three columns of pairs (its body is at most 1000 px).
VIEWPORT: ViewportSize = {"width": 1000, "height": 800}


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with chromium() as b:
        yield b


def open_page(browser: Browser, html: Path, scale: float = 1.0) -> tuple[Page, list[str]]:
    """The page in a fresh context, every other request refused; returns it and what it reported."""
    context = browser.new_context(viewport=VIEWPORT, device_scale_factor=scale)
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    messages: list[str] = []
    own = html.resolve().as_uri()

    def refuse(route: Route) -> None:
        if route.request.url == own:
            route.continue_()
        else:
            messages.append(f"request for {route.request.url}")
            route.abort()

    page.route("**/*", refuse)
    page.on("console", lambda m: messages.append(f"console {m.type}: {m.text}"))
    page.on("pageerror", lambda exc: messages.append(f"page error: {exc}"))
    page.goto(own, timeout=WAIT_MS)
    return page, messages


def test_the_page_draws_every_table1_pair_and_every_pole_with_nothing_but_itself(
    browser: Browser, tmp_path: Path
) -> None:
    gallery.main(tmp_path)
    page, messages = open_page(browser, tmp_path / "table1.html")
    try:
        figures = page.locator("figure")
        assert figures.count() == len(TABLE1_SAMPLES) + 12
        for i, sample in enumerate(TABLE1_SAMPLES):
            figure = figures.nth(i)
            assert figure.locator("figcaption").inner_text() == sample.name
            for tag in ("table1", "model"):
                face = figure.locator(f"#{gallery.slug(sample.name)}-{tag}-cell svg")
                box = face.bounding_box()
                assert box is not None and box["width"] == pytest.approx(128, abs=1)
                # The face is really drawn: its mouth corners have a size on screen, inside the face's box.
                corner = face.locator(f"[id='{gallery.slug(sample.name)}-{tag}-mouth-corner-left']").bounding_box()
                assert corner is not None and corner["width"] > 0
                assert box["x"] < corner["x"] < box["x"] + box["width"]
                assert box["y"] < corner["y"] < box["y"] + box["height"]
        assert page.locator("table tr").count() == 1 + 2 * len(TABLE1_SAMPLES)
        assert messages == []
    finally:
        page.context.close()


def save_screenshots(out_dir: Path) -> list[Path]:
    """The gallery's screenshots of `out_dir`/table1.html, one per gallery.SCREENSHOTS, at 1x."""
    written = []
    with chromium() as browser:
        page, messages = open_page(browser, out_dir / "table1.html")
        # The pictures show the faces and their names: the VAD line under each pair is left out (smaller files).
        page.add_style_tag(content=".vad{display:none}")
        figures = page.locator("figure")
        for shot in gallery.SCREENSHOTS:
            first = figures.nth(shot.first).bounding_box()
            last = figures.nth(shot.first + shot.count - 1).bounding_box()
            assert first is not None and last is not None
            clip: FloatRect = {
                "x": first["x"],
                "y": first["y"],
                "width": last["x"] + last["width"] - first["x"],
                "height": last["y"] + last["height"] - first["y"],
            }
            path = out_dir / shot.name
            page.screenshot(path=str(path), clip=clip, full_page=True)
            written.append(path)
        page.context.close()
        assert messages == [], messages
    return written


if __name__ == "__main__":
    for written_path in save_screenshots(Path(sys.argv[1])):
        print(written_path, written_path.stat().st_size)
