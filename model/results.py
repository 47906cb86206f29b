"""A training run's results.csv and results.png (one row per epoch; docs/model.md#training).

    epoch, lr, train_loss, train_obj_loss, train_box_loss, val_loss, val_obj_loss, val_box_loss,
    acc_obj, acc_box, acc, tpr, tnr, ap50, ap50_95, seconds

The validation metrics are artuga.metrics' (docs/metrics.md) on the validation split's
predictions at confidence 0.5. matplotlib is imported inside :func:`plot_results`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd
from artuga.core.io import atomic_path, write_text_atomic
from artuga.datasets.predictions import PredictionArrays

RESULTS_COLUMNS = ["epoch", "lr", "train_loss", "train_obj_loss", "train_box_loss", "val_loss",
                   "val_obj_loss", "val_box_loss", "acc_obj", "acc_box", "acc", "tpr", "tnr", "ap50",
                   "ap50_95", "seconds"]
VALIDATION_KEYS = ("acc_obj", "acc_box", "acc", "tpr", "tnr", "ap50", "ap50_95")


def validation_metrics(labels: pd.DataFrame, preds: PredictionArrays) -> dict[str, float]:
    """acc_obj, acc_box, acc, tpr, tnr, ap50, ap50_95 of the validation predictions (conf 0.5)."""
    from artuga.metrics.rows import label_arrays, metrics_row
    from artuga.metrics.settings import EvalSettings

    m = metrics_row(label_arrays(labels), preds, EvalSettings(conf=0.5))
    return {k: float(m[k]) for k in VALIDATION_KEYS}


def write_results(path: Path, history: list[dict[str, Any]]) -> None:
    df = pd.DataFrame(history, columns=RESULTS_COLUMNS)
    write_text_atomic(path, df.to_csv(index=False, float_format="%.6g"))


def plot_results(path: Path, history: list[dict[str, Any]]) -> None:
    """results.png: loss parts, accuracies and AP, learning rate against epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    df = pd.DataFrame(history, columns=RESULTS_COLUMNS)
    fig, axes = plt.subplots(1, 4, figsize=(18, 4))
    for part, ax in zip(("loss", "obj_loss", "box_loss"), axes[:3], strict=True):
        ax.plot(df["epoch"], df[f"train_{part}"], label="train")
        ax.plot(df["epoch"], df[f"val_{part}"], label="val")
        ax.set_title(part.replace("_", " "))
        ax.set_xlabel("epoch")
        ax.legend()
    ax = axes[3]
    for col in ("acc_obj", "acc_box", "acc", "ap50", "ap50_95"):
        ax.plot(df["epoch"], df[col], label=col)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("epoch")
    ax.set_title("validation")
    ax.legend(fontsize=8)
    ax2 = ax.twinx()
    ax2.semilogy(df["epoch"], df["lr"], "k:", label="lr")
    ax2.set_ylabel("lr (dotted)")
    # fixed margins (fit for these labels): tight_layout measured every tick label first, 0.4 s a figure
    fig.subplots_adjust(left=0.04, right=0.93, bottom=0.13, top=0.92, wspace=0.2)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)
