"""docs/metrics.md metrics (artuga.metrics.evaluate) and box geometry, on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from artuga.core.errors import DataError
from artuga.metrics import EVAL_JSON_KEYS, evaluate
from artuga.metrics.boxes import box_area, box_iou, coco_pair_iou, paired_iou, xywh_to_xyxy, xyxy_to_xywh

NAN = float("nan")


def labels(rows: list[tuple]) -> pd.DataFrame:
    """rows: (image, xmin, ymin, xmax, ymax) for positives or (image,) for negatives."""
    out = []
    for r in rows:
        if len(r) == 1:
            out.append((r[0], NAN, NAN, NAN, NAN, 0))
        else:
            out.append((*r, 1))
    return pd.DataFrame(out, columns=["image", "xmin", "ymin", "xmax", "ymax", "objectness"])


def preds(rows: list[tuple]) -> pd.DataFrame:
    """rows: (image, score, xmin, ymin, xmax, ymax)."""
    return pd.DataFrame(rows, columns=["image", "score", "xmin", "ymin", "xmax", "ymax"]).astype(
        {"score": float, "xmin": float, "ymin": float, "xmax": float, "ymax": float})


# ----------------------------------------------------------------------------- boxes


def test_box_iou_hand_values():
    a = np.array([[0, 0, 10, 10], [5, 5, 15, 15]], dtype=float)
    b = np.array([[0, 0, 10, 10], [0, 0, 10, 5], [20, 20, 30, 30]], dtype=float)
    iou = box_iou(a, b)
    assert iou.shape == (2, 3)
    np.testing.assert_allclose(iou[0], [1.0, 0.5, 0.0])
    np.testing.assert_allclose(iou[1], [25 / 175, 0.0, 0.0])
    np.testing.assert_allclose(paired_iou(a, b[:2]), [1.0, 0.0])
    np.testing.assert_allclose(box_area(a), [100, 100])
    # Degenerate boxes: empty union gives 0, not NaN.
    z = np.array([[3, 3, 3, 3]], dtype=float)
    assert box_iou(z, z)[0, 0] == 0.0


def test_xyxy_xywh_roundtrip_and_coco_iou_matches_xyxy():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 100, (50, 2))
    wh = rng.uniform(1, 50, (50, 2))
    xyxy = np.hstack([xy, xy + wh])
    xywh = xyxy_to_xywh(xyxy)
    np.testing.assert_allclose(xywh_to_xyxy(xywh), xyxy)
    other = np.roll(xyxy, 1, axis=0)
    np.testing.assert_allclose(coco_pair_iou(xywh, xyxy_to_xywh(other)), paired_iou(xyxy, other), atol=1e-12)


def test_coco_pair_iou_crowd_union_is_detection_area():
    d = np.array([[0, 0, 10, 10]], dtype=float)
    g = np.array([[0, 0, 5, 5]], dtype=float)
    assert coco_pair_iou(d, g, np.array([True]))[0] == pytest.approx(25 / 100)
    assert coco_pair_iou(g, d, np.array([True]))[0] == pytest.approx(1.0)
    assert coco_pair_iou(d, g, np.array([False]))[0] == pytest.approx(25 / 100)


def test_coco_pair_iou_is_bit_identical_to_pycocotools():
    mask = pytest.importorskip("pycocotools.mask", reason="pycocotools (dev extra) is not installed")
    rng = np.random.default_rng(1)
    d = np.hstack([rng.uniform(0, 50, (40, 2)), rng.uniform(0.1, 40, (40, 2))])
    g = np.hstack([rng.uniform(0, 50, (30, 2)), rng.uniform(0.1, 40, (30, 2))])
    crowd = rng.random(30) < 0.3
    ref = mask.iou(d.tolist(), g.tolist(), crowd.astype(np.uint8).tolist())
    ii, jj = np.meshgrid(np.arange(40), np.arange(30), indexing="ij")
    ours = coco_pair_iou(d[ii.ravel()], g[jj.ravel()], crowd[jj.ravel()]).reshape(40, 30)
    assert np.array_equal(ours, ref)


# --------------------------------------------------------------------------- metrics


def test_perfect_detector():
    lab = labels([("a", 0, 0, 10, 10), ("b", 5, 5, 25, 30), ("c",), ("d", 1, 2, 3, 4), ("e",)])
    pr = preds([("a", 0.9, 0, 0, 10, 10), ("b", 0.8, 5, 5, 25, 30), ("d", 0.99, 1, 2, 3, 4)])
    m = evaluate(lab, pr)
    assert set(EVAL_JSON_KEYS) <= set(m)
    assert (m["n_images"], m["n_positive"], m["n_negative"]) == (5, 3, 2)
    for key in ("tpr", "tnr", "recall", "precision", "f1", "ap50", "ap50_95", "acc_obj", "acc_box", "acc"):
        assert m[key] == pytest.approx(1.0), key
    assert (m["tp"], m["fp"], m["fn"]) == (3, 0, 0)


def test_all_misses():
    lab = labels([("a", 0, 0, 10, 10), ("b", 50, 50, 60, 60)])
    pr = preds([("a", 0.9, 30, 30, 40, 40), ("b", 0.7, 0, 0, 5, 5)])
    m = evaluate(lab, pr)
    assert m["tpr"] == 1.0  # objectness right, boxes wrong
    assert math.isnan(m["tnr"])
    assert (m["tp"], m["fp"], m["fn"]) == (0, 2, 2)
    assert m["recall"] == m["precision"] == m["f1"] == 0.0
    assert m["ap50"] == 0.0 and m["ap50_95"] == 0.0
    assert m["acc_box"] == 0.0
    assert m["acc_obj"] == 1.0  # TNR undefined: acc_obj is TPR alone
    assert m["acc"] == pytest.approx(0.5)


def test_ties_follow_labels_order():
    """Equal scores: pycocotools' stable sort keeps image order (labels order), then row order."""
    pr = preds([("neg", 0.8, 0, 0, 10, 10), ("pos", 0.8, 0, 0, 10, 10)])
    # TP first: precision [1, 0.5] -> envelope 1 at every recall point.
    m = evaluate(labels([("pos", 0, 0, 10, 10), ("neg",)]), pr)
    assert m["ap50"] == pytest.approx(1.0)
    # FP first: precision [0, 0.5] -> envelope 0.5 everywhere.
    m = evaluate(labels([("neg",), ("pos", 0, 0, 10, 10)]), pr)
    assert m["ap50"] == pytest.approx(0.5)
    assert (m["tp"], m["fp"], m["fn"]) == (1, 1, 0)


