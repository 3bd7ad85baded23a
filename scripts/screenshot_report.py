#!/usr/bin/env python3
"""Render a study's report.html in headless Chromium and save a full-page screenshot.

Not a test (it needs a browser): a way to look at the report as a reader will.  Uses Debian's
``chromium`` (``apt-get install -y chromium``), or ``chromium-browser``/``google-chrome`` if
that is what the machine has, with a fresh profile, no network services and no GPU.

    python scripts/screenshot_report.py aeroassist-study/report.html --out report.png
    python scripts/screenshot_report.py aeroassist-study/report.html --height 20000

The page is tall; ``--height`` is the window height in CSS pixels (the screenshot is that tall;
``--split N`` cuts it into pieces of N pixels for viewing).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    raise SystemExit("no Chromium found: install it with 'apt-get install -y chromium'")


def screenshot(html: Path, out: Path, *, width: int, height: int, timeout: float) -> Path:
    browser = find_browser()
    url = html.resolve().as_uri()
    with tempfile.TemporaryDirectory(prefix="aeroassist-chromium-") as profile:
        cmd = [
            browser, "--headless", "--no-sandbox", "--disable-gpu",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--no-first-run", "--no-default-browser-check", "--hide-scrollbars",
            "--disable-extensions", "--mute-audio", f"--user-data-dir={profile}",
            f"--window-size={width},{height}", f"--screenshot={out.resolve()}", url,
        ]
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if run.returncode != 0 or not out.exists():
        sys.stderr.write(run.stderr)
        raise SystemExit(f"chromium failed (exit status {run.returncode})")
    return out


def split(png: Path, piece: int) -> list[Path]:
    """Cut a tall screenshot into pieces ``piece`` pixels high (for an image viewer)."""
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    parts = []
    for k, top in enumerate(range(0, img.shape[0], piece)):
        p = png.with_name(f"{png.stem}_{k + 1:02d}.png")
        mpimg.imsave(p, img[top: top + piece])
        parts.append(p)
    return parts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path, help="the report.html to render")
    ap.add_argument("--out", type=Path, default=None,
                    help="the PNG to write (default: report.png next to the report)")
    ap.add_argument("--width", type=int, default=1280, help="window width, px (default 1280)")
    ap.add_argument("--height", type=int, default=2400,
                    help="window height, px: the screenshot's height (default 2400)")
    ap.add_argument("--split", type=int, default=0, metavar="PX",
                    help="also cut the screenshot into pieces PX high")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds (default 120)")
    args = ap.parse_args(argv)
    if not args.report.is_file():
        raise SystemExit(f"{args.report}: no such file")
    out = args.out or args.report.with_name("report.png")
    screenshot(args.report, out, width=args.width, height=args.height, timeout=args.timeout)
    print(out)
    if args.split:
        for p in split(out, args.split):
            print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
