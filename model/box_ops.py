"""Box maths as pure torch functions (after DETR's ``util/box_ops.py``).

All boxes are float tensors of shape ``(..., 4)``. ``xyxy`` is (xmin, ymin, xmax, ymax) in
continuous coordinates (area = (x2 - x1) * (y2 - y1), no +1); ``cxcywh`` is (centre x,
centre y, width, height). The paired functions (``box_iou_pairs``, ``generalized_iou_pairs``,
``distance_iou_pairs``, ``complete_iou_pairs``) compare box i of ``a`` with box i of ``b``;
``box_iou`` / ``generalized_box_iou`` return the full (N, M) matrix.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

EPS = 1e-7


def box_cxcywh_to_xyxy(boxes: Tensor) -> Tensor:
    """(..., 4) cx, cy, w, h -> (..., 4) xmin, ymin, xmax, ymax."""
    cx, cy, w, h = boxes.unbind(-1)
    return torch.stack((cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h), dim=-1)


def box_xyxy_to_cxcywh(boxes: Tensor) -> Tensor:
    """(..., 4) xmin, ymin, xmax, ymax -> (..., 4) cx, cy, w, h."""
    x0, y0, x1, y1 = boxes.unbind(-1)
    return torch.stack(((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0), dim=-1)


def box_area(boxes: Tensor) -> Tensor:
    """(..., 4) xyxy -> (...) area; inverted boxes count as 0."""
    return (boxes[..., 2] - boxes[..., 0]).clamp(min=0) * (boxes[..., 3] - boxes[..., 1]).clamp(min=0)


def box_iou(a: Tensor, b: Tensor) -> tuple[Tensor, Tensor]:
    """IoU matrix of (N, 4) and (M, 4) xyxy boxes -> (iou (N, M), union (N, M))."""
    area_a = box_area(a)
    area_b = box_area(b)
    lt = torch.max(a[:, None, :2], b[None, :, :2])
    rb = torch.min(a[:, None, 2:], b[None, :, 2:])
    wh = (rb - lt).clamp(min=0)
    inter = wh[..., 0] * wh[..., 1]
    union = area_a[:, None] + area_b[None, :] - inter
    return inter / union.clamp(min=EPS), union


def generalized_box_iou(a: Tensor, b: Tensor) -> Tensor:
    """GIoU matrix (N, M) of (N, 4) and (M, 4) xyxy boxes (Rezatofighi et al. 2019)."""
    iou, union = box_iou(a, b)
    lt = torch.min(a[:, None, :2], b[None, :, :2])
    rb = torch.max(a[:, None, 2:], b[None, :, 2:])
    wh = (rb - lt).clamp(min=0)
    hull = wh[..., 0] * wh[..., 1]
    return iou - (hull - union) / hull.clamp(min=EPS)


def _pair_terms(a: Tensor, b: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Shared terms of the paired IoUs: iou, union, enclosing-box corners (lt, rb)."""
    inter_wh = (torch.min(a[..., 2:], b[..., 2:]) - torch.max(a[..., :2], b[..., :2])).clamp(min=0)
    inter = inter_wh[..., 0] * inter_wh[..., 1]
    union = box_area(a) + box_area(b) - inter
    iou = inter / union.clamp(min=EPS)
    lt = torch.min(a[..., :2], b[..., :2])
    rb = torch.max(a[..., 2:], b[..., 2:])
    return iou, union, lt, rb


def box_iou_pairs(a: Tensor, b: Tensor) -> Tensor:
    """Element-wise IoU of (..., 4) and (..., 4) xyxy boxes -> (...)."""
    return _pair_terms(a, b)[0]


def generalized_iou_pairs(a: Tensor, b: Tensor) -> Tensor:
    """Element-wise GIoU = IoU - (|C| - |A u B|) / |C|, C the enclosing box -> (...)."""
    iou, union, lt, rb = _pair_terms(a, b)
    wh = (rb - lt).clamp(min=0)
    hull = wh[..., 0] * wh[..., 1]
    return iou - (hull - union) / hull.clamp(min=EPS)


def _centre_distance_term(a: Tensor, b: Tensor, lt: Tensor, rb: Tensor) -> Tensor:
    """rho^2(centre_a, centre_b) / c^2, c the diagonal of the enclosing box -> (...)."""
    diag2 = ((rb - lt) ** 2).sum(-1)
    ca = (a[..., :2] + a[..., 2:]) / 2
    cb = (b[..., :2] + b[..., 2:]) / 2
    rho2 = ((ca - cb) ** 2).sum(-1)
    return rho2 / diag2.clamp(min=EPS)


def distance_iou_pairs(a: Tensor, b: Tensor) -> Tensor:
    """Element-wise DIoU = IoU - rho^2 / c^2 (Zheng et al. 2020) -> (...)."""
    iou, _, lt, rb = _pair_terms(a, b)
    return iou - _centre_distance_term(a, b, lt, rb)


def complete_iou_pairs(a: Tensor, b: Tensor) -> Tensor:
    """Element-wise CIoU = IoU - rho^2 / c^2 - alpha * v (Zheng et al. 2021) -> (...).

    v = 4 / pi^2 * (atan(w_b / h_b) - atan(w_a / h_a))^2 and alpha = v / (1 - IoU + v),
    alpha treated as a constant (no gradient), as in the reference implementation and
    torchvision's ``complete_box_iou_loss``. ``b`` is the target.
    """
    iou, _, lt, rb = _pair_terms(a, b)
    dist = _centre_distance_term(a, b, lt, rb)
    wa = a[..., 2] - a[..., 0]
    ha = (a[..., 3] - a[..., 1]).clamp(min=EPS)
    wb = b[..., 2] - b[..., 0]
    hb = (b[..., 3] - b[..., 1]).clamp(min=EPS)
    v = (4 / math.pi**2) * (torch.atan(wb / hb) - torch.atan(wa / ha)) ** 2
    with torch.no_grad():
        alpha = v / (1 - iou + v).clamp(min=EPS)
    return iou - dist - alpha * v
