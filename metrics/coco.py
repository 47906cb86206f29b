"""COCO bbox evaluation in pure, vectorized numpy, with pycocotools' exact semantics.

This reimplements ``pycocotools.cocoeval.COCOeval`` for ``iouType='bbox'``
(``evaluate()`` + ``accumulate()`` + ``summarize()``) without the per-image
Python loops, and without depending on pycocotools. Every rule is kept:

- evaluated images are the GT file's ``images`` (sorted unique ids), categories
  its ``categories`` (sorted unique ids); annotations and detections of other
  categories are ignored; a detection on an image the GT does not list is an error;
- GT ``area`` is taken from the annotation's ``area`` field, a detection's area is
  ``w * h`` of its bbox (as ``COCO.loadRes`` sets it); IoU is computed from the
  bboxes exactly like ``maskApi.c:bbIou`` (crowd GT: union = detection area);
- a GT is ignored when ``iscrowd`` or its area is outside the area range
  (``[lo, hi]`` inclusive); per image and category the detections are sorted by
  score with a stable mergesort (ties keep file order) and cut to ``maxDets[-1]``
  before matching; matching is COCO's greedy one (each detection, best score
  first, takes the unmatched non-crowd or any crowd GT of highest IoU >= t, ties
  to the later GT, non-ignored GTs before ignored ones); an unmatched detection
  outside the area range is ignored; detections on images without GT are false
  positives;
- ``accumulate`` concatenates per category the first ``maxDet`` detections of every
  image (images in id order), sorts them by score with a stable mergesort, takes
  cumulative TP/FP, precision ``tp / (tp + fp + eps)``, its right-to-left running
  max, and samples it at 101 recall points with ``searchsorted(side='left')``;
  ``-1`` marks settings without any non-ignored GT;
- pycocotools quirks are reproduced too: a GT annotation whose ``id`` is 0 counts
  as "not matched" when TP/FP are taken (``dtm`` stores the GT id), and GT
  annotations sharing an ``id`` all resolve to the last one in the file
  (``COCO.anns`` is a dict keyed by id).

The greedy matching (artuga.metrics.coco_match) is vectorized over all images,
categories, area ranges and IoU thresholds at once by walking detection ranks (the
k-th best detection of every image/category is matched in one numpy step), so the
cost is O(max detections per image) numpy calls instead of one Python loop per image.
The COCO JSON files are read by artuga.metrics.coco_files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from artuga.metrics.coco_match import greedy_match

STAT_KEYS = ["AP", "AP50", "AP75", "APs", "APm", "APl", "AR1", "AR10", "AR100", "ARs", "ARm", "ARl"]
AREA_LABELS = ["all", "small", "medium", "large"]


def _iou_thresholds() -> np.ndarray:
    # Same construction as pycocotools (np.arange would drift).
    return np.linspace(0.5, 0.95, int(np.round((0.95 - 0.5) / 0.05)) + 1, endpoint=True)


def _recall_thresholds() -> np.ndarray:
    return np.linspace(0.0, 1.00, int(np.round((1.00 - 0.0) / 0.01)) + 1, endpoint=True)


@dataclass
class CocoParams:
    """Evaluation parameters; defaults are pycocotools' ``Params(iouType='bbox')``."""

    iou_thrs: np.ndarray = field(default_factory=_iou_thresholds)
    rec_thrs: np.ndarray = field(default_factory=_recall_thresholds)
    max_dets: list[int] = field(default_factory=lambda: [1, 10, 100])
    area_rng: list[tuple[float, float]] = field(
        default_factory=lambda: [(0.0, 1e5**2), (0.0, 32.0**2), (32.0**2, 96.0**2), (96.0**2, 1e5**2)])
    area_lbl: list[str] = field(default_factory=lambda: list(AREA_LABELS))


@dataclass
class CocoGroundTruth:
    """Ground truth as arrays (G annotations over I images and K categories).

    image_ids: (I,) evaluated image ids, sorted; cat_ids: (K,) category ids, sorted;
    image, cat: (G,) int indices into those; bbox: (G, 4) xywh float64;
    area: (G,) float64 (the annotation's ``area``); iscrowd: (G,) bool;
    ann_id: (G,) float64 annotation ids (only ``== 0`` matters, see module doc).
    Annotations are in pycocotools' order (images in id order, then file order).
    """

    image_ids: np.ndarray
    cat_ids: np.ndarray
    image: np.ndarray
    cat: np.ndarray
    bbox: np.ndarray
    area: np.ndarray
    iscrowd: np.ndarray
    ann_id: np.ndarray


