"""Auto-annotation against a known truth (a synthetic capture's ground_truth.csv, set aside).

Shared by the tests and benchmarks/bench_annotate.py. A positive's proposal is the box in
annotations.csv whatever its status (a frame left for review still shows what it proposes);
a positive without a box scores IoU 0. A frame is *wrong* when its proposal misses (IoU < 0.5,
or a box on a negative, or no box on a positive): every wrong frame must be flagged
(needs-review), never auto-accepted or empty. A flagged frame is not a label: ground_truth.csv
leaves it unlabelled, so ``labelled`` (the share of frames ground_truth.csv labels) counts the
auto-accepted and empty frames, and ``labelled_wrong`` the wrong ones among them (must be none).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from artuga.annotate.records import BOX
from artuga.metrics.boxes import paired_iou


def score_annotations(rows: list[dict[str, Any]], truth: dict[str, tuple[np.ndarray, int]],
                      labels: dict[str, tuple[np.ndarray, int]] | None = None) -> dict[str, Any]:
    """rows: annotations.csv rows; truth: frame -> (box (4,), objectness), as datasets.capture.read_ground_truth;
    labels: the annotated capture's own ground_truth.csv read the same way (adds ``labelled`` and
    ``labelled_wrong``)."""
    pos_iou, neg_empty, wrong_unflagged, accepted_pos, review = [], [], [], 0, 0
    wrong_labels = []
    for frame, (box, obj) in (labels or {}).items():
        t_box, t_obj = truth[frame]
        if obj != t_obj or (obj == 1 and float(paired_iou(box[None], t_box[None])[0]) < 0.5):
            wrong_labels.append(frame)
    for r in rows:
        box, obj = truth[r["frame"]]
        proposal = np.array([r[c] for c in BOX], float) if r["objectness"] == 1 else None
        flagged = r["status"] == "needs-review"
        review += flagged
        if obj == 1:
            iou = float(paired_iou(proposal[None], box[None])[0]) if proposal is not None else 0.0
            pos_iou.append(iou)
            accepted_pos += r["status"] == "auto-accepted"
            wrong = iou < 0.5
        else:
            neg_empty.append(r["status"] == "empty" and proposal is None)
            wrong = proposal is not None
        if wrong and not flagged:
            wrong_unflagged.append(r["frame"])
    ious = np.array(pos_iou)
    n_pos = len(ious)
    return {"frames": len(rows), "positives": n_pos, "negatives": len(neg_empty),
            "positives_iou80": round(float((ious >= 0.8).mean()), 4) if n_pos else None,
            "positives_iou90": round(float((ious >= 0.9).mean()), 4) if n_pos else None,
            "positives_mean_iou": round(float(ious.mean()), 4) if n_pos else None,
            "negatives_empty": round(float(np.mean(neg_empty)), 4) if neg_empty else None,
            "positives_auto_accepted": round(accepted_pos / n_pos, 4) if n_pos else None,
            "needs_review": round(review / max(len(rows), 1), 4),
            "wrong_not_flagged": wrong_unflagged,
            **({"labelled": round(len(labels) / max(len(rows), 1), 4), "labelled_wrong": wrong_labels}
               if labels is not None else {})}
