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

The greedy matching is vectorized over all images, categories, area ranges and
IoU thresholds at once by walking detection ranks (the k-th best detection of
every image/category is matched in one numpy step), so the cost is
O(max detections per image) numpy calls instead of one Python loop per image.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError
from artuga.metrics.boxes import coco_pair_iou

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


# --------------------------------------------------------------------------- matching


@dataclass
class _Matching:
    """Per-detection results of the greedy matching.

    keep: (D',) indices of kept detections (rank < maxDets[-1]) in group/rank order;
    rank: (D',) rank within its image/category; match: (T, A, D') matched GT index or -1.
    """

    keep: np.ndarray
    rank: np.ndarray
    match: np.ndarray


def greedy_match(
    gt_group: np.ndarray,
    gt_bbox: np.ndarray,
    gt_ignore: np.ndarray,
    gt_crowd: np.ndarray,
    dt_group: np.ndarray,
    dt_bbox: np.ndarray,
    dt_score: np.ndarray,
    iou_thrs: np.ndarray,
    max_det: int | None,
) -> _Matching:
    """COCO's greedy matching, vectorized over groups, area ranges and thresholds.

    gt_group: (G,) int group key (image x category) of each GT; gt_bbox: (G, 4) xywh;
    gt_ignore: (A, G) bool ignore flag per area range; gt_crowd: (G,) bool;
    dt_group: (D,) int; dt_bbox: (D, 4) xywh; dt_score: (D,) float;
    iou_thrs: (T,); max_det: keep the best ``max_det`` detections per group (None: all).
    """
    n_gt = len(gt_group)
    a_count = gt_ignore.shape[0]
    t_count = len(iou_thrs)
    # Detections: stable sort by (group, -score): ties keep file order (pycocotools' mergesort).
    order = np.lexsort((-dt_score, dt_group)) if len(dt_group) else np.zeros(0, dtype=np.int64)
    g_sorted = dt_group[order]
    starts = np.flatnonzero(np.r_[True, g_sorted[1:] != g_sorted[:-1]]) if len(order) else np.zeros(0, int)
    group_start = np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    rank = np.arange(len(order)) - group_start
    if max_det is not None:
        sel = rank < max_det
        order, rank, g_sorted = order[sel], rank[sel], g_sorted[sel]
    n_dt = len(order)
    match = np.full((t_count, a_count, n_dt), -1, dtype=np.int64)
    if n_dt == 0 or n_gt == 0:
        return _Matching(order, rank, match)

    # GTs grouped (stable: file order within a group).
    gorder = np.argsort(gt_group, kind="stable")
    gg = gt_group[gorder]
    gs = np.searchsorted(gg, g_sorted, side="left")
    ge = np.searchsorted(gg, g_sorted, side="right")
    npair = ge - gs
    total = int(npair.sum())
    if total == 0:
        return _Matching(order, rank, match)
    # All (detection, GT) pairs of the same group, detection-major.
    pair_dt = np.repeat(np.arange(n_dt), npair)
    pair_off = np.arange(total) - np.repeat(np.cumsum(npair) - npair, npair)
    pair_gpos = np.repeat(gs, npair) + pair_off  # position in gorder
    pair_g = gorder[pair_gpos]  # GT index
    iou = coco_pair_iou(dt_bbox[order[pair_dt]], gt_bbox[pair_g], gt_crowd[pair_g])
    # Lexicographic key (non-ignored, IoU, later GT) packed in one int64.
    uniq, iou_rank = np.unique(iou, return_inverse=True)
    gbase = int(npair.max())
    ibase = (len(uniq) + 1) * gbase
    base = iou_rank.astype(np.int64) * gbase + pair_off
    # Process ranks in order; pairs of one rank are contiguous after a stable sort.
    pr = rank[pair_dt]
    porder = np.argsort(pr, kind="stable")
    pr_sorted = pr[porder]
    bounds = np.searchsorted(pr_sorted, np.arange(int(pr_sorted[-1]) + 2), side="left")
    matched = np.zeros((t_count, a_count, n_gt), dtype=bool)
    thr = np.asarray(iou_thrs, dtype=np.float64)
    thr_eff = np.minimum(thr, 1 - 1e-10)[:, None, None]
    for r in range(len(bounds) - 1):
        lo, hi = bounds[r], bounds[r + 1]
        if lo == hi:
            continue
        p = porder[lo:hi]
        g = pair_g[p]
        d = pair_dt[p]
        eligible = ~matched[:, :, g] | gt_crowd[g]  # (T, A, P)
        valid = eligible & (iou[p] >= thr_eff)
        key = base[p][None, None, :] + (~gt_ignore[:, g]).astype(np.int64)[None, :, :] * ibase
        key = np.where(valid, key, -1)
        seg = np.flatnonzero(np.r_[True, d[1:] != d[:-1]])
        best = np.maximum.reduceat(key, seg, axis=2)  # (T, A, n)
        dts = d[seg]
        hit = best >= 0
        gidx = gorder[gs[dts][None, None, :] + np.where(hit, best % gbase, 0)]
        gidx = np.where(hit, gidx, -1)
        match[:, :, dts] = gidx
        ti, ai, ni = np.nonzero(hit)
        matched[ti, ai, gidx[ti, ai, ni]] = True
    return _Matching(order, rank, match)