def test_negatives_only():
    lab = labels([("a",), ("b",), ("c",), ("d",)])
    pr = preds([("a", 0.7, 0, 0, 5, 5), ("b", 0.2, 0, 0, 5, 5), ("b", 0.5, 1, 1, 4, 4)])
    m = evaluate(lab, pr)
    assert m["n_positive"] == 0
    assert math.isnan(m["tpr"]) and math.isnan(m["acc_box"])
    assert m["tnr"] == pytest.approx(0.5)  # a (0.7) and b (0.5 >= tau) fire; c, d do not
    assert (m["tp"], m["fp"], m["fn"]) == (0, 2, 0)
    assert m["recall"] == 0.0 and m["precision"] == 0.0 and m["f1"] == 0.0
    assert m["ap50"] == -1.0 and m["ap50_95"] == -1.0  # COCO: no ground truth
    assert m["acc_obj"] == pytest.approx(0.5) and m["acc"] == pytest.approx(0.5)


def test_images_without_predictions_and_empty_predictions():
    lab = labels([("a", 0, 0, 10, 10), ("b", 0, 0, 10, 10), ("c",)])
    m = evaluate(lab, preds([("a", 0.6, 0, 0, 10, 10)]))
    assert m["tpr"] == pytest.approx(0.5) and m["tnr"] == 1.0
    assert (m["tp"], m["fp"], m["fn"]) == (1, 0, 1)
    assert m["recall"] == 0.5 and m["precision"] == 1.0 and m["f1"] == pytest.approx(2 / 3)
    assert m["acc_box"] == pytest.approx(0.5)
    # AP50: one TP at precision 1 reaching recall 0.5 -> 51 of 101 recall points.
    assert m["ap50"] == pytest.approx(51 / 101)
    empty = evaluate(lab, preds([]))
    assert empty["tpr"] == 0.0 and empty["tnr"] == 1.0 and empty["ap50"] == 0.0 and empty["acc_box"] == 0.0
    assert (empty["tp"], empty["fp"], empty["fn"], empty["n_predictions"]) == (0, 0, 2, 0)


def test_greedy_matching_and_thresholds():
    lab = labels([("a", 0, 0, 10, 10)])
    # Two hits on one GT: the higher score is the TP, the other a FP. IoU exactly 0.5 counts.
    pr = preds([("a", 0.6, 0, 0, 10, 5), ("a", 0.9, 0, 0, 10, 10), ("a", 0.4, 0, 0, 10, 10)])
    m = evaluate(lab, pr)
    assert (m["tp"], m["fp"], m["fn"]) == (1, 1, 0)
    m = evaluate(lab, pr, conf=0.3)
    assert (m["tp"], m["fp"], m["fn"]) == (1, 2, 0)
    m = evaluate(lab, preds([("a", 0.5, 0, 0, 10, 5)]))  # score == tau is detected; IoU == 0.5 is a TP
    assert m["tpr"] == 1.0 and m["tp"] == 1
    m = evaluate(lab, preds([("a", 0.5, 0, 0, 10, 5)]), iou=0.51)
    assert (m["tp"], m["fp"], m["fn"]) == (0, 1, 1)
    # A detection below tau: not detected, not counted, but still in AP.
    m = evaluate(lab, preds([("a", 0.1, 0, 0, 10, 10)]))
    assert m["tpr"] == 0.0 and m["tp"] == 0 and m["fn"] == 1 and m["ap50"] == pytest.approx(1.0)


