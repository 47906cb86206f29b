"""COCO's greedy matching of detections to ground truth, vectorized (see artuga.metrics.coco).

Per group (image x category), detections are taken best score first (stable: ties keep
file order) and cut to ``max_det``; each takes the unmatched non-crowd or any crowd GT of
highest IoU >= t (ties to the later GT, non-ignored GTs before ignored ones), exactly as
pycocotools' ``evaluateImg``. All groups, area ranges and IoU thresholds are matched at
once, one numpy step per detection rank.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from artuga.metrics.boxes import coco_pair_iou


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
