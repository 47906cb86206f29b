"""A small pandas-free CSV reader for the evaluation fast path.

``artuga eval`` on 10,000 images is dominated by fixed costs, and importing
pandas is the largest of them, so the CSV files it reads (labels.csv,
predictions.csv) can be parsed with the standard ``csv`` module into numpy
string columns. Missing-value spellings follow pandas' defaults, and rows are
numbered like the pandas readers do (header = row 1, blank lines skipped), so
messages match.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from artuga.errors import DataError

#: pandas' default NA spellings (read_csv keep_default_na=True).
NA_VALUES = frozenset(["", "#N/A", "#N/A N/A", "#NA", "-1.#IND", "-1.#QNAN", "-NaN", "-nan", "1.#IND",
                       "1.#QNAN", "<NA>", "N/A", "NA", "NULL", "NaN", "None", "n/a", "nan", "null"])


def read_table(path: str | Path, empty_message: str = "file is empty") -> tuple[list[str], dict[str, np.ndarray]]:
    """Read a CSV file -> (header, {column: (N,) str array}).

    Blank lines are skipped; short rows are padded with empty cells; a row with
    more cells than the header is an error naming its row. Raises DataError for a
    missing, unreadable or empty (no header) file.
    """
    path = Path(path)
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            rows = [r for r in csv.reader(f) if r]
    except FileNotFoundError as exc:
        raise DataError("file not found", path) from exc
    except IsADirectoryError as exc:
        raise DataError("is a folder, not a CSV file", path) from exc
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DataError(f"cannot parse CSV ({str(exc).splitlines()[0] if str(exc) else exc!r})", path) from exc
    if not rows or all(not "".join(r).strip() for r in rows[:1]):
        raise DataError(empty_message, path)
    header = [h.strip() for h in rows[0]]
    width = len(header)
    body = rows[1:]
    for i, r in enumerate(body):
        if len(r) > width:
            raise DataError(f"cannot parse CSV (row {i + 2} has {len(r)} fields, the header {width})", path)
        if len(r) < width:
            body[i] = r + [""] * (width - len(r))
    if body:
        cols = list(zip(*body, strict=True))
        table = {name: np.array(cols[j], dtype=str) for j, name in enumerate(header)}
    else:
        table = {name: np.zeros(0, dtype=str) for name in header}
    return header, table


def is_na(values: np.ndarray) -> np.ndarray:
    """(N,) str -> (N,) bool: cells pandas would read as missing."""
    if len(values) == 0:
        return np.zeros(0, dtype=bool)
    return np.isin(values, list(NA_VALUES))


def to_float(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) str -> (floats with NaN for missing cells, (N,) bool 'not a number' mask).

    A cell that is missing (NA spelling) is NaN and not flagged; a cell that is
    not a number is NaN and flagged.
    """
    out = np.full(len(values), np.nan)
    na = is_na(values)
    ok = ~na
    bad = np.zeros(len(values), dtype=bool)
    try:
        out[ok] = np.char.strip(values[ok]).astype(np.float64)
    except ValueError:
        for i in np.flatnonzero(ok):
            try:
                out[i] = float(values[i])
            except ValueError:
                bad[i] = True
    return out, bad
