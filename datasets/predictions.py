"""predictions.csv (SPEC 2.4): ``image,score,xmin,ymin,xmax,ymax``.

Zero or more rows per image; ``score`` in [0, 1] is the objectness; boxes are
float xyxy pixels of the image (continuous coordinates). ``artuga predict`` and
``artuga eval --model`` write it, ``artuga eval --predictions`` reads it.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd
from artuga.errors import DataError
from artuga.io import atomic_path

BOX_COLUMNS = ["xmin", "ymin", "xmax", "ymax"]
PREDICTION_COLUMNS = ["image", "score", *BOX_COLUMNS]


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def read_predictions(path: str | Path, known_images: Iterable[str] | None = None) -> pd.DataFrame:
    """Read and validate predictions.csv -> DataFrame with PREDICTION_COLUMNS.

    ``score`` and boxes are float64, ``image`` str, rows in file order. Errors
    (DataError) name the file and the CSV line (header = line 1): missing or
    empty file, missing columns, an empty image cell, a score or coordinate that
    is not a number (NaN and empty cells included) or is infinite, a score outside
    [0, 1], ``xmin > xmax`` or ``ymin > ymax``, and (with ``known_images``) an
    image the labels do not list. A file with only the header holds zero predictions.
    """
    path = Path(path)
    try:
        df = pd.read_csv(path, dtype={"image": str}, keep_default_na=True)
    except FileNotFoundError as exc:
        raise DataError("file not found", path) from exc
    except IsADirectoryError as exc:
        raise DataError("is a folder, not a predictions CSV", path) from exc
    except pd.errors.EmptyDataError as exc:
        raise DataError(f"file is empty (need the header {','.join(PREDICTION_COLUMNS)})", path) from exc
    except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot parse CSV ({str(exc).splitlines()[0]})", path) from exc
    missing = [c for c in PREDICTION_COLUMNS if c not in df.columns]
    if missing:
        raise DataError(f"missing columns {missing} (need {','.join(PREDICTION_COLUMNS)})", path)
    if df["image"].isna().any():
        raise DataError(f"row {_first(df['image'].isna().to_numpy()) + 2}: image is empty", path)
    for col in ["score", *BOX_COLUMNS]:
        raw = df[col]
        values = pd.to_numeric(raw, errors="coerce").astype(float)
        bad = ~np.isfinite(values.to_numpy())
        if bad.any():
            i = _first(bad)
            shown = "empty" if pd.isna(raw.iloc[i]) else repr(str(raw.iloc[i]))
            raise DataError(f"row {i + 2}: {col} must be a finite number (got {shown})", path)
        df[col] = values
    score = df["score"].to_numpy()
    bad = (score < 0) | (score > 1)
    if bad.any():
        i = _first(bad)
        raise DataError(f"row {i + 2}: score must be in [0, 1] (got {float(score[i])!r})", path)
    b = df[BOX_COLUMNS].to_numpy()
    for lo, hi, name in ((0, 2, "xmin > xmax"), (1, 3, "ymin > ymax")):
        bad = b[:, lo] > b[:, hi]
        if bad.any():
            i = _first(bad)
            raise DataError(f"row {i + 2}: {name} ({float(b[i, lo])!r} > {float(b[i, hi])!r})", path)
    df["image"] = df["image"].astype(str)
    if known_images is not None:
        known = pd.Index(pd.unique(pd.Series(list(known_images), dtype=str)))
        unknown = known.get_indexer(df["image"].to_numpy()) < 0
        if unknown.any():
            i = _first(unknown)
            raise DataError(f"row {i + 2}: image {df['image'].iloc[i]!r} is not in the labels", path)
    return df[PREDICTION_COLUMNS].reset_index(drop=True)


def write_predictions(path: str | Path, df: pd.DataFrame) -> None:
    """Write predictions.csv atomically (PREDICTION_COLUMNS, 6 decimals)."""
    with atomic_path(path) as tmp:
        df[PREDICTION_COLUMNS].to_csv(tmp, index=False, float_format="%.6f")
