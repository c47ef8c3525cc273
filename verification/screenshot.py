"""Headless-browser check of the report page: render ``index.html`` with Debian's chromium.

:func:`check` takes a screenshot (kept next to the page) and verifies

* every ``<img src>`` of the page is a file next to it and a valid PNG (signature, IHDR chunk with
  positive size, decodable by Pillow);
* the screenshot is a PNG of the requested size that is not blank: enough non-white pixels and
  enough coloured ones (the figures' lines), by pixel statistics.

This does not prove that chromium painted each image (that would need JavaScript on the page);
it checks that every image it was asked to paint is there and sound, and that the page painted.

    python -m verification.screenshot REPORT_DIR/index.html
"""
from __future__ import annotations

import html.parser
import pathlib
import shutil
import struct
import subprocess
import sys
import tempfile

WINDOW = (1280, 4000)
#: a page with text and figures: at least this fraction of pixels is not (near) white
MIN_INK = 0.01
#: and at least this fraction is clearly coloured (saturated), as the figures' lines are
MIN_COLOUR = 0.0005
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars")


def find_chromium() -> str | None:
    """Path of a chromium executable, or None."""
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


class _Images(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.src = []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.src.append(dict(attrs).get("src"))


def image_sources(page: pathlib.Path) -> list[str]:
    """The ``src`` of every ``<img>`` in the HTML file (in page order)."""
    p = _Images()
    p.feed(pathlib.Path(page).read_text(encoding="utf-8"))
    return p.src


def png_size(path: pathlib.Path) -> tuple[int, int] | None:
    """(width, height) of a valid PNG file (decoded in full by Pillow), else None."""
    try:
        data = pathlib.Path(path).read_bytes()
    except OSError:
        return None
    if len(data) < 33 or data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        return None
    w, h = struct.unpack(">II", data[16:24])
    if w == 0 or h == 0:
        return None
    try:
        from PIL import Image

        with Image.open(path) as im:
            im.load()
            if im.size != (w, h):
                return None
    except Exception:
        return None
    return int(w), int(h)


def pixel_statistics(path: pathlib.Path) -> dict:
    """Fractions of non-white ("ink") and of saturated ("colour") pixels, and the grey std."""
    import numpy as np
    from PIL import Image

    with Image.open(path) as im:
        a = np.asarray(im.convert("RGB"), dtype=float)
    grey = a.mean(axis=2)
    sat = a.max(axis=2) - a.min(axis=2)
    return {"ink": float(np.mean(grey < 200)), "colour": float(np.mean(sat > 80)),
            "grey_std": float(grey.std()), "size": [int(a.shape[1]), int(a.shape[0])]}


def render(page: pathlib.Path, png: pathlib.Path, browser: str, timeout: float = 120.0):
    """Screenshot of ``page`` into ``png`` by headless chromium; returns the CompletedProcess."""
    page, png = pathlib.Path(page).resolve(), pathlib.Path(png).resolve()
    with tempfile.TemporaryDirectory(prefix="vesicle-chromium-") as profile:
        cmd = [browser, *FLAGS, f"--user-data-dir={profile}", f"--screenshot={png}",
               f"--window-size={WINDOW[0]},{WINDOW[1]}", page.as_uri()]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def check(page, png, browser: str | None = None) -> dict:
    """Render ``page`` to ``png`` and check it (module doc). Returns a dict with status
    ("ok", "failed" or "skipped"), message (one line), images, screenshot statistics."""
    page, png = pathlib.Path(page), pathlib.Path(png)
    browser = browser or find_chromium()
    if browser is None:
        return {"status": "skipped", "message": "screenshot skipped: chromium not found"}
    problems = []
    images = []
    for src in image_sources(page):
        if not src or "://" in src or src.startswith("/"):
            problems.append(f"image {src!r} is not a relative link")
            continue
        size = png_size(page.parent / src)
        images.append({"src": src, "size": size})
        if size is None:
            problems.append(f"image {src} missing or not a valid PNG")
    if png.exists():
        png.unlink()
    try:
        proc = render(page, png, browser)
    except subprocess.TimeoutExpired:
        return {"status": "failed", "message": "screenshot failed: chromium timed out",
                "images": images}
    stats = None
    if png_size(png) is None:
        problems.append(f"chromium wrote no valid screenshot (exit {proc.returncode}: "
                        f"{proc.stderr.strip().splitlines()[-1:] or ''})")
    else:
        stats = pixel_statistics(png)
        if stats["size"] != list(WINDOW):
            problems.append(f"screenshot size {stats['size']} != {list(WINDOW)}")
        if stats["ink"] < MIN_INK or stats["colour"] < MIN_COLOUR:
            problems.append(f"screenshot looks blank (ink {stats['ink']:.4f}, colour "
                            f"{stats['colour']:.5f})")
    status = "failed" if problems else "ok"
    msg = (f"screenshot {png}: {len(images)} images, all valid PNG; page painted (ink "
           f"{stats['ink']:.3f}, colour {stats['colour']:.4f})" if not problems else
           "screenshot check failed: " + "; ".join(problems))
    return {"status": status, "message": msg, "images": images, "statistics": stats,
            "screenshot": str(png), "browser": browser}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    page = pathlib.Path(argv[0] if argv else "verification-report/index.html")
    res = check(page, page.parent / "screenshot.png")
    print(res["message"])
    return 0 if res["status"] != "failed" else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
