"""Screenshots of the three shipped layouts (docs/view/*-layout.json) in Lichtblick, the open-source
fork of Foxglove Studio, with artuga's MCAP files open: docs/view/{capture,dataset,flights}-screenshot.png.

A maintainer tool, not part of the tests or CI. What it needs:

- Lichtblick's web build (MPL-2.0, github.com/Lichtblick-Suite/lichtblick; these were taken with
  1.10.8): in a checkout with its Git LFS files (the app's fonts are LFS files; without them the
  app stops at start-up on "A network error occurred"), with corepack's yarn (or
  ``@yarnpkg/cli-dist`` 3.6.3 run as ``YARN_IGNORE_PATH=1 node .../bin/yarn.js``),
  ``ELECTRON_SKIP_BINARY_DOWNLOAD=1 yarn install`` then ``yarn web:build:dev`` (or
  ``web:build:prod``); the app is the folder ``web/.webpack``.
- playwright and Pillow for Python (``pip install playwright pillow``) and a Chromium: ``playwright install
  chromium``, or a system one given with ``--chromium /usr/bin/chromium``.
- The MCAP files, made as docs/view.md#layouts describes.

    python docs/view/screenshots.py --app LICHTBLICK/web/.webpack --chromium /usr/bin/chromium \\
        --capture capture.mcap --dataset dataset.mcap --flights flights.mcap --out docs/view

The shipped layouts are in the Foxglove SDK's layout format (``foxglove.layouts``: a ``content``
tree of splits and panels); Lichtblick reads its own (``configById`` and a binary mosaic tree), so
each layout is converted here (``lichtblick_layout``) with the same panels, topics and settings.
The app is served with the MCAP files from one local HTTP server on 127.0.0.1 (the remote-file
source needs HTTP range requests); the layout goes in as the app's default layout (its
``LICHTBLICK_SUITE_DEFAULT_LAYOUT`` placeholder in index.html), in a fresh browser profile, and
the file opens from the URL (``?ds=remote-file&ds.url=...&time=...``).

``--write-layouts`` only writes the converted layouts, docs/view/NAME-layout-lichtblick.json, for
Lichtblick's *Layouts*, *Import from file*.
"""

from __future__ import annotations

import argparse
import json
import re
import threading
import time
from datetime import UTC, datetime
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, urlparse

HERE = Path(__file__).resolve().parent
VIEWS = ("capture", "dataset", "flights")
PLACEHOLDER = "/*LICHTBLICK_SUITE_DEFAULT_LAYOUT_PLACEHOLDER*/"
PANEL_TYPES = {"ThreeDee": "3D"}  # the SDK's panel names that Lichtblick spells otherwise
PLOT_DEFAULTS = {"showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
                 "legendDisplay": "floating", "showPlotValuesInLegend": False, "isSynced": True,
                 "xAxisVal": "timestamp", "sidebarDimension": 240}


def lichtblick_layout(sdk: dict) -> dict:
    """A Foxglove SDK layout (``{"version": 1, "content": ...}``) as Lichtblick's LayoutData.

    An n-way split becomes nested two-way splits with the same proportions; a panel's title goes in
    its config (``foxglovePanelTitle``); a plot's series get Lichtblick's defaults (log time)."""
    config_by_id: dict[str, dict] = {}

    def panel(node: dict) -> str:
        kind = PANEL_TYPES.get(node["panelType"], node["panelType"])
        config = json.loads(json.dumps(node.get("config", {})))
        if node.get("title"):
            config["foxglovePanelTitle"] = node["title"]
        if kind == "Plot":
            config = {**PLOT_DEFAULTS, **config, "paths": [
                {"timestampMethod": "receiveTime", "enabled": True, **p} for p in config.get("paths", [])]}
        pid = f"{kind}!artuga{len(config_by_id)}"
        config_by_id[pid] = config
        return pid

    def mosaic(node: dict):
        if node["type"] == "panel":
            return panel(node)
        items = node["items"]
        if len(items) == 1:
            return mosaic(items[0]["content"])
        head, rest = items[0], items[1:]
        total = sum(i["proportion"] for i in items)
        first = mosaic(head["content"])
        second = mosaic({"type": "split", "direction": node["direction"], "items": rest})
        return {"direction": node["direction"], "first": first, "second": second,
                "splitPercentage": 100.0 * head["proportion"] / total}

    layout = mosaic(sdk["content"])
    return {"configById": config_by_id, "layout": layout, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0}}


def write_layout(name: str, out: Path) -> Path:
    """The shipped layout ``name`` converted, as OUT/NAME-layout-lichtblick.json (indented, final newline)."""
    sdk = json.loads((HERE / f"{name}-layout.json").read_text(encoding="utf-8"))
    path = out / f"{name}-layout-lichtblick.json"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(lichtblick_layout(sdk), indent=2) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path


