"""labels.csv as numpy arrays, without pandas (the ``artuga eval`` fast path).

Same checks, in the same order and with the same messages, as
``artuga.datasets.fused.read_labels`` (tests hold the two to that), so the
evaluator can skip importing pandas, which otherwise costs more than the whole
evaluation of 10,000 images.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from artuga.core.errors import DataError
from artuga.datasets.csvfast import is_na, read_table, to_float

BOX_COLUMNS = ["xmin", "ymin", "xmax", "ymax"]
LABEL_COLUMNS = ["image", *BOX_COLUMNS, "objectness"]
SPLITS = ("train", "val", "test")


@dataclass
class LabelArrays:
    """image: (N,) str; boxes: (N, 4) float xyxy (NaN rows for negatives);
    objectness: (N,) int 0/1; split: (N,) str; source: (N,) str or None (empty = none)."""

    image: np.ndarray
    boxes: np.ndarray
    objectness: np.ndarray
    split: np.ndarray
    source: np.ndarray | None

    def __len__(self) -> int:
        return len(self.image)

    def subset(self, mask: np.ndarray) -> LabelArrays:
        return LabelArrays(self.image[mask], self.boxes[mask], self.objectness[mask], self.split[mask],
                           None if self.source is None else self.source[mask])


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _leaves(rel: str) -> bool:
    """True when an image path is empty, absolute or contains '..' (fused.resolve_image's rule)."""
    p = rel.replace("\\", "/")
    return p.strip() == "" or p.startswith("/") or ".." in p.split("/")


def read_label_arrays(path: str | Path) -> LabelArrays:
    """Read and validate labels.csv (docs/formats.md#dataset) into arrays; errors name the file and row."""
    path = Path(path)
    header, t = read_table(path)
    missing = [c for c in LABEL_COLUMNS if c not in header]
    if missing:
        raise DataError(f"missing columns {missing} (need {','.join(LABEL_COLUMNS)})", path)
    values = {}
    for col in [*BOX_COLUMNS, "objectness"]:
        v, bad = to_float(t[col])
        if bad.any():
            i = _first(bad)
            raise DataError(f"row {i + 2}: {col} is not a number ({t[col][i]!r})", path)
        values[col] = v
    obj = values["objectness"]
    bad_obj = ~np.isin(obj, (0.0, 1.0))
    if bad_obj.any():
        raise DataError(f"row {_first(bad_obj) + 2}: objectness must be 0 or 1", path)
    boxes = np.stack([values[c] for c in BOX_COLUMNS], axis=1) if len(obj) else np.zeros((0, 4))
    pos = obj == 1.0
    bad_pos = pos & (~np.isfinite(boxes).all(axis=1) | (boxes[:, 2] < boxes[:, 0]) | (boxes[:, 3] < boxes[:, 1]))
    if bad_pos.any():
        raise DataError(f"row {_first(bad_pos) + 2}: a positive needs a finite box with xmin <= xmax and "
                        "ymin <= ymax", path)
    bad_neg = ~pos & np.isfinite(boxes).any(axis=1)
    if bad_neg.any():
        raise DataError(f"row {_first(bad_neg) + 2}: a negative (objectness 0) must have empty box cells", path)
    image = t["image"]
    empty = is_na(image)
    if empty.any():
        raise DataError(f"row {_first(empty) + 2}: image is empty", path)
    seen: set[str] = set()
    for i, name in enumerate(image):
        if name in seen:
            raise DataError(f"row {i + 2}: image {name!r} is listed twice", path)
        seen.add(name)
    for i, rel in enumerate(image):
        if _leaves(rel):
            raise DataError(f"row {i + 2}: image path {rel!r} leaves the dataset folder", path)
    if "split" in header:
        split = np.where(is_na(t["split"]), "train", np.array(t["split"], dtype=object)).astype(str)
        bad_split = ~np.isin(split, SPLITS)
        if bad_split.any():
            i = _first(bad_split)
            raise DataError(f"row {i + 2}: split must be train, val or test, got {str(split[i])!r}", path)
    else:
        split = np.full(len(image), "train")
    source = None
    if "source" in header:
        source = np.where(is_na(t["source"]), "", np.array(t["source"], dtype=object)).astype(str)
    return LabelArrays(image=np.array(image, dtype=str), boxes=boxes, objectness=obj.astype(np.int64), split=split,
                       source=source)
