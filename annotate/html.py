"""The small HTML toolkit of the review and statistics pages: one self-contained file, no server.

Images are embedded as base64 data URIs; styles and scripts are inline.
"""

from __future__ import annotations

import base64
import html

STYLE = """
body{font:14px/1.4 system-ui,sans-serif;margin:1.5em;color:#222;background:#fafafa}
h1{font-size:1.4em}h2{font-size:1.15em;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}
th{background:#eee}td:first-child,th:first-child{text-align:left}
.card{background:#fff;border:1px solid #ddd;border-radius:6px;margin:.8em 0;padding:.6em .8em}
.strip{position:relative;display:inline-block;line-height:0}.strip img{max-width:100%}
.box{position:absolute;border:2px solid #3f3;box-sizing:border-box;pointer-events:none}
.why{color:#a40;margin:.3em 0}.muted{color:#777}.status{font-weight:bold;padding:0 .4em;border-radius:3px}
.needs-review{background:#fd8}.auto-accepted{background:#bfb}.empty{background:#ddd}.reviewed{background:#bdf}
details>summary{cursor:pointer;font-weight:bold;margin:.8em 0}
input[type=number]{width:5.5em}figure{display:inline-block;margin:.5em}
"""


def esc(text: object) -> str:
    return html.escape(str(text), quote=True)


def data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def page(title: str, body: str, script: str = "") -> str:
    """A whole HTML5 document."""
    js = f"<script>{script}</script>" if script else ""
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{esc(title)}</title>"
            f"<style>{STYLE}</style></head><body>\n{body}\n{js}</body></html>\n")


def table(header: list[str], rows: list[list[object]]) -> str:
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"