# ------------------------------------------------------------------------- evaluation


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


def single_class_ap(
    gt_image: np.ndarray,
    gt_xywh: np.ndarray,
    dt_image: np.ndarray,
    dt_xywh: np.ndarray,
    dt_score: np.ndarray,
    n_images: int,
    max_det: int = 100,
) -> tuple[float, float]:
    """(AP50, AP50:95) for one category, area 'all', ``maxDets = max_det``.

    Shapes as :func:`single_class_precision`. Equals pycocotools' ``stats[1]`` and
    ``stats[0]`` for the same boxes with image ids numbered in index order and
    detections in row order. -1 when there is no ground truth (as COCO).
    """
    return ap_from_precision(single_class_precision(gt_image, gt_xywh, dt_image, dt_xywh, dt_score, n_images,
                                                    max_det))


# ----------------------------------------------------------------------------- files


def _load_json(path: Path) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError as exc:
        raise DataError("file not found", path) from exc
    except json.JSONDecodeError as exc:
        raise DataError(f"not valid JSON ({exc.msg} at line {exc.lineno})", path) from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read ({exc})", path) from exc


def _ids(values: list[Any], what: str, path: Path) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype == object or arr.ndim != 1:
        raise DataError(f"{what} ids must all be integers (or all strings)", path)
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise DataError(f"{what} ids must be integers", path)
        arr = arr.astype(np.int64)
    return arr


