"""Figures for ``artuga eval``: precision-recall and F1-confidence curves.

Several conditions (ablation or weather rows) can share one figure. matplotlib
is imported inside the functions (Agg backend); files are written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from artuga.core.io import atomic_path
from artuga.metrics.curves import ConfidenceCurves, confidence_curves, pr_curve
from artuga.metrics.detection import Prepared


def _figure():  # -> (pyplot module, Figure, Axes)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.2), dpi=120)
    return plt, fig, ax


def plot_pr_curves(curves: Sequence[tuple[str, np.ndarray, np.ndarray]], path: str | Path,
                   title: str = "Precision-recall (IoU 0.5, COCO interpolation)") -> Path:
    """curves: (label, recall (R,), precision (R,)) per condition -> PNG at ``path``."""
    plt, fig, ax = _figure()
    for label, rec, prec in curves:
        ok = prec > -1
        ap = float(np.mean(prec[ok])) if ok.any() else float("nan")
        ax.plot(rec[ok], prec[ok], label=f"{label} (AP50 {ap:.3f})")
    ax.set(xlabel="Recall", ylabel="Precision", xlim=(0, 1), ylim=(0, 1.02), title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    return _save(plt, fig, path)


def plot_f1_curves(curves: Sequence[tuple[str, ConfidenceCurves]], path: str | Path,
                   title: str = "F1 vs confidence threshold (IoU 0.5)") -> Path:
    """curves: (label, ConfidenceCurves) per condition -> PNG at ``path``."""
    plt, fig, ax = _figure()
    for label, c in curves:
        t, f1 = c.best()
        ax.plot(c.thresholds, c.f1, label=f"{label} (best F1 {f1:.3f} at {t:.2f})")
    ax.set(xlabel="Confidence threshold", ylabel="F1", xlim=(0, 1), ylim=(0, 1.02), title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    return _save(plt, fig, path)


def write_curves(conditions: Sequence[tuple[str, Prepared]], folder: str | Path, iou: float = 0.5) -> list[Path]:
    """PR and F1-confidence curves of ``(label, Prepared)`` conditions -> folder/{pr_curve,f1_confidence}.png."""
    folder = Path(folder)
    prs = [(label, *pr_curve(prep)) for label, prep in conditions]
    f1s = [(label, confidence_curves(prep, iou=iou)) for label, prep in conditions]
    return [plot_pr_curves(prs, folder / "pr_curve.png"), plot_f1_curves(f1s, folder / "f1_confidence.png")]


def _save(plt, fig, path: str | Path) -> Path:
    path = Path(path)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path
