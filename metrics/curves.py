"""Precision-recall and F1-confidence curves (numpy only).

- :func:`pr_curve`: COCO's interpolated precision at IoU 0.5 on its 101 recall
  points (the curve whose mean is AP50), for one category.
- :func:`confidence_curves`: precision, recall and F1 of the docs/metrics.md
  TP/FP/FN counts as the confidence threshold tau sweeps [0, 1]. Greedy matching
  by score is sequential, so the predictions kept at a threshold are a prefix of
  each image's score order and one matching of all predictions gives every
  threshold's counts: the value at tau equals ``evaluate(..., conf=tau)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from artuga.metrics.coco import _recall_thresholds, single_class_precision
from artuga.metrics.coco_match import greedy_match
from artuga.metrics.detection import Prepared


@dataclass
class ConfidenceCurves:
    """thresholds: (C,); precision, recall, f1: (C,); tp, fp: (C,) int; n_gt: int."""

    thresholds: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    f1: np.ndarray
    tp: np.ndarray
    fp: np.ndarray
    n_gt: int

    def best(self) -> tuple[float, float]:
        """(threshold, F1) of the highest F1 (lowest threshold on ties)."""
        i = int(np.argmax(self.f1))
        return float(self.thresholds[i]), float(self.f1[i])


def pr_curve(prep: Prepared, max_det: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """(recall points (101,), interpolated precision at IoU 0.5 (101,)); precision -1 without GT."""
    prec = single_class_precision(prep.gt_image, prep.gt_xywh, prep.dt_image, prep.dt_xywh, prep.dt_score,
                                  prep.n_images, max_det)
    return _recall_thresholds(), prec[0]


def confidence_curves(prep: Prepared, iou: float = 0.5, thresholds: np.ndarray | None = None
                      ) -> ConfidenceCurves:
    """TP/FP/FN-based precision, recall, F1 at each confidence threshold (default 0, 0.01, ..., 1)."""
    thr = np.linspace(0.0, 1.0, 101) if thresholds is None else np.asarray(thresholds, dtype=np.float64)
    n_gt = len(prep.gt_image)
    m = greedy_match(prep.gt_image, prep.gt_xywh, np.zeros((1, n_gt), dtype=bool), np.zeros(n_gt, dtype=bool),
                     prep.dt_image, prep.dt_xywh, prep.dt_score, np.array([iou], dtype=np.float64), None)
    matched = np.zeros(len(prep.dt_score), dtype=bool)
    matched[m.keep] = m.match[0, 0] >= 0
    order = np.argsort(prep.dt_score, kind="stable")
    s_sorted = prep.dt_score[order]
    tp_suffix = np.r_[np.cumsum(matched[order][::-1])[::-1], 0]  # TP among scores >= s_sorted[i]
    first = np.searchsorted(s_sorted, thr, side="left")  # first index with score >= t
    kept = len(s_sorted) - first
    tp = tp_suffix[first]
    fp = kept - tp
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(kept > 0, tp / np.maximum(kept, 1), 0.0)
        recall = np.where(n_gt > 0, tp / max(n_gt, 1), 0.0)
        f1 = np.where(precision + recall > 0, 2 * precision * recall / np.where(precision + recall > 0,
                                                                               precision + recall, 1), 0.0)
    return ConfidenceCurves(thr, precision, recall, f1, tp.astype(np.int64), fp.astype(np.int64), n_gt)
