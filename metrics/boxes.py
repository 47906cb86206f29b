"""Box geometry: pure numpy functions on float boxes.

The project's internal format is ``xyxy``: float pixels, continuous coordinates,
``area = (x2 - x1) * (y2 - y1)`` (no +1). COCO files use ``xywh`` (x, y, width,
height). Every function here is vectorized; shapes are in the docstrings.
"""

from __future__ import annotations

import numpy as np


def xyxy_to_xywh(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) xyxy -> (N, 4) xywh (x1, y1, x2 - x1, y2 - y1), float64."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.stack([b[:, 0], b[:, 1], b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]], axis=1)


def xywh_to_xyxy(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) xywh -> (N, 4) xyxy (x, y, x + w, y + h), float64."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.stack([b[:, 0], b[:, 1], b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]], axis=1)


def box_area(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) xyxy -> (N,) area ``(x2-x1)*(y2-y1)``; degenerate (inverted) boxes give 0."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of (N, 4) xyxy boxes ``a`` and (M, 4) xyxy boxes ``b`` -> (N, M).

    Zero where the union is empty (two degenerate boxes) instead of NaN.
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    iw = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    ih = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    inter = np.clip(iw, 0, None) * np.clip(ih, 0, None)
    union = box_area(a)[:, None] + box_area(b)[None, :] - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    return iou


def paired_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise IoU of (N, 4) xyxy boxes ``a[i]`` and ``b[i]`` -> (N,); 0 for an empty union."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    iw = np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0])
    ih = np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1])
    inter = np.clip(iw, 0, None) * np.clip(ih, 0, None)
    union = box_area(a) + box_area(b) - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def coco_pair_iou(dt_xywh: np.ndarray, gt_xywh: np.ndarray, iscrowd: np.ndarray | None = None) -> np.ndarray:
    """Row-wise IoU exactly as pycocotools' ``maskApi.c:bbIou`` computes it -> (N,).

    ``dt_xywh``, ``gt_xywh``: (N, 4) xywh boxes (pairs, row i with row i);
    ``iscrowd``: (N,) bool, for a crowd ground truth the union is the detection's
    area alone. Same floating-point operations in the same order as the C code
    (``w = min(dx+dw, gx+gw) - max(dx, gx)``; 0 when ``w <= 0`` or ``h <= 0``),
    so results are bit-identical to pycocotools.
    """
    d = np.asarray(dt_xywh, dtype=np.float64).reshape(-1, 4)
    g = np.asarray(gt_xywh, dtype=np.float64).reshape(-1, 4)
    da = d[:, 2] * d[:, 3]
    ga = g[:, 2] * g[:, 3]
    w = np.minimum(d[:, 2] + d[:, 0], g[:, 2] + g[:, 0]) - np.maximum(d[:, 0], g[:, 0])
    h = np.minimum(d[:, 3] + d[:, 1], g[:, 3] + g[:, 1]) - np.maximum(d[:, 1], g[:, 1])
    ok = (w > 0) & (h > 0)
    inter = w * h
    union = da + ga - inter
    if iscrowd is not None:
        union = np.where(np.asarray(iscrowd, dtype=bool), da, union)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(ok, inter / np.where(ok, union, 1.0), 0.0)
    return out
