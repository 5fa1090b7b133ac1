"""Open ``report.html`` in a headless Chromium: layout checks and screenshots.

:func:`check_report` loads the report at several window widths (1024, 1280 and 1920 px
by default) and measures what a reader would see: whether the page scrolls sideways
(``document.documentElement.scrollWidth`` against ``window.innerWidth``) and whether every
``<img>`` loaded (``complete`` and ``naturalWidth > 0``). It saves a full-page screenshot
per width beside the report (``report_1280.png``...). Needs the ``playwright`` package
(``pip install 'wipservo[report]'``) and a Chromium binary: ``$WIPSERVO_CHROMIUM``, else
``/usr/bin/chromium`` (Debian's ``chromium`` package), else ``chromium`` on the ``PATH``;
playwright's own browser download is not used.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from .._atomic import atomic_path
from ..errors import InputFileError

__all__ = ["chromium_path", "check_report", "PageCheck", "WIDTHS", "CHROMIUM_ARGS"]

#: Window widths [px] the report must read well at.
WIDTHS = (1024, 1280, 1920)
#: Chromium flags: headless, no sandbox (containers), nothing fetched from the network.
CHROMIUM_ARGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync")


@dataclass(frozen=True)
class PageCheck:
    """What the page looks like at one window width.

    Attributes
    ----------
    width : int
        Window width [px] (``window.innerWidth``).
    scroll_width : int
        ``document.documentElement.scrollWidth`` [px]; equal to ``width`` when the page
        does not scroll sideways.
    images : tuple of (str, bool, int, int)
        Every ``<img>``: source, ``complete``, ``naturalWidth`` and rendered width [px].
    overflowing : tuple of str
        Elements whose right edge passes the window (tag, id or class), for the message.
    screenshot : str or None
        The saved full-page screenshot.
    """

    width: int
    scroll_width: int
    images: tuple[tuple[str, bool, int, int], ...]
    overflowing: tuple[str, ...]
    screenshot: str | None

    @property
    def ok(self) -> bool:
        """No sideways scrolling and every image loaded."""
        return self.scroll_width == self.width and all(
            c and nw > 0 for _, c, nw, _ in self.images)


def chromium_path() -> str | None:
    """The Chromium executable (module docstring), or ``None`` when none is found."""
    env = os.environ.get("WIPSERVO_CHROMIUM")
    if env:
        return env
    if os.path.exists("/usr/bin/chromium"):
        return "/usr/bin/chromium"
    return shutil.which("chromium") or shutil.which("chromium-browser")


_MEASURE = """() => {
  const w = window.innerWidth;
  const imgs = Array.from(document.images).map(
      i => [i.getAttribute('src'), i.complete, i.naturalWidth, Math.round(i.width)]);
  const over = [];
  for (const e of document.body.querySelectorAll('*')) {
    const r = e.getBoundingClientRect();
    if (r.right > w + 0.5 && over.length < 10)
      over.push(e.tagName.toLowerCase() + (e.id ? '#' + e.id : '')
                + (e.className ? '.' + e.className : ''));
  }
  return [w, document.documentElement.scrollWidth, imgs, over];
}"""


def check_report(html: str | Path, widths: Sequence[int] = WIDTHS, *,
                 screenshots: bool = True, height: int = 900) -> list[PageCheck]:
    """Load ``html`` in headless Chromium at each width; measure it and screenshot it.

    Parameters
    ----------
    html : path
        The report (``report.html``); its figures are loaded from its folder.
    widths : sequence of int
        Window widths [px].
    screenshots : bool
        Save ``report_<width>.png`` (full page) beside the report.
    height : int
        Window height [px].

    Returns
    -------
    list of PageCheck
        One per width, in order.

    Raises
    ------
    MissingDependencyError
        Without playwright (``pip install 'wipservo[report]'``).
    FileNotFoundError
        Without a Chromium binary (``apt-get install chromium``) or the report.
    """
    from .._optional import require

    sync_api = require("playwright.sync_api", "the report check (wipservo.experiments."
                       "report_check)")
    path = Path(html).resolve()
    if not path.is_file():
        raise InputFileError(f"{str(path)!r}: no such report")
    exe = chromium_path()
    if exe is None or not os.path.exists(exe):
        raise InputFileError("no Chromium found (set $WIPSERVO_CHROMIUM, or install "
                                "Debian's chromium: apt-get install chromium)")
    out: list[PageCheck] = []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=list(CHROMIUM_ARGS),
                                     headless=True)
        try:
            for w in widths:
                page = browser.new_page(viewport={"width": int(w), "height": int(height)})
                page.goto(path.as_uri(), wait_until="load")
                inner, scroll, imgs, over = page.evaluate(_MEASURE)
                shot = None
                if screenshots:
                    target = path.parent / f"{path.stem}_{int(w)}.png"
                    with atomic_path(target) as tmp:
                        page.screenshot(path=str(tmp), full_page=True, type="png")
                    shot = str(target)
                page.close()
                out.append(PageCheck(int(inner), int(scroll),
                                     tuple((str(s), bool(c), int(nw), int(rw))
                                           for s, c, nw, rw in imgs),
                                     tuple(over), shot))
        finally:
            browser.close()
    return out
