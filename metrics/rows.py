"""The rows of one evaluation: one metrics dict per condition or altitude band.

A *row* is ``{"condition": label, <evaluate() keys>}`` (artuga.metrics.tables writes
rows as CSV/Markdown/JSON). :func:`evaluate_csv` is the ``artuga eval --labels
--predictions`` evaluation: it reads both files without pandas (its import costs more
than evaluating 10,000 images), optionally keeps one split, and breaks the metrics down by
altitude band (``--altitude frames.csv``): an image's frame is the stem of its ``source``
(augmented copies) or of ``image``, its altitude ``altitude_m`` of that frame; bands are
``[lo, hi)``, the last one closed, by default the quartiles of the altitudes.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from artuga.core.errors import DataError, UsageError
from artuga.datasets.labels import BOX_COLUMNS, LabelArrays, read_label_arrays, refuse_unlabelled
from artuga.datasets.predictions import PredictionArrays, read_prediction_arrays
from artuga.metrics.detection import Prepared, evaluate_prepared
from artuga.metrics.settings import EvalSettings

if TYPE_CHECKING:
    import pandas as pd


def prepare(labels: LabelArrays, predictions: PredictionArrays) -> Prepared:
    """:class:`artuga.metrics.detection.Prepared` of the array readers' output."""
    return Prepared(labels.image, labels.boxes, labels.objectness, predictions.image, predictions.score,
                    predictions.boxes)


def metrics_row(labels: LabelArrays, predictions: PredictionArrays, settings: EvalSettings,
                condition: str | None = None) -> dict[str, Any]:
    """Evaluate one condition: ``{"condition": ..., <evaluate() keys>}`` (condition omitted when None)."""
    result = evaluate_prepared(prepare(labels, predictions), conf=settings.conf, iou=settings.iou,
                               alpha=settings.alpha, w=settings.w)
    return result if condition is None else {"condition": condition, **result}


def label_arrays(df: pd.DataFrame) -> LabelArrays:
    """LabelArrays of a ``read_labels`` frame (or a subset of its rows)."""
    source = df["source"].fillna("").astype(str).to_numpy() if "source" in df.columns else None
    return LabelArrays(df["image"].astype(str).to_numpy(), df[BOX_COLUMNS].to_numpy(float),
                       df["objectness"].to_numpy(dtype=np.int64), df["split"].astype(str).to_numpy(), source)


def parse_bands(text: str | None, altitudes: Any) -> list[float]:
    """'0,2,4,8' -> band edges (UsageError unless at least two increasing numbers); None: the
    quartiles of the finite ``altitudes``, outer edges rounded outwards to the centimetre."""
    if text:
        try:
            edges = [float(v) for v in text.split(",")]
        except ValueError as exc:
            raise UsageError(f"--bands must be comma-separated numbers, e.g. 0,2,4,8 (got {text!r})") from exc
        if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:], strict=False)):
            raise UsageError(f"--bands needs at least two increasing edges (got {text!r})")
        return edges
    finite = np.asarray(altitudes, dtype=float)
    finite = finite[np.isfinite(finite)]
    if len(finite) == 0:
        return [0.0, 1.0]
    q = np.round(np.quantile(finite, [0, 0.25, 0.5, 0.75, 1.0]), 2)
    q[0] = np.floor(finite.min() * 100) / 100  # round the outer edges outwards: every image in a band
    q[-1] = np.ceil(finite.max() * 100) / 100
    edges = np.unique(q)
    if len(edges) == 1:
        edges = np.array([edges[0], edges[0] + 0.01])
    return [float(e) for e in edges]


def frame_altitudes(frames_csv: Path) -> dict[str, float]:
    """frame -> altitude_m of a capture's frames.csv (docs/formats.md#capture), frames without one left out."""
    from artuga.datasets.capture import read_frames

    return read_frames(frames_csv).altitudes()


def altitude_rows(labels: LabelArrays, predictions: PredictionArrays, frames_csv: Path, bands: str | None,
                  settings: EvalSettings) -> list[dict[str, Any]]:
    """One metrics row per altitude band that holds an image, labelled '<lo>-<hi> m'."""
    by_frame = frame_altitudes(frames_csv)
    src = labels.image if labels.source is None else np.where(labels.source != "", labels.source, labels.image)
    stems = [Path(s.replace("\\", "/")).stem for s in src.tolist()]
    missing = [s for s in stems if s not in by_frame]
    if missing:
        raise DataError(f"frame {missing[0]!r} (from labels) is not in frames.csv; "
                        f"{len(missing)} image(s) without altitude", frames_csv)
    image_alt = np.array([by_frame[s] for s in stems], dtype=float)
    edges = parse_bands(bands, image_alt)
    rows = []
    for i, (lo, hi) in enumerate(zip(edges, edges[1:], strict=False)):
        last = i == len(edges) - 2
        inside = (image_alt >= lo) & ((image_alt <= hi) if last else (image_alt < hi))
        if not inside.any():
            continue
        sub = labels.subset(inside)
        keep = np.isin(predictions.image, sub.image)
        rows.append(metrics_row(sub, predictions.subset(keep), settings, condition=f"{lo:g}-{hi:g} m"))
    return rows


def evaluate_csv(labels_csv: Path, predictions_csv: Path, settings: EvalSettings, split: str | None = None,
                 altitude: Path | None = None, bands: str | None = None, plots: Path | None = None
                 ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """``artuga eval --labels --predictions``: (overall row, per-altitude rows); with ``plots`` also
    plots/{pr_curve,f1_confidence}.png. ``split`` None: every row."""
    labels = read_label_arrays(labels_csv)
    if len(labels) == 0:
        raise DataError("has no rows (nothing to evaluate)", labels_csv)
    refuse_unlabelled(labels.objectness, labels_csv, "evaluating")
    predictions = read_prediction_arrays(predictions_csv, known_images=labels.image)
    if split is not None:
        labels = labels.subset(labels.split == split)
        if len(labels) == 0:
            raise DataError(f"no image has split {split!r}", labels_csv)
        predictions = predictions.subset(np.isin(predictions.image, labels.image))
    overall = metrics_row(labels, predictions, settings)
    rows = altitude_rows(labels, predictions, altitude, bands, settings) if altitude is not None else []
    if plots is not None:
        from artuga.metrics.plots import write_curves

        write_curves([("all images", prepare(labels, predictions))], plots, settings.iou)
    return overall, rows
