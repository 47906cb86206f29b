"""predictions.csv (docs/formats.md#predictions): ``image,score,xmin,ymin,xmax,ymax``.

Zero or more rows per image; ``score`` in [0, 1] is the objectness; boxes are
float xyxy pixels of the image (continuous coordinates). ``artuga predict`` and
``artuga eval --model`` write it, ``artuga eval --predictions`` reads it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from artuga.core.errors import DataError
from artuga.core.io import atomic_path
from artuga.datasets.csvfast import is_na, read_table, to_float
from artuga.datasets.labels import BOX_COLUMNS

if TYPE_CHECKING:
    import pandas as pd

PREDICTION_COLUMNS = ["image", "score", *BOX_COLUMNS]


@dataclass
class PredictionArrays:
    """image: (D,) str; score: (D,) float64; boxes: (D, 4) float64 xyxy; file row order."""

    image: np.ndarray
    score: np.ndarray
    boxes: np.ndarray

    def __len__(self) -> int:
        return len(self.image)

    def subset(self, mask: np.ndarray) -> PredictionArrays:
        return PredictionArrays(self.image[mask], self.score[mask], self.boxes[mask])

    @classmethod
    def from_frame(cls, df: pd.DataFrame) -> PredictionArrays:
        return cls(df["image"].astype(str).to_numpy(), df["score"].to_numpy(dtype=np.float64),
                   df[BOX_COLUMNS].to_numpy(dtype=np.float64))

    def frame(self) -> pd.DataFrame:
        """The pandas view: PREDICTION_COLUMNS, image str, the rest float64."""
        return predictions_frame(self.image, self.score, self.boxes)


def predictions_frame(image: Iterable[str], score: np.ndarray, boxes: np.ndarray) -> pd.DataFrame:
    """A predictions DataFrame (PREDICTION_COLUMNS): image (D,), score (D,), boxes (D, 4) xyxy pixels."""
    import pandas as pd

    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    df = pd.DataFrame({"image": pd.Series([str(i) for i in image], dtype=str),
                       "score": np.asarray(score, dtype=np.float64)})
    for j, c in enumerate(BOX_COLUMNS):
        df[c] = b[:, j]
    return df


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def read_prediction_arrays(path: str | Path, known_images: Iterable[str] | np.ndarray | None = None
                           ) -> PredictionArrays:
    """Read and validate predictions.csv into arrays (no pandas); see :func:`read_predictions`."""
    path = Path(path)
    header, t = read_table(path, f"file is empty (need the header {','.join(PREDICTION_COLUMNS)})")
    missing = [c for c in PREDICTION_COLUMNS if c not in header]
    if missing:
        raise DataError(f"missing columns {missing} (need {','.join(PREDICTION_COLUMNS)})", path)
    image = t["image"]
    empty = is_na(image)
    if empty.any():
        raise DataError(f"row {_first(empty) + 2}: image is empty", path)
    cols = {}
    for col in ["score", *BOX_COLUMNS]:
        v, _ = to_float(t[col])
        bad = ~np.isfinite(v)
        if bad.any():
            i = _first(bad)
            raw = t[col][i]
            shown = "empty" if raw.strip() == "" else repr(raw)
            raise DataError(f"row {i + 2}: {col} must be a finite number (got {shown})", path)
        cols[col] = v
    score = cols["score"]
    bad = (score < 0) | (score > 1)
    if bad.any():
        i = _first(bad)
        raise DataError(f"row {i + 2}: score must be in [0, 1] (got {float(score[i])!r})", path)
    b = np.stack([cols[c] for c in BOX_COLUMNS], axis=1) if len(score) else np.zeros((0, 4))
    for lo, hi, name in ((0, 2, "xmin > xmax"), (1, 3, "ymin > ymax")):
        bad = b[:, lo] > b[:, hi]
        if bad.any():
            i = _first(bad)
            raise DataError(f"row {i + 2}: {name} ({float(b[i, lo])!r} > {float(b[i, hi])!r})", path)
    if known_images is not None and len(image):
        known = set(np.asarray(known_images).astype(str).tolist())
        for i, name in enumerate(image):
            if name not in known:
                raise DataError(f"row {i + 2}: image {name!r} is not in the labels", path)
    return PredictionArrays(image=np.array(image, dtype=str), score=score, boxes=b)


def read_predictions(path: str | Path, known_images: Iterable[str] | None = None) -> pd.DataFrame:
    """Read and validate predictions.csv -> DataFrame with PREDICTION_COLUMNS.

    ``score`` and boxes are float64, ``image`` str, rows in file order. Errors
    (DataError) name the file and the CSV line (header = line 1): missing or
    empty file, missing columns, an empty image cell, a score or coordinate that
    is not a number (NaN and empty cells included) or is infinite, a score outside
    [0, 1], ``xmin > xmax`` or ``ymin > ymax``, and (with ``known_images``) an
    image the labels do not list. A file with only the header holds zero predictions.
    """
    return read_prediction_arrays(path, known_images).frame()


def write_predictions(path: str | Path, df: pd.DataFrame) -> None:
    """Write predictions.csv atomically (PREDICTION_COLUMNS, 6 decimals)."""
    with atomic_path(path) as tmp:
        df[PREDICTION_COLUMNS].to_csv(tmp, index=False, float_format="%.6f")
