#!/usr/bin/env python3
"""Render a study's report.html in headless Chromium and save a full-page screenshot.

Not a test (it needs a browser): a way to look at the report as a reader will.  Uses Debian's
``chromium`` (``apt-get install -y chromium``), or ``chromium-browser``/``google-chrome`` if
that is what the machine has, with a fresh profile, no network services and no GPU.

    python scripts/screenshot_report.py aeroassist-study/report.html --out report.png
    python scripts/screenshot_report.py aeroassist-study/report.html --sections

The page is tall: a screenshot is one window (``--width`` x ``--height`` CSS pixels) from the top,
or, with ``--sections``, one per ``<section id=...>`` of the report, written as
``<out stem>_<id>.png`` (a temporary copy of the page shows that section alone).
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


def section_ids(html: Path) -> list[str]:
    """The ids of the report's sections, in page order."""
    import re

    return re.findall(r"<section id='([^']+)'>", html.read_text(encoding="utf-8"))


def only_section(html: Path, sid: str, folder: Path) -> Path:
    """A copy of the page (next to the original, so its links resolve) showing one section."""
    text = html.read_text(encoding="utf-8")
    style = (f"<style>nav, body > p, body > h1, section {{display:none}} "
             f"section[id='{sid}'] {{display:block}}</style></head>")
    p = folder / f".{html.stem}_{sid}.html"
    p.write_text(text.replace("</head>", style, 1), encoding="utf-8")
    return p


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path, help="the report.html to render")
    ap.add_argument("--out", type=Path, default=None,
                    help="the PNG to write (default: report.png next to the report)")
    ap.add_argument("--width", type=int, default=1280, help="window width, px (default 1280)")
    ap.add_argument("--height", type=int, default=2400,
                    help="window height, px: the screenshot's height (default 2400)")
    ap.add_argument("--sections", action="store_true",
                    help="also one screenshot from each section heading")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds (default 120)")
    args = ap.parse_args(argv)
    if not args.report.is_file():
        raise SystemExit(f"{args.report}: no such file")
    out = args.out or args.report.with_name("report.png")
    screenshot(args.report, out, width=args.width, height=args.height, timeout=args.timeout)
    print(out)
    if args.sections:
        for sid in section_ids(args.report):
            page = only_section(args.report, sid, args.report.parent)
            try:
                p = out.with_name(f"{out.stem}_{sid}.png")
                screenshot(page, p, width=args.width, height=args.height,
                           timeout=args.timeout)
                print(p)
            finally:
                page.unlink()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
