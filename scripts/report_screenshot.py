"""Screenshot a report's index.html in headless Chromium and check that the page rendered.

Run: .venv/bin/python scripts/report_screenshot.py REPORT_DIR [--out PNG] [--chromium PATH]

Loads REPORT_DIR/index.html (file://, no network) at a 1200-pixel-wide window, writes the screenshot
(default REPORT_DIR/screenshot.png) and checks it: the PNG exists, has the window's size, is not blank
(more than one colour) and has text near the top (dark pixels where the title is). Exit 0 when all
hold, 1 with the reason otherwise, 2 when no Chromium is found. Used by tests/test_report_screenshot.py.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["screenshot", "check_screenshot", "main"]

WIDTH, HEIGHT = 1200, 2400
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-extensions", "--disable-sync", "--no-first-run", "--hide-scrollbars",
         "--disable-dev-shm-usage")


def find_chromium(explicit: str | None = None) -> str | None:
    for candidate in ([explicit] if explicit else []) + ["chromium", "chromium-browser", "google-chrome"]:
        path = shutil.which(candidate) if candidate else None
        if path:
            return path
    return None


def screenshot(page: Path, out: Path, chromium: str, timeout: float = 120.0) -> None:
    """Chromium's screenshot of ``page`` into ``out`` (a fresh profile in a temporary folder)."""
    with tempfile.TemporaryDirectory(prefix="eyecosim-chromium-") as profile:
        command = [chromium, *FLAGS, f"--user-data-dir={profile}", f"--window-size={WIDTH},{HEIGHT}",
                   f"--screenshot={out}", page.resolve().as_uri()]
        subprocess.run(command, check=True, capture_output=True, timeout=timeout)


def check_screenshot(png: Path) -> list[str]:
    """What is wrong with the screenshot ``png`` (empty: it shows a rendered page)."""
    from matplotlib.image import imread

    if not png.is_file():
        return [f"{png}: no screenshot written"]
    image = imread(png)[..., :3]
    problems = []
    if image.shape[:2] != (HEIGHT, WIDTH):
        problems.append(f"{png}: {image.shape[1]}x{image.shape[0]} pixels, expected {WIDTH}x{HEIGHT}")
    if float(image.std()) == 0.0:
        problems.append(f"{png}: blank (one colour)")
    top = image[: HEIGHT // 20]
    if not (top.mean(axis=2) < 0.3).any():
        problems.append(f"{png}: no dark pixels (text) in the top {HEIGHT // 20} rows, where the title is")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report_dir", type=Path)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--chromium", default=None)
    args = parser.parse_args(argv)
    page = args.report_dir / "index.html"
    if not page.is_file():
        print(f"report_screenshot: {page} does not exist", file=sys.stderr)
        return 1
    chromium = find_chromium(args.chromium)
    if chromium is None:
        print("report_screenshot: no chromium found (give --chromium PATH)", file=sys.stderr)
        return 2
    out = args.out or args.report_dir / "screenshot.png"
    try:
        screenshot(page, out, chromium)
    except (OSError, subprocess.SubprocessError) as exc:
        print(f"report_screenshot: chromium failed on {page}: {exc}", file=sys.stderr)
        return 1
    problems = check_screenshot(out)
    for problem in problems:
        print(f"report_screenshot: {problem}", file=sys.stderr)
    if not problems:
        print(f"report_screenshot: {out} ok")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
