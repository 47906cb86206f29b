"""Metric rows -> CSV / Markdown / JSON text, in the paper's table layout.

A *row* is a dict of metric keys (as ``artuga.metrics.evaluate`` returns) plus a
``condition`` label (``"All"``, ``"LiDAR+Thermal"``, ``"Fog [50%,90%]"``, an
altitude band, ...). Used by ``artuga eval`` for single evaluations, the
per-altitude breakdown, and the ablation / weather tables.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from artuga.core.io import write_text_atomic

#: (key, header) of the paper's Tables II/III, in order.
PAPER_COLUMNS: list[tuple[str, str]] = [("tpr", "TPR"), ("recall", "Recall"), ("f1", "F1-Score"),
                                        ("ap50", "AP50"), ("ap50_95", "AP50:95")]
#: Further columns shown after the paper's.
EXTRA_COLUMNS: list[tuple[str, str]] = [("precision", "Precision"), ("tnr", "TNR"), ("acc_obj", "acc_obj"),
                                        ("acc_box", "acc_box"), ("acc", "acc"), ("tp", "TP"), ("fp", "FP"),
                                        ("fn", "FN"), ("n_images", "Images"), ("n_positive", "Positives")]
ALL_COLUMNS = PAPER_COLUMNS + EXTRA_COLUMNS


def json_safe(value: Any) -> Any:
    """Replace NaN/inf floats by None (JSON has no NaN), recursively; numpy scalars -> Python."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str | bytes):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def format_value(value: Any, digits: int = 3) -> str:
    """Numbers for a table cell: ints as is, floats with ``digits`` decimals, NaN/None as '-'."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else f"{value:.{digits}f}"
    return str(value)


def rows_to_markdown(rows: Sequence[dict[str, Any]], columns: Sequence[tuple[str, str]] = ALL_COLUMNS,
                     first: tuple[str, str] = ("condition", "Condition")) -> str:
    """A GitHub Markdown table: one line per row, ``first`` column then ``columns``."""
    cols = [first, *[c for c in columns if any(c[0] in r for r in rows)]]
    lines = ["| " + " | ".join(h for _, h in cols) + " |",
             "|" + "|".join(":---" if i == 0 else "---:" for i in range(len(cols))) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(format_value(r.get(k)) for k, _ in cols) + " |")
    return "\n".join(lines) + "\n"


def rows_to_csv(rows: Sequence[dict[str, Any]]) -> str:
    """CSV text with every key that appears in any row (first-seen order); NaN as empty."""
    keys: list[str] = []
    for r in rows:
        keys.extend(k for k in r if k not in keys)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in json_safe(r).items()})
    return buf.getvalue()


def write_tables(rows: Sequence[dict[str, Any]], stem: str | Path) -> list[Path]:
    """Write ``stem.csv``, ``stem.md`` and ``stem.json`` (``{"rows": [...]}``) atomically."""
    stem = Path(stem)
    paths = [stem.with_suffix(".csv"), stem.with_suffix(".md"), stem.with_suffix(".json")]
    write_text_atomic(paths[0], rows_to_csv(rows))
    write_text_atomic(paths[1], rows_to_markdown(rows))
    write_text_atomic(paths[2], json.dumps({"rows": json_safe(list(rows))}, indent=1) + "\n")
    return paths
