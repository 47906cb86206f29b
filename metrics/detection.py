"""docs/metrics.md detection metrics on labels + predictions tables.

``labels``: image, xmin, ymin, xmax, ymax, objectness (NaN boxes for negatives;
one or more rows per image, every objectness-1 row is a ground-truth box).
``predictions``: image, score, xmin, ymin, xmax, ymax (zero or more rows per image).

Definitions (tau = ``conf``):

- TPR: positive images whose best score >= tau, over positive images.
  TNR: negative images whose best score < tau (or without predictions), over negatives.
- TP / FP / FN at IoU >= ``iou``: predictions with score >= tau, per image greedily
  by score (ties: file order), each ground truth matched at most once (to the
  unmatched one of highest IoU). Unmatched predictions are FP (negative images
  included), unmatched ground truths FN. recall = TP/(TP+FN),
  precision = TP/(TP+FP), F1 = 2PR/(P+R); 0 where undefined.
- AP50, AP50:95: COCO bbox AP for one category (all predictions whatever their
  score, maxDets 100, area 'all', 101 recall points), bit-compatible with
  pycocotools when images are numbered in labels order and predictions in row order.
  -1 when there is no ground-truth box (as pycocotools).
- acc_obj = alpha*TPR + (1-alpha)*TNR; acc_box = mean IoU of the top-scoring
  prediction (0 when none) with its image's ground truth, over positive images;
  acc = w*acc_box + (1-w)*acc_obj (paper, Training). A rate over an empty set
  (no positives, or no negatives) is NaN and is left out of the weighted sums
  (the other term then has weight 1).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from artuga.core.errors import DataError
from artuga.datasets.labels import BOX_COLUMNS
from artuga.metrics.boxes import coco_pair_iou, xyxy_to_xywh
from artuga.metrics.coco import single_class_ap
from artuga.metrics.coco_match import greedy_match

if TYPE_CHECKING:
    import pandas as pd

#: Keys docs/metrics.md fixes for ``artuga eval --json`` (evaluate() returns more).
EVAL_JSON_KEYS = ["n_images", "n_positive", "tpr", "tnr", "recall", "precision", "f1", "ap50", "ap50_95",
             "acc_obj", "acc_box"]


def _safe_div(num: float, den: float) -> float:
    return float(num) / float(den) if den > 0 else 0.0


def _weighted(wa: float, a: float, b: float) -> float:
    """wa*a + (1-wa)*b, dropping a NaN term (the other gets weight 1)."""
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return wa * a + (1.0 - wa) * b


class Prepared:
    """Labels and predictions as index arrays (images numbered in labels order).

    n_images: I; images: (I,) names; pos_image: (I,) bool; gt_image: (G,) int;
    gt_xywh: (G, 4); dt_image: (D,) int; dt_score: (D,); dt_xywh: (D, 4) (row order).
    """

    def __init__(self, label_image: np.ndarray, label_boxes: np.ndarray, objectness: np.ndarray,
                 pred_image: np.ndarray, pred_score: np.ndarray, pred_boxes: np.ndarray) -> None:
        label_names = np.asarray(label_image).astype(str).tolist()
        pred_names = np.asarray(pred_image).astype(str).tolist()
        index: dict[str, int] = {}
        for name in label_names:  # first-appearance order
            if name not in index:
                index[name] = len(index)
        self.images = np.array(list(index), dtype=str)
        self.n_images = len(index)
        rows = np.fromiter((index[n] for n in label_names), dtype=np.int64, count=len(label_names))
        obj = np.asarray(objectness, dtype=float)
        lbox = np.asarray(label_boxes, dtype=np.float64).reshape(-1, 4)
        pos_rows = (obj == 1) & np.isfinite(lbox).all(axis=1)
        self.gt_image = rows[pos_rows]
        self.gt_xywh = xyxy_to_xywh(lbox[pos_rows])
        self.pos_image = np.zeros(self.n_images, dtype=bool)
        self.pos_image[self.gt_image] = True
        self.dt_image = np.fromiter((index.get(n, -1) for n in pred_names), dtype=np.int64, count=len(pred_names))
        if (self.dt_image < 0).any():
            i = int(np.flatnonzero(self.dt_image < 0)[0])
            raise DataError(f"prediction row {i + 2}: image {pred_names[i]!r} is not in the labels")
        self.dt_score = np.asarray(pred_score, dtype=np.float64)
        self.dt_xywh = xyxy_to_xywh(np.asarray(pred_boxes, dtype=np.float64).reshape(-1, 4))

    @classmethod
    def from_frames(cls, labels: pd.DataFrame, predictions: pd.DataFrame) -> Prepared:
        return cls(labels["image"].astype(str).to_numpy(), labels[BOX_COLUMNS].to_numpy(dtype=np.float64),
                   labels["objectness"].to_numpy(dtype=float), predictions["image"].astype(str).to_numpy(),
                   predictions["score"].to_numpy(dtype=np.float64),
                   predictions[BOX_COLUMNS].to_numpy(dtype=np.float64))


def best_scores(n_images: int, dt_image: np.ndarray, dt_score: np.ndarray) -> np.ndarray:
    """(I,) best prediction score per image, -inf where there is none."""
    best = np.full(n_images, -np.inf)
    np.maximum.at(best, dt_image, dt_score)
    return best


def top_prediction(n_images: int, dt_image: np.ndarray, dt_score: np.ndarray) -> np.ndarray:
    """(I,) row index of each image's highest-scoring prediction (first on ties), -1 if none."""
    top = np.full(n_images, -1, dtype=np.int64)
    if len(dt_image) == 0:
        return top
    order = np.lexsort((np.arange(len(dt_image)), -dt_score, dt_image))
    first = np.r_[True, dt_image[order][1:] != dt_image[order][:-1]]
    top[dt_image[order][first]] = order[first]
    return top