class _Handler(SimpleHTTPRequestHandler):
    """The app folder, index.html with the layout of ``?layout=NAME`` as its default layout, and the
    MCAP files under /data/NAME.mcap with HTTP range requests."""

    layouts: dict[str, dict] = {}
    files: dict[str, Path] = {}

    def log_message(self, *args) -> None:  # quiet
        pass

    def end_headers(self) -> None:
        self.send_header("Accept-Ranges", "bytes")
        self.send_header("Cache-Control", "no-store")
        super().end_headers()

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        url = urlparse(self.path)
        if url.path in ("/", "/index.html"):
            name = parse_qs(url.query).get("layout", [""])[0]
            html = (Path(self.directory) / "index.html").read_text(encoding="utf-8")
            body = html.replace(PLACEHOLDER, json.dumps(self.layouts.get(name, {}))).encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)
            return
        if url.path.startswith("/data/") and url.path[6:] in self.files:
            self._send_file(self.files[url.path[6:]])
            return
        super().do_GET()

    def _send_file(self, path: Path) -> None:
        size = path.stat().st_size
        start, end = 0, size - 1
        match = re.fullmatch(r"bytes=(\d*)-(\d*)", self.headers.get("Range", ""))
        if match:
            start = int(match[1]) if match[1] else max(0, size - int(match[2]))
            end = min(int(match[2]), size - 1) if match[1] and match[2] else end
        self.send_response(206 if match else 200)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(end - start + 1))
        if match:
            self.send_header("Content-Range", f"bytes {start}-{end}/{size}")
        self.end_headers()
        with open(path, "rb") as f:
            f.seek(start)
            left = end - start + 1
            try:
                while left > 0:
                    chunk = f.read(min(left, 1 << 20))
                    self.wfile.write(chunk)
                    left -= len(chunk)
            except (BrokenPipeError, ConnectionResetError):  # the app cancels its first GET
                pass


def serve(app: Path, files: dict[str, Path], layouts: dict[str, dict]) -> ThreadingHTTPServer:
    """Start the server on a free loopback port, in a daemon thread."""
    handler = type("Handler", (_Handler,), {"files": files, "layouts": layouts})
    server = ThreadingHTTPServer(("127.0.0.1", 0), partial(handler, directory=str(app)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def rfc3339(seconds: float) -> str:
    """A log time in seconds as the app's ``time=`` parameter (UTC, milliseconds)."""
    stamp = datetime.fromtimestamp(seconds, tz=UTC)
    return stamp.strftime("%Y-%m-%dT%H:%M:%S.") + f"{stamp.microsecond // 1000:03d}Z"


def shoot(browser, base: str, name: str, at_s: float, out: Path, size: tuple[int, int], settle_s: float) -> Path:
    """Open the view's file at ``at_s`` with its layout in a fresh profile, wait, and screenshot."""
    context = browser.new_context(viewport={"width": size[0], "height": size[1]}, color_scheme="dark")
    page = context.new_page()
    url = (f"{base}/?layout={name}&openIn=web&ds=remote-file&ds.url={base}/data/{name}.mcap"
           f"&time={rfc3339(at_s)}")
    page.goto(url)
    page.wait_for_selector(".mosaic-foxglove-theme", timeout=120_000)
    close = page.locator("[data-testid='sidebar-close-left']")
    if close.count():
        close.first.click()
    time.sleep(settle_s)
    path = out / f"{name}-screenshot.png"
    page.screenshot(path=str(path))
    context.close()
    return shrink(path)


def shrink(path: Path, colours: int = 256) -> Path:
    """Rewrite the PNG with a palette of ``colours`` (Pillow), a third of its size or less."""
    from PIL import Image

    with Image.open(path) as image:
        small = image.convert("RGB").quantize(colours, method=Image.Quantize.MEDIANCUT)
    small.save(path, optimize=True)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--app", type=Path, help="Lichtblick's web build (web/.webpack)")
    parser.add_argument("--chromium", help="a Chromium executable (default: playwright's)")
    for name in VIEWS:
        parser.add_argument(f"--{name}", type=Path, help=f"the {name} MCAP file")
        parser.add_argument(f"--{name}-at", type=float, default=0.1, help="log time to show, seconds")
    parser.add_argument("--out", type=Path, default=HERE)
    parser.add_argument("--size", default="1600x1000", help="viewport WxH")
    parser.add_argument("--settle", type=float, default=15.0, help="seconds to let the panels draw")
    parser.add_argument("--write-layouts", action="store_true",
                        help="only write the layouts in Lichtblick's format, OUT/NAME-layout-lichtblick.json")
    args = parser.parse_args(argv)
    if args.write_layouts:
        for name in VIEWS:
            print(write_layout(name, args.out))
        return
    if args.app is None or not (args.app / "index.html").is_file():
        parser.error(f"--app {args.app}: not a Lichtblick web build (no index.html)")
    from playwright.sync_api import sync_playwright

    views = [n for n in VIEWS if getattr(args, n)]
    layouts = {n: lichtblick_layout(json.loads((HERE / f"{n}-layout.json").read_text(encoding="utf-8")))
               for n in views}
    server = serve(args.app, {f"{n}.mcap": getattr(args, n).resolve() for n in views}, layouts)
    base = f"http://127.0.0.1:{server.server_address[1]}"
    size = tuple(int(v) for v in args.size.split("x"))
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=args.chromium, args=["--use-gl=angle",
                                                                        "--use-angle=swiftshader"])
        for name in views:
            print(shoot(browser, base, name, getattr(args, f"{name}_at"), args.out, size, args.settle))
        browser.close()
    server.shutdown()


if __name__ == "__main__":
    main()
