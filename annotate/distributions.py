"""Distribution summaries shared by the dataset and capture statistics (pure numpy).

A distribution is {n, mean, min, p5, p25, p50, p75, p95, max} plus a HIST_BINS-bin histogram
{edges, counts} for the page.
"""

from __future__ import annotations

from typing import Any

import numpy as np

HIST_BINS = 20
GRID_CELLS = 8


def summary(values: np.ndarray) -> dict[str, Any]:
    """{n, mean, min, p5, p25, p50, p75, p95, max, hist} of the finite values (None entries when there are none)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not v.size:
        return {"n": 0, "mean": None, "min": None, "p5": None, "p25": None, "p50": None, "p75": None, "p95": None,
                "max": None, "hist": {"edges": [], "counts": []}}
    q = np.percentile(v, [5, 25, 50, 75, 95])
    counts, edges = np.histogram(v, bins=HIST_BINS)
    r = lambda x: round(float(x), 4)  # noqa: E731
    return {"n": int(v.size), "mean": r(v.mean()), "min": r(v.min()), "p5": r(q[0]), "p25": r(q[1]), "p50": r(q[2]),
            "p75": r(q[3]), "p95": r(q[4]), "max": r(v.max()),
            "hist": {"edges": [r(e) for e in edges], "counts": [int(c) for c in counts]}}


def box_stats(boxes: np.ndarray, width: int, height: int) -> dict[str, Any]:
    """Size (px and share of the image side), aspect (w / h), area share and centre (0..1) of (N, 4) xyxy boxes."""
    b = np.asarray(boxes, float).reshape(-1, 4)
    w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
    return {"count": len(b), "image_size": [width, height], "width_px": summary(w), "height_px": summary(h),
            "width_rel": summary(w / width), "height_rel": summary(h / height),
            "aspect": summary(w / np.where(h > 0, h, np.nan)), "area_rel": summary(w * h / (width * height)),
            "centre_x": summary((b[:, 0] + b[:, 2]) / 2 / width), "centre_y": summary((b[:, 1] + b[:, 3]) / 2 / height),
            "centre_grid": centre_grid(b, width, height)}


def centre_grid(boxes: np.ndarray, width: int, height: int, cells: int = GRID_CELLS) -> list[list[int]]:
    """cells x cells counts of box centres over the image (row 0 at the top)."""
    cx = (boxes[:, 0] + boxes[:, 2]) / 2 / width
    cy = (boxes[:, 1] + boxes[:, 3]) / 2 / height
    grid, _, _ = np.histogram2d(cy, cx, bins=cells, range=[[0, 1], [0, 1]])
    return [[int(v) for v in row] for row in grid]


def counts_of(objectness: np.ndarray) -> dict[str, int]:
    o = np.asarray(objectness)
    return {"images": int(o.size), "positives": int((o == 1).sum()), "negatives": int((o == 0).sum()),
            "unlabelled": int((~np.isin(o, (0, 1))).sum())}
