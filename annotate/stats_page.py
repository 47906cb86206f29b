"""The statistics page: the numbers of ``artuga.annotate.stats`` as tables and figures in one HTML file.

Figures are drawn with matplotlib (Agg) from the statistics dict alone, so the page shows
exactly what ``--json`` prints.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
from artuga.annotate.html import data_uri, esc, page, table
from artuga.core.io import write_text_atomic


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return f'<figure><img alt="figure" src="{data_uri(buf.getvalue(), "image/png")}"></figure>'


def _hist(ax, dist: dict[str, Any] | None, title: str, xlabel: str) -> None:
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    if not dist or not dist["hist"]["counts"]:
        ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        return
    edges, counts = np.array(dist["hist"]["edges"]), np.array(dist["hist"]["counts"])
    ax.bar(edges[:-1], counts, width=np.diff(edges), align="edge", color="#4a7", edgecolor="white")


def figures(st: dict[str, Any]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    counts = st["counts"]
    splits = counts.get("by_split") or {}
    if splits:
        fig, ax = plt.subplots(figsize=(4.2, 3))
        names = list(splits)
        bottom = np.zeros(len(names))
        for key, colour in (("positives", "#4a7"), ("negatives", "#999"), ("unlabelled", "#e94")):
            vals = np.array([splits[n][key] for n in names], float)
            ax.bar(names, vals, bottom=bottom, label=key, color=colour)
            bottom += vals
        ax.set_title("images per split", fontsize=10)
        ax.legend(fontsize=8)
        out.append(_png(fig))
    boxes = st["boxes"]
    if boxes.get("count"):
        fig, axes = plt.subplots(1, 4, figsize=(14, 3))
        _hist(axes[0], boxes["width_rel"], "box width", "share of the image width")
        _hist(axes[1], boxes["height_rel"], "box height", "share of the image height")
        _hist(axes[2], boxes["aspect"], "box aspect", "width / height")
        axes[3].imshow(np.array(boxes["centre_grid"]), cmap="viridis", extent=(0, 1, 1, 0))
        axes[3].set_title("box centres (image, top at the top)", fontsize=10)
        out.append(_png(fig))
    mods = st["modalities"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3))
    act = {k: v for k, v in mods["active"].items() if v is not None}
    axes[0].bar(list(act), list(act.values()), color="#47a")
    axes[0].set_ylim(0, 1)
    axes[0].set_title("share of images with the modality on", fontsize=10)
    _hist(axes[1], st["altitude_m"], "altitude", "m")
    out.append(_png(fig))
    ch = st["channels"]
    if st["kind"] == "dataset":
        fig, axes = plt.subplots(1, len(ch), figsize=(4.2 * len(ch), 3))
        for ax, (name, c) in zip(np.atleast_1d(axes), ch.items(), strict=True):
            _hist(ax, {"hist": c["hist"]}, f"{name} channel", "pixel value")
            ax.set_yscale("log")
    else:
        fig, axes = plt.subplots(1, 3, figsize=(13, 3))
        _hist(axes[0], ch["visual"]["grey"], "visual grey level", "0-255")
        _hist(axes[1], ch["thermal"]["temperature"], "thermal", ch["thermal"]["units"])
        _hist(axes[2], ch["lidar"]["intensity"], "LiDAR intensity", "")
    out.append(_png(fig))
    return out


def _summary_rows(name: str, d: dict[str, Any] | None) -> list[object]:
    if not d or not d.get("n"):
        return [name, 0, "", "", "", ""]
    return [name, d["n"], d["mean"], d["p5"], d["p50"], d["p95"]]


def write_stats_page(st: dict[str, Any], out: str | Path) -> None:
    c = st["counts"]
    head = ["split", "images", "positives", "negatives", "unlabelled", "augmented"]
    rows = [[s, v.get("images"), v["positives"], v["negatives"], v["unlabelled"], v.get("augmented", "")]
            for s, v in (c.get("by_split") or {}).items()]
    rows.append(["all", c.get("images", c.get("frames")), c["positives"], c["negatives"], c["unlabelled"],
                 c.get("augmented", "")])
    b = st["boxes"]
    dist = [_summary_rows(k, b.get(k)) for k in ("width_px", "height_px", "aspect", "area_rel", "centre_x",
                                                 "centre_y")]
    dist.append(_summary_rows("altitude_m", st["altitude_m"]))
    mods = st["modalities"]
    parts = [f"<h1>Statistics of {esc(Path(st['path']).name)}</h1><p class='muted'>{esc(st['kind'])} "
             f"{esc(st['path'])}</p><h2>Counts</h2>", table(head, rows),
             "<h2>Distributions</h2>", table(["quantity", "n", "mean", "p5", "median", "p95"], dist),
             "<h2>Modalities</h2>", table(["combination", "share"], [[k, v] for k, v in mods["combinations"].items()]),
             "<h2>Figures</h2>", *figures(st)]
    write_text_atomic(out, page(f"artuga stats: {Path(st['path']).name}", "\n".join(parts)))
