"""How wide vbisi's pages are in a real browser window (issue 24: "pages a user reads without squinting").

Opens each HTML page in headless Chromium at ``--window`` px (default 1280) and prints a Markdown
table: the document's ``scrollWidth`` against the window's ``clientWidth`` (wider: the page
scrolls sideways) and each table's width against its container's. Needs a ``chromium`` (or
``--browser``) on the PATH; nothing else.

    python benchmarks/page_width.py BATCH_DIR/report.html [more.html ...] [--window 1280]

A copy of each page with a small script that writes the widths into the DOM is opened with
``--dump-dom``; the page itself is not changed.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

SCRIPT = (
    '<script>window.addEventListener("load",function(){var d=document.createElement("pre");'
    'd.id="vbisi-widths";d.textContent="WIDTHS "+document.documentElement.scrollWidth+" "+'
    "document.documentElement.clientWidth+\" \"+Array.from(document.querySelectorAll('table'))"
    '.map(function(t){return t.scrollWidth+"/"+t.parentElement.clientWidth}).join(",");'
    "document.body.appendChild(d);});</script>"
)


def measure(page: Path, browser: str, window: int) -> tuple[int, int, list[str]]:
    """``(scrollWidth, clientWidth, ["table/container", ...])`` of ``page`` at ``window`` px."""
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "page.html"
        copy.write_text(page.read_text("utf-8").replace("</body>", SCRIPT + "</body>"), "utf-8")
        cmd = [
            browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
            "--disable-component-update", "--no-first-run", f"--user-data-dir={tmp}/profile",
            f"--window-size={window},1600", "--virtual-time-budget=3000", "--dump-dom", copy.as_uri(),
        ]  # fmt: skip
        dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    m = re.search(r"WIDTHS (\d+) (\d+) ([\d/,]*)", dom)
    if m is None:
        raise RuntimeError(f"{page}: the browser wrote no widths")
    return int(m.group(1)), int(m.group(2)), [t for t in m.group(3).split(",") if t]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("pages", nargs="+", type=Path)
    p.add_argument("--window", type=int, default=1280, help="window width, px")
    p.add_argument("--browser", default=shutil.which("chromium") or "chromium")
    args = p.parse_args(argv)
    print("| page | document px | window px | fits | tables (px / container px) |")
    print("|---|---|---|---|---|")
    for page in args.pages:
        scroll, client, tables = measure(page, args.browser, args.window)
        print(
            f"| {page} | {scroll} | {client} | {'yes' if scroll <= client else 'NO'} | {', '.join(tables)} |"
        )


if __name__ == "__main__":
    main()
