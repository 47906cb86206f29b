"""artuga.metrics.coco against pycocotools (dev extra) and the published fixtures."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from artuga.core.errors import DataError
from artuga.metrics import evaluate
from artuga.metrics.coco import STAT_KEYS
from artuga.metrics.coco_files import evaluate_coco_files, load_coco_dt, load_coco_gt
from coco_oracle import published_fixture, to_coco
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

try:
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval
except ImportError:  # pragma: no cover - dev extra
    COCO = None

needs_pycocotools = pytest.mark.skipif(COCO is None, reason="pycocotools (dev extra) is not installed")


def pycoco_stats(gt: dict, dts: list[dict]) -> np.ndarray:
    """COCOeval(bbox) stats of in-memory dicts (silenced)."""
    with contextlib.redirect_stdout(io.StringIO()):
        coco = COCO()
        coco.dataset = json.loads(json.dumps(gt))
        coco.createIndex()
        res = coco.loadRes(json.loads(json.dumps(dts)))
        ev = COCOeval(coco, res, "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return np.asarray(ev.stats)


def random_case(rng: np.random.Generator, n_images: int, max_preds: int, grid: bool) -> tuple[pd.DataFrame,
                                                                                              pd.DataFrame]:
    """Negatives, 1-2 boxes per positive, 0..max_preds predictions per image, tied scores, near-misses."""
    lab, pr = [], []
    for i in range(n_images):
        k = int(rng.integers(0, 3))
        boxes = []
        if k == 0:
            lab.append((f"im{i}", np.nan, np.nan, np.nan, np.nan, 0))
        for _ in range(k):
            x, y = rng.integers(0, 60, 2) if grid else rng.uniform(0, 60, 2)
            w, h = rng.integers(2, 30, 2) if grid else rng.uniform(2, 30, 2)
            boxes.append((x, y, w, h))
            lab.append((f"im{i}", x, y, x + w, y + h, 1))
        for _ in range(int(rng.integers(0, max_preds + 1))):
            if boxes and rng.random() < 0.6:
                x, y, w, h = boxes[int(rng.integers(len(boxes)))]
                j = rng.integers(-4, 5, 4) if grid else rng.normal(0, 3, 4)
                x, y, w, h = x + j[0], y + j[1], max(w + j[2], 1), max(h + j[3], 1)
            else:
                x, y = rng.integers(0, 60, 2) if grid else rng.uniform(0, 60, 2)
                w, h = rng.integers(2, 30, 2) if grid else rng.uniform(2, 30, 2)
            score = float(rng.choice([0.25, 0.5, 0.75])) if rng.random() < 0.4 else float(rng.random())
            pr.append((f"im{i}", score, x, y, x + w, y + h))
    labels = pd.DataFrame(lab, columns=["image", "xmin", "ymin", "xmax", "ymax", "objectness"])
    preds = pd.DataFrame(pr, columns=["image", "score", "xmin", "ymin", "xmax", "ymax"])
    return (labels.astype({c: float for c in ["xmin", "ymin", "xmax", "ymax"]}),
            preds.astype({c: float for c in ["score", "xmin", "ymin", "xmax", "ymax"]}))


@needs_pycocotools
@pytest.mark.parametrize("seed", range(40))
def test_ap_equals_pycocotools_on_random_cases(seed):
    rng = np.random.default_rng(seed)
    labels, preds = random_case(rng, int(rng.integers(1, 40)), 4, grid=seed % 2 == 0)
    if len(preds) == 0:
        preds = pd.DataFrame([(labels["image"].iloc[0], 0.5, 0.0, 0.0, 5.0, 5.0)], columns=preds.columns)
    ref = pycoco_stats(*to_coco(labels, preds))
    ours = evaluate(labels, preds)
    assert abs(ours["ap50"] - ref[1]) <= 1e-6
    assert abs(ours["ap50_95"] - ref[0]) <= 1e-6


@needs_pycocotools
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 25), max_preds=st.integers(1, 6))
def test_ap_equals_pycocotools_hypothesis(seed, n, max_preds):
    labels, preds = random_case(np.random.default_rng(seed), n, max_preds, grid=True)
    if len(preds) == 0:
        return
    ref = pycoco_stats(*to_coco(labels, preds))
    ours = evaluate(labels, preds)
    assert abs(ours["ap50"] - ref[1]) <= 1e-6
    assert abs(ours["ap50_95"] - ref[0]) <= 1e-6


def multi_case(rng: np.random.Generator) -> tuple[dict, list[dict]]:
    """Several categories, crowd regions, areas off the boxes, shared/zero annotation ids, >100 detections."""
    cats = [3, 7, 9][: int(rng.integers(1, 4))]
    images = [{"id": int(i)} for i in rng.choice(1000, int(rng.integers(1, 10)), replace=False)]
    anns = []
    for im in images:
        for _ in range(int(rng.integers(0, 6))):
            x, y = rng.uniform(0, 200, 2)
            w, h = rng.uniform(1, 150, 2)
            aid = int(rng.integers(0, 3)) if rng.random() < 0.1 else len(anns) + 1
            anns.append({"id": aid, "image_id": im["id"], "category_id": int(rng.choice([*cats, 99])),
                         "bbox": [x, y, w, h], "area": float(w * h * rng.uniform(0.5, 1.5)),
                         "iscrowd": int(rng.random() < 0.15)})
    dts = []
    for im in images:
        many = rng.random() < 0.1
        for _ in range(int(rng.integers(100, 130)) if many else int(rng.integers(0, 25))):
            if anns and rng.random() < 0.5:
                a = anns[int(rng.integers(len(anns)))]
                x, y, w, h = np.array(a["bbox"]) + rng.normal(0, 8, 4)
            else:
                x, y = rng.uniform(0, 200, 2)
                w, h = rng.uniform(1, 150, 2)
            s = float(rng.choice([0.25, 0.5, 0.75])) if rng.random() < 0.4 else float(rng.random())
            dts.append({"image_id": im["id"], "category_id": int(rng.choice(cats)),
                        "bbox": [float(x), float(y), float(w), float(h)], "score": s})
    return {"images": images, "categories": [{"id": c} for c in cats], "annotations": anns}, dts


@needs_pycocotools
@pytest.mark.parametrize("seed", range(30))
def test_full_cocoeval_equals_pycocotools(seed, tmp_path):
    gt, dts = multi_case(np.random.default_rng(seed))
    if not dts:
        dts = [{"image_id": gt["images"][0]["id"], "category_id": gt["categories"][0]["id"],
                "bbox": [0, 0, 10, 10], "score": 0.5}]
    (tmp_path / "gt.json").write_text(json.dumps(gt))
    (tmp_path / "dt.json").write_text(json.dumps(dts))
    ref = pycoco_stats(gt, dts)
    ours = np.array(list(evaluate_coco_files(tmp_path / "gt.json", tmp_path / "dt.json").values()))
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", ["val2014_100", "small"])
def test_published_fixtures(test_data, case):
    gt, dt, want, order = published_fixture(test_data, case)
    stats = evaluate_coco_files(gt, dt)
    assert list(stats) == STAT_KEYS == order
    np.testing.assert_allclose(list(stats.values()), want, rtol=0, atol=1e-10)


def write(path: Path, obj) -> Path:
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def test_empty_results_give_zero_ap(tmp_path):
    gt = write(tmp_path / "gt.json", {"images": [{"id": 1}], "categories": [{"id": 1}], "annotations": [
        {"id": 1, "image_id": 1, "category_id": 1, "bbox": [0, 0, 10, 10], "area": 100, "iscrowd": 0}]})
    stats = evaluate_coco_files(gt, write(tmp_path / "dt.json", []))
    assert stats["AP"] == 0.0 and stats["AR100"] == 0.0 and stats["APl"] == -1.0


def test_bad_coco_files(tmp_path):
    gt_obj = {"images": [{"id": 1}], "categories": [{"id": 1}], "annotations": [
        {"id": 1, "image_id": 1, "category_id": 1, "bbox": [0, 0, 10, 10], "area": 100}]}
    gt = write(tmp_path / "gt.json", gt_obj)
    g = load_coco_gt(gt)
    with pytest.raises(DataError, match=r"dt.json: detection 1: image_id 5 is not in the ground truth"):
        load_coco_dt(write(tmp_path / "dt.json", [
            {"image_id": 1, "category_id": 1, "bbox": [0, 0, 1, 1], "score": 0.5},
            {"image_id": 5, "category_id": 1, "bbox": [0, 0, 1, 1], "score": 0.5}]), g)
    with pytest.raises(DataError, match="not valid JSON"):
        load_coco_gt(write(tmp_path / "broken.json", "{"))
    with pytest.raises(DataError, match="needs 'area'"):
        bad = json.loads(json.dumps(gt_obj))
        del bad["annotations"][0]["area"]
        load_coco_gt(write(tmp_path / "noarea.json", bad))
    with pytest.raises(DataError, match="needs 'bbox'"):
        load_coco_dt(write(tmp_path / "seg.json", [{"image_id": 1, "category_id": 1, "score": 0.5}]), g)
    with pytest.raises(DataError, match="not a COCO ground-truth"):
        load_coco_gt(write(tmp_path / "list.json", []))
