"""COCO JSON files: ground truth (``instances_*.json``) and bbox results, read into arrays.

The readers keep pycocotools' rules (see artuga.metrics.coco): images in id order,
annotations sharing an ``id`` resolve to the last one, a detection on an image the ground
truth does not list is an error, detections of unknown categories are dropped. Errors
are DataError naming the file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError
from artuga.metrics.coco import CocoDetections, CocoGroundTruth, evaluate_coco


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
