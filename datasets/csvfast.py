"""A small pandas-free CSV reader for the evaluation fast path.

``artuga eval`` on 10,000 images is dominated by fixed costs, and importing
pandas is the largest of them, so the CSV files it reads (labels.csv,
predictions.csv, frames.csv) are parsed with plain Python string operations
(the ``csv`` module when a file has quotes) into lists of cell strings.
Missing-value spellings follow pandas' defaults, and rows are numbered like the
pandas readers do (header = row 1, blank lines skipped), so messages match.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
from artuga.core.errors import DataError

#: pandas' default NA spellings (read_csv keep_default_na=True).
NA_VALUES = frozenset(["", "#N/A", "#N/A N/A", "#NA", "-1.#IND", "-1.#QNAN", "-NaN", "-nan", "1.#IND",
                       "1.#QNAN", "<NA>", "N/A", "NA", "NULL", "NaN", "None", "n/a", "nan", "null"])


def read_table(path: str | Path, empty_message: str = "file is empty") -> tuple[list[str], dict[str, list[str]]]:
    """Read a CSV file -> (header, {column: list of N cell strings}).

    Blank lines are skipped; short rows are padded with empty cells; a row with
    more cells than the header is an error naming its row. Raises DataError for a
    missing, unreadable or empty (no header) file.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError as exc:
        raise DataError("file not found", path) from exc
    except IsADirectoryError as exc:
        raise DataError("is a folder, not a CSV file", path) from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read ({exc})", path) from exc
    try:
        if '"' in text:
            rows = [r for r in csv.reader(io.StringIO(text, newline="")) if r]
        else:
            rows = [line.split(",") for line in text.splitlines() if line]
    except csv.Error as exc:
        raise DataError(f"cannot parse CSV ({exc})", path) from exc
    if not rows or not "".join(rows[0]).strip():
        raise DataError(empty_message, path)
    header = [h.strip() for h in rows[0]]
    width = len(header)
    body = rows[1:]
    if set(map(len, body)) - {width}:
        for i, r in enumerate(body):
            if len(r) > width:
                raise DataError(f"cannot parse CSV (row {i + 2} has {len(r)} fields, the header {width})", path)
            if len(r) < width:
                body[i] = r + [""] * (width - len(r))
    if body:
        cols = list(zip(*body, strict=True))
        return header, {name: list(cols[j]) for j, name in enumerate(header)}
    return header, {name: [] for name in header}


def is_na(values: list[str]) -> np.ndarray:
    """N cell strings -> (N,) bool: cells pandas would read as missing."""
    return np.fromiter((v in NA_VALUES for v in values), dtype=bool, count=len(values))


def to_float(values: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """N cell strings -> ((N,) floats with NaN for missing cells, (N,) bool 'not a number' mask).

    A missing cell (an NA spelling) is NaN and not flagged; a cell that is not a
    number is NaN and flagged.
    """
    nan = math.nan
    try:
        out = np.array([float(v) if v else nan for v in values], dtype=np.float64)
        return out, np.zeros(len(values), dtype=bool)
    except ValueError:
        pass
    out = np.full(len(values), nan)
    bad = np.zeros(len(values), dtype=bool)
    for i, v in enumerate(values):
        if v in NA_VALUES:
            continue
        try:
            out[i] = float(v)
        except ValueError:
            bad[i] = True
    return out, bad
