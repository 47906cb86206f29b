"""report.html: one self-contained page summarising a pipeline folder.

It is rebuilt from the files the stages wrote (pipeline.json, figures, results.csv,
the eval tables), so `artuga report DIR` works after any partial or resumed run.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from artuga.core.errors import DataError
from artuga.core.io import write_text_atomic

SECTIONS = [
    ("Simulated capture", ["figures/synth_preview.png"], []),
    ("Fused dataset", ["figures/fuse_preview.png"], []),
    ("Augmentation", ["figures/augment_preview.png"], []),
    ("Training", ["run/results.png", "run/*.png"], ["run/results.csv"]),
    ("Evaluation (held-out capture)", ["eval/*.png"], ["eval/*.md"]),
    ("Modality failure (Table II)", ["eval_ablation/*.png"], ["eval_ablation/*.md"]),
    ("Weather (Table III)", ["eval_weather/*.png"], ["eval_weather/*.md"]),
    ("Lander training (episode return)", ["lander_return.png"], []),
    ("Lander in simulation, no wind", ["land_sim/trajectories.png"], []),
    ("Lander in simulation, 4 m/s wind", ["land_sim_wind/trajectories.png"], []),
    ("Lander with perception in the loop (the pipeline's ViTAL)", ["land_perception/trajectories.png"], []),
]
LANDER_RUNS = [("no wind", "land_sim"), ("4 m/s wind", "land_sim_wind"), ("perception", "land_perception")]
LANDER_KEYS = ["trials", "success_rate", "mean_deviation_m", "p95_deviation_m", "max_deviation_m", "mean_steps",
               "mean_flight_time_s"]


def _lander_table(out: Path) -> str:
    """One row per lander simulation folder (its sim.json, docs/formats.md#json)."""
    rows = []
    for label, folder in LANDER_RUNS:
        p = out / folder / "sim.json"
        if p.exists():
            d = json.loads(p.read_text(encoding="utf-8"))
            rows.append([label] + [f"{d[k]:.3f}" if isinstance(d.get(k), float) else str(d.get(k, ""))
                                   for k in LANDER_KEYS])
    if not rows:
        return ""
    return "<h2>Lander</h2>" + _md_table("\n".join("|" + "|".join(r) + "|" for r in [["run", *LANDER_KEYS], *rows]))

CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}
th{background:#f3f3f3}img{max-width:100%;border:1px solid #ddd;margin:.3em 0}code{background:#f5f5f5}
.failed{color:#b00}.done{color:#070}"""


def _img(path: Path) -> str:
    """An <img> with the figure embedded (large PNGs re-encoded as JPEG to keep the page small)."""
    raw, mime = path.read_bytes(), "image/png"
    if len(raw) > 150_000:
        import cv2
        import numpy as np

        img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
        ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 85]) if img is not None else (False, None)
        if ok:
            raw, mime = jpg.tobytes(), "image/jpeg"
    data = base64.b64encode(raw).decode("ascii")
    return f'<figure><img alt="{html.escape(path.name)}" src="data:{mime};base64,{data}">' \
           f"<figcaption>{html.escape(str(path.name))}</figcaption></figure>"


def _md_table(text: str) -> str:
    """Markdown pipe tables -> HTML; other lines become paragraphs."""
    out, rows = [], []

    def flush() -> None:
        if rows:
            head, *body = rows
            out.append("<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head) + "</tr>"
                       + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                                 for r in body) + "</table>")
            rows.clear()

    for line in text.splitlines():
        s = line.strip()
        if s.startswith("|"):
            cells = [c.strip() for c in s.strip("|").split("|")]
            if not all(set(c) <= set(":- ") for c in cells):
                rows.append(cells)
        else:
            flush()
            if s:
                out.append(f"<p>{html.escape(s.lstrip('#').strip())}</p>")
    flush()
    return "\n".join(out)


def _csv_table(path: Path, last: int = 10) -> str:
    lines = path.read_text(encoding="utf-8").strip().splitlines()
    if not lines:
        return ""
    head = lines[0].split(",")
    body = [r.split(",") for r in lines[1:]][-last:]
    return _md_table("\n".join("|" + "|".join(r) + "|" for r in [head, *body]))


def write_report(out: str | Path) -> Path:
    """Write OUT/report.html and return its path."""
    out = Path(out)
    status_path = out / "pipeline.json"
    if not status_path.exists():
        raise DataError("no pipeline.json here: not a pipeline output folder", out)
    try:
        status = json.loads(status_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise DataError(f"cannot read ({exc})", status_path) from exc
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>artuga report</title>",
             f"<style>{CSS}</style></head><body><h1>artuga pipeline report</h1>",
             f"<p>Folder <code>{html.escape(str(out.resolve()))}</code></p><h2>Stages</h2><table>",
             "<tr><th>stage</th><th>status</th><th>seconds</th><th>command</th></tr>"]
    for s in status.get("stages", []):
        cls = "failed" if s.get("status") == "failed" else ("done" if str(s.get("status", "")).startswith("done")
                                                             else "")
        cmd = " ".join(s.get("argv", []))
        parts.append(f"<tr><td>{html.escape(s['stage'])}</td><td class='{cls}'>{html.escape(str(s['status']))}"
                     f"</td><td>{s.get('seconds', '')}</td><td style='text-align:left'><code>artuga "
                     f"{html.escape(cmd)}</code></td></tr>")
    parts.append("</table>")
    parts.append("<h2>Configuration</h2><pre>" + html.escape(json.dumps(status.get("config", {}), indent=1))
                 + "</pre>")
    for title, images, tables in SECTIONS:
        imgs = sorted({p for pattern in images for p in out.glob(pattern)})
        tabs = sorted({p for pattern in tables for p in out.glob(pattern)})
        if not imgs and not tabs:
            continue
        parts.append(f"<h2>{html.escape(title)}</h2>")
        for t in tabs:
            parts.append(f"<h3>{html.escape(t.name)}</h3>")
            parts.append(_csv_table(t) if t.suffix == ".csv" else _md_table(t.read_text(encoding="utf-8")))
        parts.extend(_img(p) for p in imgs)
    parts.append(_lander_table(out))
    parts.append("</body></html>")
    target = out / "report.html"
    write_text_atomic(target, "\n".join(parts))
    return target
