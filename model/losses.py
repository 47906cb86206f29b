"""ViTAL's losses: sigmoid focal loss on objectness, an IoU-family loss on positive boxes.

``focal`` follows Lin et al. (2017) with alpha 0.25 (``artuga train --focal-alpha``), gamma 2
(torchvision's formula);
the box loss is ``1 - CIoU`` (default), ``1 - DIoU`` or ``1 - GIoU`` averaged over the
positive samples of the batch only (0 when the batch has none), as the paper's Table I.
:func:`detection_loss_share` is one rank's share of a global batch's loss under torchrun,
normalised by the global batch's counts (artuga.model.distributed).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from artuga.model.box_ops import complete_iou_pairs, distance_iou_pairs, generalized_iou_pairs
from artuga.model.options import FOCAL_ALPHA
from torch import Tensor

BOX_LOSSES = ("ciou", "diou", "giou")


def focal_terms(logits: Tensor, targets: Tensor, alpha: float = FOCAL_ALPHA, gamma: float = 2.0) -> Tensor:
    """Focal loss of each of (N,) logits against (N,) {0, 1} targets -> (N,).

    FL = -alpha_t (1 - p_t)^gamma log(p_t), alpha_t = alpha for positives, 1 - alpha for
    negatives (alpha < 0 disables the weighting).
    """
    targets = targets.to(logits.dtype)
    p = torch.sigmoid(logits)
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    loss = ce * (1 - p_t) ** gamma
    if alpha >= 0:
        loss = (alpha * targets + (1 - alpha) * (1 - targets)) * loss
    return loss


def sigmoid_focal_loss(logits: Tensor, targets: Tensor, alpha: float = FOCAL_ALPHA, gamma: float = 2.0) -> Tensor:
    """Mean focal loss (:func:`focal_terms`) of (N,) logits against (N,) {0, 1} targets -> scalar."""
    return focal_terms(logits, targets, alpha, gamma).mean()


def box_loss(pred_xyxy: Tensor, target_xyxy: Tensor, kind: str = "ciou") -> Tensor:
    """Mean ``1 - IoU_kind`` over (P, 4) predicted and target xyxy boxes -> scalar (0 if P = 0)."""
    if pred_xyxy.shape[0] == 0:
        return pred_xyxy.sum() * 0.0
    return box_terms(pred_xyxy, target_xyxy, kind).mean()


def box_terms(pred_xyxy: Tensor, target_xyxy: Tensor, kind: str = "ciou") -> Tensor:
    """``1 - IoU_kind`` of each of (P, 4) predicted and target xyxy boxes -> (P,), P >= 1."""
    if kind == "ciou":
        score = complete_iou_pairs(pred_xyxy, target_xyxy)
    elif kind == "diou":
        score = distance_iou_pairs(pred_xyxy, target_xyxy)
    elif kind == "giou":
        score = generalized_iou_pairs(pred_xyxy, target_xyxy)
    else:
        raise ValueError(f"unknown box loss {kind!r} (choose from {', '.join(BOX_LOSSES)})")
    return 1 - score


@dataclass
class LossParts:
    total: Tensor
    obj: Tensor
    box: Tensor


def detection_loss(obj_logit: Tensor, box_xyxy: Tensor, target_obj: Tensor, target_box: Tensor,
                   kind: str = "ciou", w_obj: float = 1.0, w_box: float = 1.0,
                   alpha: float = FOCAL_ALPHA, gamma: float = 2.0) -> LossParts:
    """ViTAL's loss for a batch.

    obj_logit (N,), box_xyxy (N, 4) normalized predictions; target_obj (N,) {0, 1};
    target_box (N, 4) normalized xyxy (any finite values on negatives, they are ignored).
    total = w_obj * focal + w_box * box loss on positives.
    """
    obj = sigmoid_focal_loss(obj_logit, target_obj, alpha, gamma)
    pos = target_obj > 0.5
    box = box_loss(box_xyxy[pos], target_box[pos], kind)
    return LossParts(w_obj * obj + w_box * box, obj, box)


def detection_loss_share(obj_logit: Tensor, box_xyxy: Tensor, target_obj: Tensor, target_box: Tensor,
                         count: int, positives: int, kind: str = "ciou", w_obj: float = 1.0, w_box: float = 1.0,
                         alpha: float = FOCAL_ALPHA, gamma: float = 2.0) -> LossParts:
    """One rank's share of :func:`detection_loss` of a global batch split over ranks.

    The arguments as :func:`detection_loss` for this rank's n samples (n may be 0); ``count``
    and ``positives`` are the global batch's sample and positive counts. The focal terms are
    summed over the n samples and divided by ``count``, the box terms summed over the share's
    positives and divided by ``positives`` (0 when the global batch has none): summed over the
    ranks, each part is detection_loss's part of the global batch.
    """
    obj = focal_terms(obj_logit, target_obj, alpha, gamma).sum() / max(count, 1)
    pos = target_obj > 0.5
    if positives == 0 or not bool(pos.any()):
        box = box_xyxy.sum() * 0.0
    else:
        box = box_terms(box_xyxy[pos], target_box[pos], kind).sum() / positives
    return LossParts(w_obj * obj + w_box * box, obj, box)
