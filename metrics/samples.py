"""Figure of sample detections: one row per evaluation condition, a few images per row.

The paper shows such figures for modality failure and for weather restrictions. Each
panel is the image the model saw (at dataset resolution, before the resize to the
model input) shown in colour with R = visual, G = thermal, B = LiDAR (whatever the
dataset.yaml channel order), the ground-truth box in green and the predicted box in
red (both outlined in black) (dashed when its score is below the confidence threshold), titled with the score
and the IoU. matplotlib (Agg) is imported inside the function; the file is written
atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from artuga.core.io import atomic_path
from artuga.datasets.fused import CHANNELS
from artuga.metrics.boxes import coco_pair_iou, xyxy_to_xywh

#: Display order of the composite: R, G, B = visual, thermal, LiDAR (the default channel order).
COMPOSITE = CHANNELS


@dataclass
class SampleRow:
    """label: condition; images: (K, H, W, 3) uint8 (dataset channel order); gt: (K, 4) xyxy
    (NaN rows for negatives); pred: (K, 4) xyxy; score: (K,); names: K image names."""

    label: str
    images: np.ndarray
    gt: np.ndarray
    pred: np.ndarray
    score: np.ndarray
    names: Sequence[str]


def composite(image: np.ndarray, channels: Sequence[str]) -> np.ndarray:
    """(H, W, 3) uint8 in ``channels`` order -> (H, W, 3) uint8 RGB with R=visual, G=thermal, B=LiDAR."""
    idx = [list(channels).index(c) if c in channels else i for i, c in enumerate(COMPOSITE)]
    return np.ascontiguousarray(image[..., idx])


def pair_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K,) IoU of xyxy rows a[i], b[i]; NaN where either is missing."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    out = np.full(len(a), np.nan)
    if ok.any():
        out[ok] = coco_pair_iou(xyxy_to_xywh(a[ok]), xyxy_to_xywh(b[ok]))
    return out


def plot_samples(rows: Sequence[SampleRow], channels: Sequence[str], path: str | Path, conf: float = 0.5,
                 title: str | None = None) -> Path:
    """Write the grid (len(rows) x K panels) as a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import patheffects
    from matplotlib.patches import Rectangle

    outline = [patheffects.withStroke(linewidth=3.0, foreground="black")]

    n_rows = max(1, len(rows))
    n_cols = max([len(r.images) for r in rows] + [1])
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(1.9 * n_cols + 1.2, 1.95 * n_rows + 0.5), dpi=110,
                             squeeze=False)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
        for s in ax.spines.values():
            s.set_visible(False)
    for r, row in enumerate(rows):
        ious = pair_iou(row.gt, row.pred)
        axes[r, 0].set_ylabel(row.label, fontsize=8, rotation=90)
        for c in range(len(row.images)):
            ax = axes[r, c]
            ax.imshow(composite(row.images[c], channels), interpolation="nearest")
            g = row.gt[c]
            if np.isfinite(g).all():
                ax.add_patch(Rectangle((g[0], g[1]), g[2] - g[0], g[3] - g[1], fill=False, color="lime", lw=1.3,
                                       path_effects=outline))
            p = row.pred[c]
            if np.isfinite(p).all():
                ax.add_patch(Rectangle((p[0], p[1]), p[2] - p[0], p[3] - p[1], fill=False, color="red", lw=1.3,
                                       ls="-" if row.score[c] >= conf else "--", path_effects=outline))
            iou = "-" if not np.isfinite(ious[c]) else f"{ious[c]:.2f}"
            ax.set_title(f"s {row.score[c]:.2f}  IoU {iou}", fontsize=7, pad=2)
            for s in ax.spines.values():
                s.set_visible(True)
        for c in range(len(row.images), n_cols):
            axes[r, c].axis("off")
    fig.suptitle(title or "Sample detections (green: ground truth, red: prediction; R=visual G=thermal B=LiDAR)",
                 fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path