@dataclass
class CocoDetections:
    """Detections as arrays (D rows): image, cat (D,) indices into the GT's image_ids /
    cat_ids; bbox (D, 4) xywh float64; score (D,) float64. Row order = file order."""

    image: np.ndarray
    cat: np.ndarray
    bbox: np.ndarray
    score: np.ndarray


@dataclass
class CocoResult:
    """precision: (T, R, K, A, M); recall: (T, K, A, M); stats: (12,) or empty when
    the parameters are not the default ones."""

    params: CocoParams
    precision: np.ndarray
    recall: np.ndarray
    stats: np.ndarray

    def stats_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(STAT_KEYS, self.stats, strict=True)}


def _area_out(area: np.ndarray, area_rng: list[tuple[float, float]]) -> np.ndarray:
    """(N,) areas -> (A, N) bool: outside ``[lo, hi]``."""
    lo = np.array([a[0] for a in area_rng], dtype=np.float64)[:, None]
    hi = np.array([a[1] for a in area_rng], dtype=np.float64)[:, None]
    return (area[None, :] < lo) | (area[None, :] > hi)


def evaluate_coco(gt: CocoGroundTruth, dt: CocoDetections, params: CocoParams | None = None) -> CocoResult:
    """COCOeval(bbox).evaluate(); accumulate(); summarize() on arrays.

    Returns precision (T, R, K, A, M), recall (T, K, A, M) and the 12 stats
    (only with the default area ranges and maxDets; otherwise ``stats`` is empty).
    """
    p = params or CocoParams()
    max_dets = sorted(int(m) for m in p.max_dets)
    n_cat = len(gt.cat_ids)
    t_count, r_count, a_count, m_count = len(p.iou_thrs), len(p.rec_thrs), len(p.area_rng), len(max_dets)
    gt_crowd = np.asarray(gt.iscrowd, dtype=bool)
    gt_ignore = _area_out(np.asarray(gt.area, dtype=np.float64), p.area_rng) | gt_crowd[None, :]
    gt_group = gt.image.astype(np.int64) * n_cat + gt.cat
    dt_group = dt.image.astype(np.int64) * n_cat + dt.cat
    dt_bbox = np.asarray(dt.bbox, dtype=np.float64).reshape(-1, 4)
    dt_score = np.asarray(dt.score, dtype=np.float64)
    m = greedy_match(gt_group, np.asarray(gt.bbox, dtype=np.float64).reshape(-1, 4), gt_ignore, gt_crowd,
                     dt_group, dt_bbox, dt_score, p.iou_thrs, max_dets[-1])
    keep = m.keep
    d_area = dt_bbox[keep, 2] * dt_bbox[keep, 3]
    d_out = _area_out(d_area, p.area_rng)  # (A, D')
    d_cat = dt.cat[keep]
    d_img = dt.image[keep]
    d_score = dt_score[keep]
    gt_nonzero = np.asarray(gt.ann_id, dtype=np.float64) != 0

    precision = -np.ones((t_count, r_count, n_cat, a_count, m_count))
    recall = -np.ones((t_count, n_cat, a_count, m_count))
    # Accumulation order: category, then score (desc), ties by image (id order), then rank.
    order = np.lexsort((m.rank, d_img, -d_score, d_cat))
    rec_thrs = np.asarray(p.rec_thrs, dtype=np.float64)
    eps = np.spacing(1)
    for a in range(a_count):
        npig = np.bincount(gt.cat[~gt_ignore[a]], minlength=n_cat)
        mt = m.match[:, a, :]
        hit = mt >= 0
        mclip = np.where(hit, mt, 0)
        dtm = hit & gt_nonzero[mclip] if len(gt_nonzero) else hit
        dt_ig = (hit & gt_ignore[a][mclip] if len(gt_nonzero) else hit) | (~dtm & d_out[a][None, :])
        tps = (dtm & ~dt_ig)[:, order]
        fps = (~dtm & ~dt_ig)[:, order]
        rank_o = m.rank[order]
        cat_o = d_cat[order]
        for mi, max_det in enumerate(max_dets):
            sel = rank_o < max_det
            tp_m, fp_m, cat_m = tps[:, sel], fps[:, sel], cat_o[sel]
            cuts = np.searchsorted(cat_m, np.arange(n_cat + 1), side="left")
            for k in np.flatnonzero(npig > 0):
                lo, hi = cuts[k], cuts[k + 1]
                nd = hi - lo
                if nd == 0:
                    recall[:, k, a, mi] = 0
                    precision[:, :, k, a, mi] = 0
                    continue
                tp = np.cumsum(tp_m[:, lo:hi], axis=1).astype(float)
                fp = np.cumsum(fp_m[:, lo:hi], axis=1).astype(float)
                rc = tp / npig[k]
                pr = tp / (fp + tp + eps)
                recall[:, k, a, mi] = rc[:, -1]
                env = np.maximum.accumulate(pr[:, ::-1], axis=1)[:, ::-1]
                for t in range(t_count):
                    inds = np.searchsorted(rc[t], rec_thrs, side="left")
                    ok = inds < nd
                    q = np.zeros(r_count)
                    q[ok] = env[t, inds[ok]]
                    precision[t, :, k, a, mi] = q
    default = (max_dets == [1, 10, 100] and len(p.area_rng) == 4 and list(p.area_lbl) == AREA_LABELS)
    stats = _summarize(precision, recall, p, max_dets) if default else np.zeros(0)
    return CocoResult(p, precision, recall, stats)


