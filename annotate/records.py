"""annotations.csv (docs/formats.md#annotations), its one reader and writer, and the ground_truth.csv
that annotation writes into a capture (docs/formats.md#capture).

annotations.csv has one row per frame:

    frame,status,objectness,xmin,ymin,xmax,ymax,confidence,sensors,spread_px,visible,
    visual,thermal,lidar,reason,decision

``status`` is auto-accepted, needs-review, empty or reviewed; ``objectness`` and the box are the
proposal (for a needs-review frame: what a person is asked to check); ``sensors`` the sensors
whose findings agree (``|``-separated); ``visual``/``thermal``/``lidar`` what each sensor found;
``reason`` why the frame was flagged (``;``-separated); ``decision`` what a person decided
(accept, reject, correct; empty until then).

ground_truth.csv gets a row for every frame: its label (auto-accepted, empty or reviewed), or,
for a frame that needs review, an unlabelled row (empty objectness and box cells) until a person
decides (``annotate apply``): a proposal is never a label. ``fuse`` reads such a row as an
unlabelled image (docs/formats.md#labels).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError
from artuga.datasets.capture import GROUND_TRUTH, GT_COLUMNS

ANNOTATIONS = "annotations.csv"
VIEWS = "annotation_views"  # <frame>.jpg: the review strip of each frame (annotate auto writes it)
ANNOTATION_COLUMNS = ["frame", "status", "objectness", "xmin", "ymin", "xmax", "ymax", "confidence", "sensors",
                      "spread_px", "visible", "visual", "thermal", "lidar", "reason", "decision"]
BOX = ["xmin", "ymin", "xmax", "ymax"]
STATUSES = ("auto-accepted", "needs-review", "empty", "reviewed")
DECISIONS = ("accept", "reject", "correct")


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        if not math.isfinite(value):
            return ""
        return f"{value:.3f}".rstrip("0").rstrip(".") or "0"
    return str(value)


def _csv_text(columns: list[str], rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def annotations_text(rows: list[dict[str, Any]]) -> str:
    """annotations.csv text of per-frame rows (dicts keyed by ANNOTATION_COLUMNS)."""
    return _csv_text(ANNOTATION_COLUMNS, rows)


def ground_truth_text(rows: list[dict[str, Any]]) -> str:
    """ground_truth.csv text: one row per frame (boxes rounded to 1/1000 px like the simulator's); a frame
    that needs review is unlabelled (empty objectness and box cells): its proposal is not a label."""
    out = []
    for r in rows:
        if r["status"] == "needs-review":
            out.append({"frame": r["frame"]})
        elif int(r["objectness"]) == 1:
            out.append({"frame": r["frame"], **{k: round(float(r[k]), 3) for k in BOX}, "objectness": 1})
        else:
            out.append({"frame": r["frame"], "objectness": 0})
    return _csv_text(GT_COLUMNS, out)


def _number(text: str, col: str, path: Path, line: int) -> float:
    if text.strip() == "":
        return float("nan")
    try:
        return float(text)
    except ValueError as exc:
        raise DataError(f"row {line}: {col} is not a number ({text!r})", path) from exc


def csv_reader(path: Path, required: list[str], not_found: str = "file not found",
               need: str = "") -> csv.DictReader:
    """A DictReader over a small CSV file that has the ``required`` columns; DataError naming the file."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise DataError(not_found, path) from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read ({exc})", path) from exc
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in required if c not in (reader.fieldnames or [])]
    if missing:
        raise DataError(f"missing columns {missing}{need}", path)
    return reader


def read_annotations(path: str | Path) -> list[dict[str, Any]]:
    """Read and validate annotations.csv -> per-frame dicts (box values float, NaN when empty).

    Errors name the file and the CSV line (header = line 1).
    """
    path = Path(path)
    reader = csv_reader(path, ANNOTATION_COLUMNS, "not found (run `artuga annotate auto` first)")
    rows, seen = [], set()
    for line, raw in enumerate(reader, start=2):
        row: dict[str, Any] = {c: (raw.get(c) or "") for c in ANNOTATION_COLUMNS}
        if row["frame"] == "" or row["frame"] in seen:
            raise DataError(f"row {line}: frame {row['frame']!r} is empty or listed twice", path)
        seen.add(row["frame"])
        if row["status"] not in STATUSES:
            raise DataError(f"row {line}: status must be one of {', '.join(STATUSES)}, got {row['status']!r}", path)
        if row["objectness"] not in ("0", "1"):
            raise DataError(f"row {line}: objectness must be 0 or 1", path)
        row["objectness"] = int(row["objectness"])
        for c in [*BOX, "confidence", "spread_px", "visible"]:
            row[c] = _number(row[c], c, path, line)
        box = np.array([row[c] for c in BOX])
        if row["objectness"] == 1 and not (np.isfinite(box).all() and box[2] > box[0] and box[3] > box[1]):
            raise DataError(f"row {line}: a positive needs a box with xmin < xmax and ymin < ymax", path)
        rows.append(row)
    return rows


def open_annotated(capture: str | Path) -> tuple[Path, list[dict[str, Any]], Any]:
    """(capture folder, its annotations.csv rows, its calibration) of an annotated capture."""
    from artuga.datasets.capture import CaptureLayout
    from artuga.geometry.calibration import load_calibration

    root = Path(capture)
    if not root.is_dir():
        raise DataError("capture folder not found", root)
    rows = read_annotations(root / ANNOTATIONS)
    layout = CaptureLayout(root)
    if not layout.calibration.is_file():
        raise DataError("calibration.yaml not found", root)
    return root, rows, load_calibration(layout.calibration)


def write_outputs(root: Path, rows: list[dict[str, Any]]) -> None:
    """Write ground_truth.csv and annotations.csv beside each other, each under a temporary name first."""
    from artuga.core.io import atomic_path

    with atomic_path(root / GROUND_TRUTH) as gt, atomic_path(root / ANNOTATIONS) as ann:
        gt.write_text(ground_truth_text(rows), encoding="utf-8")
        ann.write_text(annotations_text(rows), encoding="utf-8")
