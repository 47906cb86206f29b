"""report.html: one self-contained page summarising a pipeline folder.

It is rebuilt from the files the stages wrote (pipeline.json, figures, results.csv,
the eval tables, the lander's sim.json), so `artuga report DIR` works after any partial or
resumed run. The page opens with the summary (artuga.report_summary: the headline numbers
beside the paper's), then the stages table, then a section per stage with its figures and
tables; the training section plots loss and AP per epoch from results.csv. The configuration
and the raw CSV tables are folded away (``<details>``). Figures are embedded as ``data:`` URIs.
"""

from __future__ import annotations

import base64
import csv
import html
import json
from pathlib import Path

from artuga.core.errors import DataError
from artuga.core.io import write_text_atomic
from artuga.report_summary import read_json, summary_html

SECTIONS = [
    ("Simulated capture", ["figures/synth_preview.png"], []),
    ("Fused dataset", ["figures/fuse_preview.png"], []),
    ("Augmentation", ["figures/augment_preview.png"], []),
    ("Training", [], ["run/results.csv"]),
    ("Evaluation (held-out capture)", ["eval/*.png"], ["eval/*.md"]),
    ("Modality failure (Table II)", ["eval_ablation/*.png"], ["eval_ablation/*.md"]),
    ("Weather (Table III)", ["eval_weather/*.png"], ["eval_weather/*.md"]),
    ("Lander training (episode return)", ["lander_return.png"], []),
    ("Lander in simulation, no wind", ["land_sim/trajectories.png"], []),
    ("Lander in simulation, 4 m/s wind", ["land_sim_wind/trajectories.png"], []),
    ("Lander with perception in the loop (the pipeline's ViTAL)", ["land_perception/trajectories.png"], []),
    ("Lander in the loop under sensor failure and weather (land_conditions)", [], ["land_conditions/conditions.md"]),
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
            d = read_json(p)
            if not isinstance(d, dict):
                raise DataError("expected a JSON object (land sim --json)", p)
            rows.append([label] + [f"{d[k]:.3f}" if isinstance(d.get(k), float) else str(d.get(k, ""))
                                   for k in LANDER_KEYS])
    if not rows:
        return ""
    return "<h2>Lander</h2>" + _md_table("\n".join("|" + "|".join(r) + "|" for r in [["run", *LANDER_KEYS], *rows]))

CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}
th{background:#f3f3f3}img{max-width:100%;border:1px solid #ddd;margin:.3em 0}code{background:#f5f5f5}
.failed,.notmet{color:#b00}.done,.met{color:#070}.summary th,.summary td{text-align:left}
.summary td:nth-child(2),.summary td:nth-child(3){text-align:right}.summary td:nth-child(4){white-space:nowrap}
.note{font-size:90%;color:#555}.wide{overflow-x:auto}details{margin:.5em 0}summary{cursor:pointer}"""
#: Panels of the training figure: title, y range (None: the data's), (results.csv column, legend) per curve.
CURVES = (("loss", None, (("train_loss", "train"), ("val_loss", "validation"))),
          ("validation AP", (-0.02, 1.02), (("ap50", "AP50"), ("ap50_95", "AP50:95"))))


def _img(path: Path) -> str:
    """A <figure> with the PNG at ``path`` embedded."""
    return _embed(path.read_bytes(), path.name)


def _embed(raw: bytes, name: str) -> str:
    """A <figure> with PNG bytes ``raw`` as a data: URI, captioned ``name`` (large PNGs re-encoded as
    JPEG to keep the page small)."""
    mime = "image/png"
    if len(raw) > 150_000:
        import cv2
        import numpy as np

        img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
        ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 85]) if img is not None else (False, None)
        if ok:
            raw, mime = jpg.tobytes(), "image/jpeg"
    data = base64.b64encode(raw).decode("ascii")
    return f'<figure><img alt="{html.escape(name)}" src="data:{mime};base64,{data}">' \
           f"<figcaption>{html.escape(name)}</figcaption></figure>"


def _folded(title: str, body: str) -> str:
    """``body`` inside a closed <details> element headed ``title``."""
    return f"<details><summary>{html.escape(title)}</summary><div class='wide'>{body}</div></details>"


def read_results(path: Path) -> dict[str, list[float]]:
    """results.csv as column -> values per epoch (an empty cell is NaN); DataError naming the file
    when it cannot be read or lacks the epoch column or a column of ``CURVES``."""
    try:
        with path.open(newline="", encoding="utf-8") as f:
            records = list(csv.DictReader(f))
        needed = ["epoch", *(c for _, _, curves in CURVES for c, _ in curves)]
        missing = [c for c in needed if records and c not in records[0]]
        if missing:
            raise DataError(f"no column {', '.join(missing)} (docs/model.md#training)", path)
        return {c: [float(r[c]) if r[c] not in ("", None) else float("nan") for r in records] for c in needed}
    except (OSError, UnicodeDecodeError, csv.Error, ValueError) as exc:
        raise DataError(f"cannot read the per-epoch table ({exc})", path) from exc


def training_curves_png(columns: dict[str, list[float]]) -> bytes:
    """PNG of loss (train, val) and validation AP50, AP50:95 against epoch, from ``read_results``."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(10, 3.4), dpi=100)
    FigureCanvasAgg(fig)
    for i, (title, ylim, curves) in enumerate(CURVES):
        ax = fig.add_subplot(1, len(CURVES), i + 1)
        for c, legend in curves:
            ax.plot(columns["epoch"], columns[c], "o-", ms=3, label=legend)
        ax.set_title(title)
        ax.set_xlabel("epoch")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if ylim is not None:
            ax.set_ylim(*ylim)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.15, top=0.9, wspace=0.18)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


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
    status = read_json(status_path)
    if not isinstance(status, dict):
        raise DataError("expected a JSON object (the pipeline's status)", status_path)
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>artuga report</title>",
             f"<style>{CSS}</style></head><body><h1>artuga pipeline report</h1>",
             f"<p>Folder <code>{html.escape(str(out.resolve()))}</code></p>",
             "<h2>Summary</h2>", summary_html(out),
             "<h2>Stages</h2><table>", "<tr><th>stage</th><th>status</th><th>seconds</th><th>command</th></tr>"]
    for s in status.get("stages", []):
        cls = "failed" if s.get("status") == "failed" else ("done" if str(s.get("status", "")).startswith("done")
                                                             else "")
        cmd = " ".join(s.get("argv", []))
        parts.append(f"<tr><td>{html.escape(s['stage'])}</td><td class='{cls}'>{html.escape(str(s['status']))}"
                     f"</td><td>{s.get('seconds', '')}</td><td style='text-align:left'><code>artuga "
                     f"{html.escape(cmd)}</code></td></tr>")
    parts.append("</table>")
    parts.append(_folded("Configuration (pipeline.json)",
                         "<pre>" + html.escape(json.dumps(status.get("config", {}), indent=1)) + "</pre>"))
    for title, images, tables in SECTIONS:
        imgs = sorted({p for pattern in images for p in out.glob(pattern)})
        tabs = sorted({p for pattern in tables for p in out.glob(pattern)})
        if not imgs and not tabs:
            continue
        parts.append(f"<h2>{html.escape(title)}</h2>")
        for t in tabs:
            if t.suffix == ".csv":
                if t.name == "results.csv":
                    parts.append(_embed(training_curves_png(read_results(t)), "loss and AP per epoch (results.csv)"))
                parts.append(_folded(f"{t.name} (last 10 rows)", _csv_table(t)))
            else:
                parts.append(f"<h3>{html.escape(t.name)}</h3>")
                parts.append(f"<div class='wide'>{_md_table(t.read_text(encoding='utf-8'))}</div>")
        parts.extend(_img(p) for p in imgs)
    parts.append(_lander_table(out))
    parts.append("</body></html>")
    target = out / "report.html"
    write_text_atomic(target, "\n".join(parts))
    return target
