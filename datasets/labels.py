"""labels.csv (docs/formats.md#labels): the one reader, validator and writer.

    image,xmin,ymin,xmax,ymax,objectness[,split][,source,ops]

One row per image; ``image`` is relative to the dataset folder and may not leave it. Boxes
are float xyxy pixels with continuous coordinates (no +1). A negative has objectness 0 and
empty box cells, a positive objectness 1 and a finite box with ``xmin <= xmax`` and
``ymin <= ymax``; an *unlabelled* image (fused from a frame its capture's ground_truth.csv does
not label, e.g. one left for review; dataset.yaml ``labelled: false``) has empty objectness and
empty box cells and is read as objectness ``UNLABELLED`` (-1). ``split`` is train, val or test
(absent or empty: train).

:func:`read_label_arrays` parses and validates the file without pandas (the ``artuga eval``
fast path: importing pandas costs more than evaluating 10,000 images); :func:`read_labels`
is the pandas view of the same arrays for the commands that edit tables (split, augment,
train). Every error is a :class:`DataError` naming the file and the CSV line (header = line 1).
This module imports numpy only; pandas is imported inside the functions that return or take
a DataFrame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING

import numpy as np
from artuga.core.errors import DataError
from artuga.core.io import atomic_path
from artuga.datasets.csvfast import is_na, read_table, to_float

if TYPE_CHECKING:
    import pandas as pd

LABELS = "labels.csv"
BOX_COLUMNS = ["xmin", "ymin", "xmax", "ymax"]
LABEL_COLUMNS = ["image", *BOX_COLUMNS, "objectness"]
OPTIONAL_COLUMNS = ["split", "source", "ops"]
SPLITS = ("train", "val", "test")
#: objectness of an unlabelled image (empty objectness cell in the file).
UNLABELLED = -1


@dataclass
class LabelArrays:
    """image: (N,) str; boxes: (N, 4) float xyxy (NaN rows for negatives and unlabelled images);
    objectness: (N,) int 1, 0 or UNLABELLED; split: (N,) str; source: (N,) str or None (empty = none)."""

    image: np.ndarray
    boxes: np.ndarray
    objectness: np.ndarray
    split: np.ndarray
    source: np.ndarray | None

    def __len__(self) -> int:
        return len(self.image)

    @property
    def unlabelled(self) -> np.ndarray:
        """(N,) bool: images without a label yet."""
        return self.objectness == UNLABELLED

    def subset(self, mask: np.ndarray) -> LabelArrays:
        return LabelArrays(self.image[mask], self.boxes[mask], self.objectness[mask], self.split[mask],
                           None if self.source is None else self.source[mask])


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _leaves(rel: str) -> bool:
    """True when an image path is empty, absolute or contains '..'."""
    p = str(rel).replace("\\", "/")
    return p.strip() == "" or p.startswith("/") or ".." in p.split("/")


def resolve_image(root: str | Path, rel: str, labels_path: Path | None = None, row: int | None = None) -> Path:
    """Return ``root/rel``; reject absolute paths and paths that leave ``root``."""
    if _leaves(rel):
        where = f"row {row}: " if row is not None else ""
        raise DataError(f"{where}image path {rel!r} leaves the dataset folder", labels_path)
    return Path(root) / Path(*PurePosixPath(str(rel).replace("\\", "/")).parts)


def _parse(path: Path) -> tuple[LabelArrays, list[str], dict[str, list[str]]]:
    """Validate ``path``: (arrays, header, raw cell strings per column)."""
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
    unlabelled = np.isnan(obj)
    bad_obj = ~np.isin(obj, (0.0, 1.0)) & ~unlabelled
    if bad_obj.any():
        raise DataError(f"row {_first(bad_obj) + 2}: objectness must be 0 or 1", path)
    boxes = np.stack([values[c] for c in BOX_COLUMNS], axis=1) if len(obj) else np.zeros((0, 4))
    pos = obj == 1.0
    bad_pos = pos & (~np.isfinite(boxes).all(axis=1) | (boxes[:, 2] < boxes[:, 0]) | (boxes[:, 3] < boxes[:, 1]))
    if bad_pos.any():
        raise DataError(f"row {_first(bad_pos) + 2}: a positive needs a finite box with xmin <= xmax and "
                        "ymin <= ymax", path)
    has_box = np.isfinite(boxes).any(axis=1)
    bad_neg = (obj == 0.0) & has_box
    if bad_neg.any():
        raise DataError(f"row {_first(bad_neg) + 2}: a negative (objectness 0) must have empty box cells", path)
    bad_unl = unlabelled & has_box
    if bad_unl.any():
        raise DataError(f"row {_first(bad_unl) + 2}: objectness is empty (an unlabelled image) but the box is "
                        "not; give objectness 1 for a positive", path)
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
            resolve_image(path.parent, rel, path, i + 2)  # raises, naming the row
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
    objectness = np.where(unlabelled, UNLABELLED, np.nan_to_num(obj)).astype(np.int64)
    arrays = LabelArrays(image=np.array(image, dtype=str), boxes=boxes, objectness=objectness, split=split,
                         source=source)
    return arrays, header, t


def read_label_arrays(path: str | Path) -> LabelArrays:
    """Read and validate labels.csv into arrays (no pandas); errors name the file and the row."""
    return _parse(Path(path))[0]


def read_labels(path: str | Path, root: str | Path | None = None) -> pd.DataFrame:
    """The pandas view of :func:`read_label_arrays`.

    Columns: those of the file in file order (``split`` appended, filled with 'train', when
    absent); LABEL_COLUMNS typed (boxes float64 with NaN for negatives and unlabelled images,
    objectness int64 with UNLABELLED for unlabelled images); image, split and every other column
    as pandas strings (``dtype=str``) with NaN for empty cells. ``root`` is accepted for the callers' symmetry: image
    paths are checked against the folder of ``path`` either way (only their form matters).
    """
    import pandas as pd

    arrays, header, t = _parse(Path(path))
    cols: dict[str, object] = {}
    for name in header:
        if name == "image":
            cols[name] = pd.Series(arrays.image.tolist(), dtype=str)
        elif name in BOX_COLUMNS:
            cols[name] = arrays.boxes[:, BOX_COLUMNS.index(name)]
        elif name == "objectness":
            cols[name] = arrays.objectness
        elif name == "split":
            cols[name] = pd.Series(arrays.split.tolist(), dtype=str)
        else:
            cols[name] = pd.Series([None if na else v for v, na in zip(t[name], is_na(t[name]), strict=True)],
                                   dtype=str)
    df = pd.DataFrame(cols, index=pd.RangeIndex(len(arrays)))
    if "split" not in df.columns:
        df["split"] = "train"
    return df


def refuse_unlabelled(objectness: np.ndarray, path: str | Path, what: str) -> None:
    """DataError when any image is unlabelled: '<path>: N unlabelled images (...); label them before
    <what>: `artuga annotate` the capture (review, apply) and fuse it again, or `artuga annotate import`'."""
    n = int((np.asarray(objectness) == UNLABELLED).sum())
    if n:
        raise DataError(f"{n} unlabelled image{'s' if n != 1 else ''} (empty objectness); label "
                        f"{'them' if n != 1 else 'it'} before {what}: `artuga annotate auto` the capture, "
                        "`artuga annotate review` and `artuga annotate apply` the frames left for review, and fuse "
                        "it again (or `artuga annotate import` labels)", path)


def write_labels(path: str | Path, df: pd.DataFrame) -> None:
    """Write labels.csv atomically (4 decimals); negatives get empty box cells, unlabelled images
    (objectness UNLABELLED or missing) an empty objectness cell as well."""
    cols = LABEL_COLUMNS + [c for c in OPTIONAL_COLUMNS if c in df.columns]
    out = df[cols].copy()
    obj = out["objectness"]
    missing = obj.isna() | (obj == UNLABELLED)
    if missing.any():
        out["objectness"] = obj.where(~missing, 0).astype(int).astype(object).where(~missing, "")
    else:
        out["objectness"] = obj.astype(int)
    with atomic_path(path) as tmp:
        out.to_csv(tmp, index=False, float_format="%.4f")