def match_at(prep: Prepared, conf: float, iou: float) -> tuple[np.ndarray, np.ndarray]:
    """Greedy matching of predictions with score >= conf at IoU >= iou.

    Returns (kept, matched): kept (D',) prediction row indices with score >= conf,
    matched (D',) bool (a true positive).
    """
    kept = np.flatnonzero(prep.dt_score >= conf)
    gt_ignore = np.zeros((1, len(prep.gt_image)), dtype=bool)
    m = greedy_match(prep.gt_image, prep.gt_xywh, gt_ignore, np.zeros(len(prep.gt_image), dtype=bool),
                     prep.dt_image[kept], prep.dt_xywh[kept], prep.dt_score[kept],
                     np.array([iou], dtype=np.float64), None)
    matched = np.zeros(len(kept), dtype=bool)
    matched[m.keep] = m.match[0, 0] >= 0
    return kept, matched


def top_iou(prep: Prepared) -> np.ndarray:
    """(I,) IoU of each image's top prediction with its best-overlapping GT box (0 if none)."""
    top = top_prediction(prep.n_images, prep.dt_image, prep.dt_score)
    out = np.zeros(prep.n_images)
    if len(prep.gt_image) == 0:
        return out
    has = top[prep.gt_image] >= 0
    g = np.flatnonzero(has)
    ious = coco_pair_iou(prep.dt_xywh[top[prep.gt_image[g]]], prep.gt_xywh[g])
    np.maximum.at(out, prep.gt_image[g], ious)
    return out


def evaluate(labels: pd.DataFrame, predictions: pd.DataFrame, conf: float = 0.5, iou: float = 0.5,
             alpha: float = 0.5, w: float = 0.5) -> dict[str, Any]:
    """All docs/metrics.md metrics of ``predictions`` against ``labels``.

    labels: DataFrame with image, xmin, ymin, xmax, ymax, objectness (as returned by
    ``artuga.datasets.fused.read_labels``); predictions: DataFrame with image, score,
    xmin, ymin, xmax, ymax. ``conf``: confidence threshold tau (0.5); ``iou``: IoU
    for a true positive (0.5); ``alpha``: weight of TPR in acc_obj (0.5, the paper
    leaves it open: 0.5 weighs positives and negatives equally); ``w``: weight of
    acc_box in acc (0.5).

    Returns a dict with the documented JSON keys (n_images, n_positive, tpr, tnr, recall,
    precision, f1, ap50, ap50_95, acc_obj, acc_box) plus acc, n_negative,
    n_predictions, tp, fp, fn, conf, iou. Raises DataError when a prediction names
    an image the labels do not have.
    """
    return evaluate_prepared(Prepared.from_frames(labels, predictions), conf, iou, alpha, w)


def evaluate_arrays(label_image: np.ndarray, label_boxes: np.ndarray, objectness: np.ndarray,
                    pred_image: np.ndarray, pred_score: np.ndarray, pred_boxes: np.ndarray,
                    conf: float = 0.5, iou: float = 0.5, alpha: float = 0.5, w: float = 0.5) -> dict[str, Any]:
    """:func:`evaluate` on arrays: label_image (N,), label_boxes (N, 4) xyxy (NaN for
    negatives), objectness (N,); pred_image (D,), pred_score (D,), pred_boxes (D, 4)."""
    prep = Prepared(label_image, label_boxes, objectness, pred_image, pred_score, pred_boxes)
    return evaluate_prepared(prep, conf, iou, alpha, w)


def evaluate_prepared(prep: Prepared, conf: float = 0.5, iou: float = 0.5, alpha: float = 0.5,
                      w: float = 0.5) -> dict[str, Any]:
    """:func:`evaluate` on a :class:`Prepared` pair."""
    n_pos = int(prep.pos_image.sum())
    n_neg = prep.n_images - n_pos
    best = best_scores(prep.n_images, prep.dt_image, prep.dt_score)
    detected = best >= conf
    tpr = float(detected[prep.pos_image].mean()) if n_pos else math.nan
    tnr = float((~detected[~prep.pos_image]).mean()) if n_neg else math.nan

    kept, matched = match_at(prep, conf, iou)
    tp = int(matched.sum())
    fp = int(len(kept) - tp)
    fn = int(len(prep.gt_image) - tp)
    recall = _safe_div(tp, tp + fn)
    precision = _safe_div(tp, tp + fp)
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0

    ap50, ap50_95 = single_class_ap(prep.gt_image, prep.gt_xywh, prep.dt_image, prep.dt_xywh, prep.dt_score,
                                    prep.n_images)
    acc_obj = _weighted(alpha, tpr, tnr)
    acc_box = float(top_iou(prep)[prep.pos_image].mean()) if n_pos else math.nan
    acc = _weighted(w, acc_box, acc_obj)
    return {
        "n_images": prep.n_images, "n_positive": n_pos, "tpr": tpr, "tnr": tnr,
        "recall": recall, "precision": precision, "f1": f1, "ap50": ap50, "ap50_95": ap50_95,
        "acc_obj": acc_obj, "acc_box": acc_box, "acc": acc,
        "n_negative": n_neg, "n_predictions": len(prep.dt_score), "tp": tp, "fp": fp, "fn": fn,
        "conf": float(conf), "iou": float(iou),
    }
