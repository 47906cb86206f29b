"""The reference side of the COCO checks, shared by tests and benchmarks/bench_eval.py.

``to_coco`` turns labels.csv / predictions.csv rows into COCO dicts the way docs/metrics.md
documents (images numbered 1.. in labels order, area = w*h, predictions in row order), written
independently of ``artuga.metrics.coco_files`` so that pycocotools run on its output checks our
numbers rather than our conversion. ``published_fixture`` names the files and expected stats of the
public COCO fixtures under ARTUGA_TEST_DATA/coco.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

FIXTURES = ("val2014_100", "small")


def to_coco(labels: Any, preds: Any) -> tuple[dict, list[dict]]:
    """(labels, predictions) DataFrames -> (ground-truth dict, list of detection dicts)."""
    import pandas as pd

    ids = {n: i + 1 for i, n in enumerate(pd.unique(labels["image"]))}
    anns = []
    for r in labels.itertuples():
        if r.objectness == 1:
            w, h = r.xmax - r.xmin, r.ymax - r.ymin
            anns.append({"id": len(anns) + 1, "image_id": ids[r.image], "category_id": 1,
                         "bbox": [r.xmin, r.ymin, w, h], "area": w * h, "iscrowd": 0})
    gt = {"images": [{"id": i} for i in ids.values()], "categories": [{"id": 1}], "annotations": anns}
    dts = [{"image_id": ids[r.image], "category_id": 1, "score": r.score,
            "bbox": [r.xmin, r.ymin, r.xmax - r.xmin, r.ymax - r.ymin]} for r in preds.itertuples()]
    return gt, dts


def published_fixture(test_data: Path, case: str) -> tuple[Path, Path, list[float], list[str]]:
    """(gt.json, dt.json, the 12 expected bbox stats, their names in order) of one published fixture."""
    root = test_data / "coco" / case
    expected = json.loads((root / "expected_stats.json").read_text())
    order = expected["stats_order"]
    if case == "small":
        return root / "gt.json", root / "dt.json", expected["expected"]["bbox"], order
    return (root / "instances_val2014_100.json", root / "instances_val2014_fakebbox100_results.json",
            expected["expected_bbox"], order)
