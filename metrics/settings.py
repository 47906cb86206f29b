"""Thresholds and weights of one evaluation (docs/metrics.md), with their one default each.

A plain dataclass that imports nothing, so the command line can take its defaults
from here without loading numpy.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EvalSettings:
    """conf: confidence threshold tau for TPR/TNR and TP/FP/FN (AP uses every score);
    iou: IoU of a true positive; alpha: weight of TPR in acc_obj; w: weight of acc_box in acc."""

    conf: float = 0.5
    iou: float = 0.5
    alpha: float = 0.5
    w: float = 0.5
