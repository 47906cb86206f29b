"""`artuga annotate review`: one self-contained HTML page to check the auto-annotation.

One card per frame: its visual, thermal (registered into the visual view) and LiDAR-in-visual
panels with the proposed box drawn over all three, the status, confidence, the sensors that
agree, what each sensor found and why the frame was flagged. Frames that need review come
first, lowest confidence first; auto-accepted and empty frames are folded away. Each card has
the person's decision (accept, reject = no marker, correct = this box); the page's button
downloads them as edits.csv for ``artuga annotate apply``. The panels come from
annotation_views/ (written by ``annotate auto``), so building the page only reads small
JPEGs; a frame without one is rendered from its sensor files.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from artuga.annotate.html import data_uri, esc, page
from artuga.annotate.records import BOX, VIEWS, open_annotated
from artuga.annotate.views import PANELS
from artuga.core.io import write_text_atomic

SECTIONS = (("needs-review", "Needs review", True), ("reviewed", "Reviewed", False),
            ("auto-accepted", "Auto-accepted", False), ("empty", "Empty (no marker in view)", False))

SCRIPT = """
function editsCsv(){
  const rows=["frame,decision,xmin,ymin,xmax,ymax"];
  document.querySelectorAll(".card").forEach(c=>{
    const d=c.querySelector("select").value; if(!d) return;
    const v=[...c.querySelectorAll("input")].map(i=>i.value);
    rows.push([c.dataset.frame,d].concat(d==="correct"?v:["","","",""]).join(","));
  });
  const a=document.createElement("a");
  a.href=URL.createObjectURL(new Blob([rows.join("\\n")+"\\n"],{type:"text/csv"}));
  a.download="edits.csv"; a.click();
}
"""


def _boxes_html(box: np.ndarray | None, width: int, height: int) -> str:
    if box is None or not np.isfinite(box).all():
        return ""
    x0, y0, x1, y1 = (float(v) for v in box)
    out = []
    for k in range(len(PANELS)):
        left = (k + x0 / width) / len(PANELS) * 100
        w = (x1 - x0) / width / len(PANELS) * 100
        out.append(f'<div class="box" style="left:{left:.3f}%;top:{y0 / height * 100:.3f}%;width:{w:.3f}%;'
                   f'height:{(y1 - y0) / height * 100:.3f}%"></div>')
    return "".join(out)


def card(row: dict[str, Any], strip: bytes, width: int, height: int) -> str:
    """One frame's card (the box in continuous visual pixels of a width x height image)."""
    box = np.array([row[c] for c in BOX], float) if row["objectness"] == 1 else None
    status = row["status"]
    why = "".join(f"<li>{esc(r)}</li>" for r in str(row["reason"]).split("; ") if r)
    sensors = "".join(f"<tr><td>{s}</td><td style='text-align:left'>{esc(row[s] or '-')}</td></tr>"
                      for s in PANELS)
    label = "positive" if row["objectness"] == 1 else "negative"
    conf = row["confidence"]
    values = [f"{v:.1f}" if np.isfinite(v) else "" for v in (box if box is not None else np.full(4, np.nan))]
    inputs = "".join(f'<input type="number" step="0.1" name="{c}" value="{v}" title="{c}">'
                     for c, v in zip(BOX, values, strict=True))
    decided = f" (decision: {esc(row['decision'])})" if row.get("decision") else ""
    spread = f"{row['spread_px']:.1f} px" if np.isfinite(row["spread_px"]) else "-"
    return (f'<div class="card" data-frame="{esc(row["frame"])}"><div><b>{esc(row["frame"])}</b> '
            f'<span class="status {esc(status)}">{esc(status)}</span>{decided} {label}, confidence '
            f'{conf:.2f}, agreeing: {esc(row["sensors"] or "none")}, spread {spread}, '
            f'{row["visible"]:.0%} of the marker in view</div>'
            f'<ul class="why">{why}</ul>'
            f'<div class="strip"><img alt="visual, thermal and LiDAR views of {esc(row["frame"])}" '
            f'src="{data_uri(strip, "image/jpeg")}">{_boxes_html(box, width, height)}</div>'
            f'<table>{sensors}</table>'
            f'<div>decision <select><option value="">(keep)</option><option>accept</option>'
            f'<option value="reject">reject (no marker)</option><option value="correct">correct box:</option>'
            f'</select> {inputs}</div></div>')


def _strip(root: Path, frame: str, calib) -> bytes:
    path = root / VIEWS / f"{frame}.jpg"
    if path.is_file():
        return path.read_bytes()
    from artuga.annotate.frame import read_frame
    from artuga.annotate.views import render_strip
    from artuga.datasets.capture import CaptureLayout

    d = read_frame(CaptureLayout(root), frame, calib, f"frame {frame}: ")
    return render_strip(d.visual, d.thermal, d.xyz, d.intensity, calib, None, frame)


def build_review(capture: str | Path, out: str | Path) -> dict[str, Any]:
    """Write the review page of ``capture`` to ``out``; returns counts per status."""
    root, rows, calib = open_annotated(capture)
    W, H = calib.visual.width, calib.visual.height
    parts = [f"<h1>Review of {esc(root.name)}</h1><p class='muted'>{esc(root.resolve())}: {len(rows)} frames. "
             "Panels: visual, thermal (registered into the visual view), LiDAR returns over the visual; the green "
             "box is the proposal. Choose a decision where the proposal is wrong or unsure, then "
             "<button onclick='editsCsv()'>download edits.csv</button> and run <code>artuga annotate apply "
             f"--capture {esc(root)} --edits edits.csv</code>.</p>"]
    counts = {}
    for status, title, open_ in SECTIONS:
        group = sorted((r for r in rows if r["status"] == status), key=lambda r: (r["confidence"], r["frame"]))
        counts[status] = len(group)
        if not group:
            continue
        cards = "".join(card(r, _strip(root, r["frame"], calib), W, H) for r in group)
        parts.append(f"<details{' open' if open_ else ''}><summary>{esc(title)}: {len(group)} frames, lowest "
                     f"confidence first</summary>{cards}</details>")
    write_text_atomic(out, page(f"artuga annotate review: {root.name}", "\n".join(parts), SCRIPT))
    return {"capture": str(root), "out": str(out), "frames": len(rows), **counts}