def test_two_boxes_in_one_image_matched_once_each():
    lab = pd.concat([labels([("a", 0, 0, 10, 10)]), labels([("a", 20, 20, 30, 30)])], ignore_index=True)
    pr = preds([("a", 0.9, 0, 0, 10, 10), ("a", 0.8, 20, 20, 30, 30), ("a", 0.7, 21, 21, 30, 30)])
    m = evaluate(lab, pr)
    assert m["n_images"] == 1 and m["n_positive"] == 1
    assert (m["tp"], m["fp"], m["fn"]) == (2, 1, 0)
    assert m["acc_box"] == 1.0  # top prediction vs its best GT


def test_acc_weights():
    lab = labels([("a", 0, 0, 10, 10), ("b", 0, 0, 10, 10), ("c",), ("d",)])
    pr = preds([("a", 0.9, 0, 0, 10, 5), ("c", 0.9, 0, 0, 1, 1)])  # TPR 0.5, TNR 0.5, IoUs 0.5 and 0
    m = evaluate(lab, pr, alpha=0.25, w=0.8)
    assert m["acc_obj"] == pytest.approx(0.25 * 0.5 + 0.75 * 0.5)
    assert m["acc_box"] == pytest.approx(0.25)
    assert m["acc"] == pytest.approx(0.8 * 0.25 + 0.2 * 0.5)


def test_prediction_for_unknown_image_is_an_error():
    with pytest.raises(DataError, match="row 3: image 'zz' is not in the labels"):
        evaluate(labels([("a",)]), preds([("a", 0.5, 0, 0, 1, 1), ("zz", 0.5, 0, 0, 1, 1)]))


def test_confidence_curves_equal_evaluate_at_each_threshold():
    from artuga.metrics.curves import confidence_curves, pr_curve
    from artuga.metrics.detection import Prepared

    rng = np.random.default_rng(3)
    rows, prows = [], []
    for i in range(60):
        if rng.random() < 0.2:
            rows.append((f"im{i}",))
        else:
            x, y = rng.uniform(0, 50, 2)
            rows.append((f"im{i}", x, y, x + 20, y + 20))
        for _ in range(int(rng.integers(0, 4))):
            x, y = rng.uniform(0, 55, 2)
            prows.append((f"im{i}", float(np.round(rng.random(), 2)), x, y, x + 20, y + 20))
    lab, pr = labels(rows), preds(prows)
    prep = Prepared.from_frames(lab, pr)
    taus = np.array([0.0, 0.13, 0.5, 0.5001, 0.77, 1.0])
    c = confidence_curves(prep, thresholds=taus)
    for k, tau in enumerate(taus):
        m = evaluate(lab, pr, conf=float(tau))
        assert (c.tp[k], c.fp[k], c.n_gt - c.tp[k]) == (m["tp"], m["fp"], m["fn"])
        assert c.f1[k] == pytest.approx(m["f1"])
    rec, prec = pr_curve(prep)
    assert rec.shape == prec.shape == (101,)
    assert float(np.mean(prec)) == pytest.approx(evaluate(lab, pr)["ap50"], abs=1e-12)


def test_paper_conditions_and_comparison_table():
    from artuga.metrics.paper import ABLATION, PAPER_TABLE_II, PAPER_TABLE_III, WEATHER, comparison_markdown

    assert [a.condition for a in ABLATION] == [r["condition"] for r in PAPER_TABLE_II]
    assert [w.condition for w in WEATHER] == [r["condition"] for r in PAPER_TABLE_III]
    assert ABLATION[0].disabled == ("visual", "thermal") and ABLATION[-1].disabled == ()
    assert WEATHER[4].brightness == -50.0 and WEATHER[7].fog == (50.0, 90.0)
    md = comparison_markdown([{"condition": "All", "tpr": 1.0, "recall": 0.5, "f1": 0.6, "ap50": 0.7,
                               "ap50_95": float("nan")}], PAPER_TABLE_II)
    assert "| All | 1.00 (1.00) | 0.50 (1.00) | 0.60 (1.00) | 0.70 (0.90) | - (0.45) |" in md