def _summarize(precision: np.ndarray, recall: np.ndarray, p: CocoParams, max_dets: list[int]) -> np.ndarray:
    """pycocotools' ``_summarizeDets`` (same selection and mean)."""

    def one(ap: int, iou_thr: float | None = None, area: str = "all", md: int = 100) -> float:
        aind = [i for i, lbl in enumerate(p.area_lbl) if lbl == area]
        mind = [i for i, v in enumerate(max_dets) if v == md]
        if ap == 1:
            s = precision
            if iou_thr is not None:
                s = s[np.where(iou_thr == p.iou_thrs)[0]]
            s = s[:, :, :, aind, mind]
        else:
            s = recall
            if iou_thr is not None:
                s = s[np.where(iou_thr == p.iou_thrs)[0]]
            s = s[:, :, aind, mind]
        valid = s[s > -1]
        return -1.0 if len(valid) == 0 else float(np.mean(valid))

    md = max_dets
    return np.array([
        one(1), one(1, 0.5, md=md[2]), one(1, 0.75, md=md[2]),
        one(1, area="small", md=md[2]), one(1, area="medium", md=md[2]), one(1, area="large", md=md[2]),
        one(0, md=md[0]), one(0, md=md[1]), one(0, md=md[2]),
        one(0, area="small", md=md[2]), one(0, area="medium", md=md[2]), one(0, area="large", md=md[2]),
    ])


def single_class_precision(
    gt_image: np.ndarray,
    gt_xywh: np.ndarray,
    dt_image: np.ndarray,
    dt_xywh: np.ndarray,
    dt_score: np.ndarray,
    n_images: int,
    max_det: int = 100,
) -> np.ndarray:
    """COCO's interpolated precision (T=10 IoU thresholds, R=101 recall points) -> (T, R).

    One category, area 'all', ``maxDets = max_det``. gt_image: (G,) image index in
    [0, n_images); gt_xywh: (G, 4) (area = w*h, no crowd); dt_image: (D,);
    dt_xywh: (D, 4); dt_score: (D,). All -1 when there is no ground truth.
    """
    gt_xywh = np.asarray(gt_xywh, dtype=np.float64).reshape(-1, 4)
    gt = CocoGroundTruth(
        image_ids=np.arange(n_images), cat_ids=np.array([1]),
        image=np.asarray(gt_image, dtype=np.int64), cat=np.zeros(len(gt_xywh), dtype=np.int64),
        bbox=gt_xywh, area=gt_xywh[:, 2] * gt_xywh[:, 3], iscrowd=np.zeros(len(gt_xywh), dtype=bool),
        ann_id=np.arange(1, len(gt_xywh) + 1, dtype=np.float64))
    dt = CocoDetections(image=np.asarray(dt_image, dtype=np.int64),
                        cat=np.zeros(len(dt_image), dtype=np.int64),
                        bbox=np.asarray(dt_xywh, dtype=np.float64).reshape(-1, 4),
                        score=np.asarray(dt_score, dtype=np.float64))
    params = CocoParams(max_dets=[max_det], area_rng=[(0.0, 1e5**2)], area_lbl=["all"])
    return evaluate_coco(gt, dt, params).precision[:, :, 0, 0, 0]


def ap_from_precision(prec: np.ndarray) -> tuple[float, float]:
    """(T, R) interpolated precision -> (AP50, AP50:95) as pycocotools averages them (-1: no GT)."""
    if (prec <= -1).all():
        return -1.0, -1.0
    ap50 = prec[0][prec[0] > -1]
    allp = prec[prec > -1]
    return float(np.mean(ap50)), float(np.mean(allp))


def single_class_ap(*args: Any, **kwargs: Any) -> tuple[float, float]:
    """(AP50, AP50:95) for one category, area 'all', ``maxDets = max_det``.

    Arguments and shapes as :func:`single_class_precision`. Equals pycocotools' ``stats[1]`` and
    ``stats[0]`` for the same boxes with image ids numbered in index order and
    detections in row order. -1 when there is no ground truth (as COCO).
    """
    return ap_from_precision(single_class_precision(*args, **kwargs))