def _boxes(rows: list[Any], path: Path, what: str) -> np.ndarray:
    try:
        b = np.array(rows, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{what}: every bbox must be a list of 4 numbers [x, y, w, h]", path) from exc
    if b.size == 0:
        return b.reshape(0, 4)
    if b.ndim != 2 or b.shape[1] != 4:
        raise DataError(f"{what}: every bbox must be a list of 4 numbers [x, y, w, h]", path)
    bad = ~np.isfinite(b).all(axis=1)
    if bad.any():
        raise DataError(f"{what} {int(np.flatnonzero(bad)[0])}: bbox has a NaN or infinite value", path)
    return b


def load_coco_gt(path: str | Path) -> CocoGroundTruth:
    """Read a COCO ground-truth JSON (``images``, ``categories``, ``annotations``).

    ``area`` is required on each annotation (COCO takes it from there); ``iscrowd``
    defaults to 0 and ``id`` to the 1-based position when absent.
    """
    path = Path(path)
    data = _load_json(path)
    if not isinstance(data, dict) or "images" not in data or "annotations" not in data:
        raise DataError("not a COCO ground-truth file (needs 'images' and 'annotations')", path)
    try:
        img_ids_all = _ids([im["id"] for im in data["images"]], "image", path)
        cats = data.get("categories", [])
        cat_ids_all = _ids([c["id"] for c in cats], "category", path)
    except (KeyError, TypeError) as exc:
        raise DataError("every image and category needs an 'id'", path) from exc
    anns = data["annotations"]
    if not isinstance(anns, list):
        raise DataError("'annotations' must be a list", path)
    image_ids = np.unique(img_ids_all)
    cat_ids = np.unique(cat_ids_all)
    n = len(anns)
    try:
        a_img = _ids([a["image_id"] for a in anns], "annotation image", path) if n else np.zeros(0, int)
        a_cat = _ids([a["category_id"] for a in anns], "annotation category", path) if n else np.zeros(0, int)
        a_area = np.array([a["area"] for a in anns], dtype=np.float64)
        a_crowd = np.array([bool(a.get("iscrowd", 0)) for a in anns], dtype=bool)
        a_id = np.array([a.get("id", i + 1) for i, a in enumerate(anns)])
        a_box = _boxes([a["bbox"] for a in anns], path, "annotation")
    except KeyError as exc:
        raise DataError(f"every annotation needs {exc.args[0]!r}", path) from exc
    except (TypeError, ValueError) as exc:
        raise DataError(f"malformed annotation ({exc})", path) from exc
    a_id_f = a_id.astype(np.float64) if a_id.dtype.kind in "iuf" else np.ones(n)
    # pycocotools order: images in id order, then file order.
    ii = _index_of(image_ids, a_img)
    ci = _index_of(cat_ids, a_cat)
    sel = np.flatnonzero((ii >= 0) & (ci >= 0))
    sel = sel[np.argsort(ii[sel], kind="stable")]
    # COCO.anns is keyed by id: annotations sharing an id all resolve to the last one.
    if n:
        _, inv = np.unique(a_id, return_inverse=True)
        last = np.zeros(inv.max() + 1, dtype=np.int64)
        last[inv] = np.arange(n)  # later rows overwrite earlier ones
        src = last[inv[sel]]
        src = src[(ii[src] >= 0) & (ci[src] >= 0)]
    else:
        src = sel
    return CocoGroundTruth(image_ids=image_ids, cat_ids=cat_ids, image=ii[src], cat=ci[src], bbox=a_box[src],
                           area=a_area[src], iscrowd=a_crowd[src], ann_id=a_id_f[src])


def _index_of(sorted_ids: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Index of each value in ``sorted_ids``, -1 when absent."""
    if len(values) == 0:
        return np.zeros(0, dtype=np.int64)
    if len(sorted_ids) == 0:
        return np.full(len(values), -1, dtype=np.int64)
    try:
        pos = np.searchsorted(sorted_ids, values)
    except TypeError:
        return np.full(len(values), -1, dtype=np.int64)
    pos_c = np.minimum(pos, len(sorted_ids) - 1)
    return np.where(sorted_ids[pos_c] == values, pos_c, -1).astype(np.int64)


def load_coco_dt(path: str | Path, gt: CocoGroundTruth) -> CocoDetections:
    """Read a COCO results JSON (a list of ``image_id, category_id, bbox, score``).

    A detection on an image the ground truth does not list is an error (pycocotools
    asserts); detections of categories the ground truth does not list are dropped.
    """
    path = Path(path)
    data = _load_json(path)
    if isinstance(data, dict) and "annotations" in data:
        data = data["annotations"]
    if not isinstance(data, list):
        raise DataError("a COCO results file is a JSON list of detections", path)
    if len(data) == 0:
        z = np.zeros(0, dtype=np.int64)
        return CocoDetections(z, z, np.zeros((0, 4)), np.zeros(0))
    try:
        img = _ids([d["image_id"] for d in data], "detection image", path)
        cat = _ids([d["category_id"] for d in data], "detection category", path)
        score = np.array([d["score"] for d in data], dtype=np.float64)
        box = _boxes([d["bbox"] for d in data], path, "detection")
    except KeyError as exc:
        raise DataError(f"every detection needs {exc.args[0]!r} (only bbox results are supported)",
                        path) from exc
    except (TypeError, ValueError) as exc:
        raise DataError(f"malformed detection ({exc})", path) from exc
    bad = ~np.isfinite(score)
    if bad.any():
        raise DataError(f"detection {int(np.flatnonzero(bad)[0])}: score is not a finite number", path)
    ii = _index_of(gt.image_ids, img)
    if (ii < 0).any():
        i = int(np.flatnonzero(ii < 0)[0])
        raise DataError(f"detection {i}: image_id {img[i].item()!r} is not in the ground truth's images", path)
    ci = _index_of(gt.cat_ids, cat)
    keep = np.flatnonzero(ci >= 0)
    keep = keep[np.argsort(ii[keep], kind="stable")]
    return CocoDetections(image=ii[keep], cat=ci[keep], bbox=box[keep], score=score[keep])


def evaluate_coco_files(gt_path: str | Path, dt_path: str | Path) -> dict[str, float]:
    """The 12 COCOeval bbox stats of two COCO files, keyed by STAT_KEYS."""
    gt = load_coco_gt(gt_path)
    dt = load_coco_dt(dt_path, gt)
    return evaluate_coco(gt, dt).stats_dict()
