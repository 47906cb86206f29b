"""`artuga eval`: detection metrics (docs/metrics.md) and COCO bbox evaluation.

Extension points for the model-driven modes (``--model``, ``--disable``,
``--ablation``, ``--weather``): run the model once per condition into a
predictions DataFrame (docs/formats.md#predictions columns: image, score, xmin, ymin, xmax, ymax), then

- ``metrics_row(labels_df, predictions_df, EvalSettings(...), condition="LiDAR+Thermal")``
  -> one row dict (``condition`` first, then the documented JSON keys and more);
- ``show_rows(rows, title)`` prints the paper-layout table on stderr;
- ``artuga.metrics.tables.write_tables(rows, stem)`` writes stem.csv/.md/.json;
- ``write_plots([(condition, Prepared.from_frames(labels_df, predictions_df)), ...], folder, iou)``
  overlays the conditions' PR and F1-confidence curves;
- ``emit_json({"rows": json_safe(rows)})`` for ``--json``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from artuga.core.console import emit_json, err_console
from artuga.core.errors import DataError, UsageError

if TYPE_CHECKING:
    import pandas as pd
    from artuga.datasets.labels_arrays import LabelArrays
    from artuga.datasets.predictions import PredictionArrays

EXAMPLES = """
Examples:

  artuga eval --labels dataset/labels.csv --predictions predictions.csv

  artuga eval --labels dataset/labels.csv --predictions predictions.csv --split test --conf 0.4 --json

  artuga eval --labels dataset/labels.csv --predictions predictions.csv --altitude capture/frames.csv

  artuga eval --labels dataset/labels.csv --predictions predictions.csv --out results/eval --plots results

  artuga eval --coco-gt instances_val2014.json --coco-dt results.json --json

  artuga eval --disable lidar          (./dataset, the latest run's best.pt -> runs/eval/exp)

  artuga eval --model runs/train/exp/best.pt --data dataset --split test --disable lidar,thermal

  artuga eval --model runs/train/exp/best.pt --data dataset_test --split all --ablation --out runs/eval/ablation

  artuga eval --model runs/train/exp/best.pt --data dataset --weather --seed 0 --json

""" + (
    "With --labels/--predictions, --json prints n_images, n_positive, tpr, tnr, recall, precision, f1, "
    "ap50, ap50_95, acc_obj, acc_box, acc, tp, fp, fn (and \"altitude\": [...] with --altitude).\n\n"
    "With --coco-gt/--coco-dt it prints the 12 COCOeval bbox stats AP, AP50, AP75, APs, APm, APl, "
    "AR1, AR10, AR100, ARs, ARm, ARl. See docs/metrics.md for the exact definitions.\n\n"
    "With --model/--data the model runs on the split (with --disable: those channels zeroed) and "
    "--out is a folder (default runs/eval/exp, ablation or weather) that receives metrics|ablation|weather"
    ".csv/.md/.json, predictions, pr_curve.png, f1_confidence.png and samples.png; --json prints the flat "
    "metrics object, or {\"rows\": [...]} with --ablation/--weather. See docs/eval.md.\n")

COCO_DESCRIPTIONS = [
    ("AP", "AP   IoU 0.50:0.95  area all     maxDets 100"),
    ("AP50", "AP   IoU 0.50       area all     maxDets 100"),
    ("AP75", "AP   IoU 0.75       area all     maxDets 100"),
    ("APs", "AP   IoU 0.50:0.95  area small   maxDets 100"),
    ("APm", "AP   IoU 0.50:0.95  area medium  maxDets 100"),
    ("APl", "AP   IoU 0.50:0.95  area large   maxDets 100"),
    ("AR1", "AR   IoU 0.50:0.95  area all     maxDets 1"),
    ("AR10", "AR   IoU 0.50:0.95  area all     maxDets 10"),
    ("AR100", "AR   IoU 0.50:0.95  area all     maxDets 100"),
    ("ARs", "AR   IoU 0.50:0.95  area small   maxDets 100"),
    ("ARm", "AR   IoU 0.50:0.95  area medium  maxDets 100"),
    ("ARl", "AR   IoU 0.50:0.95  area large   maxDets 100"),
]


@dataclass(frozen=True)
class EvalSettings:
    """Thresholds and weights shared by every evaluation of one command."""

    conf: float = 0.5
    iou: float = 0.5
    alpha: float = 0.5
    w: float = 0.5


def metrics_row(labels: pd.DataFrame, predictions: pd.DataFrame, settings: EvalSettings,
                condition: str | None = None) -> dict[str, Any]:
    """Evaluate one condition: ``{"condition": ..., <evaluate() keys>}`` (condition omitted when None)."""
    from artuga.metrics import evaluate

    result = evaluate(labels, predictions, conf=settings.conf, iou=settings.iou, alpha=settings.alpha,
                      w=settings.w)
    return result if condition is None else {"condition": condition, **result}


def metrics_row_arrays(labels: LabelArrays, predictions: PredictionArrays, settings: EvalSettings,
                       condition: str | None = None) -> dict[str, Any]:
    """:func:`metrics_row` on the pandas-free arrays of ``read_label_arrays`` / ``read_prediction_arrays``."""
    from artuga.metrics import evaluate_arrays

    result = evaluate_arrays(labels.image, labels.boxes, labels.objectness, predictions.image, predictions.score,
                             predictions.boxes, conf=settings.conf, iou=settings.iou, alpha=settings.alpha,
                             w=settings.w)
    return result if condition is None else {"condition": condition, **result}


def _wide_console() -> Any:
    """stderr console at least 110 columns wide (rich would crop the table to 80 in a pipe)."""
    from rich.console import Console

    if err_console.width >= 110:
        return err_console
    return Console(stderr=True, highlight=False, width=110, force_terminal=err_console.is_terminal)


#: Columns of the terminal table (the paper's, then a few more); files get every key.
TABLE_COLUMNS = [("tpr", "TPR"), ("tnr", "TNR"), ("recall", "Recall"), ("precision", "Prec."),
                 ("f1", "F1"), ("ap50", "AP50"), ("ap50_95", "AP50:95"), ("acc", "acc")]


def show_rows(rows: list[dict[str, Any]], title: str, first_header: str = "Condition") -> None:
    """Print rows as a rich table on stderr: condition, images (positives), paper metrics."""
    from artuga.metrics.tables import format_value
    from rich import box
    from rich.table import Table

    table = Table(title=title, title_justify="left", box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False)
    table.add_column(first_header, style="bold", no_wrap=True)
    table.add_column("Images (pos.)", justify="right", no_wrap=True)
    cols = [c for c in TABLE_COLUMNS if any(c[0] in r for r in rows)]
    for _, header in cols:
        table.add_column(header, justify="right", no_wrap=True)
    for r in rows:
        images = f"{r.get('n_images', '-')} ({r.get('n_positive', '-')})"
        table.add_row(str(r.get("condition", "")), images, *[format_value(r.get(k)) for k, _ in cols])
    _wide_console().print(table)
    if rows and "tp" in rows[0]:
        r = rows[0]
        err_console.print(f"{r.get('condition', 'All')}: TP {r['tp']}, FP {r['fp']}, FN {r['fn']}, "
                          f"acc_obj {format_value(r.get('acc_obj'))}, "
                          f"acc_box {format_value(r.get('acc_box'))}", highlight=False, soft_wrap=True)


def _parse_bands(text: str | None, altitudes: Any) -> list[float]:
    import numpy as np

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


def altitude_rows(labels: LabelArrays, predictions: PredictionArrays, frames_csv: Path, bands: str | None,
                  settings: EvalSettings) -> list[dict[str, Any]]:
    """One metrics row per altitude band (``[lo, hi)``, last band closed).

    An image's frame is the stem of its ``source`` (augmented copies) or of
    ``image``; its altitude is ``altitude_m`` of that frame in frames.csv.
    """
    import numpy as np
    from artuga.datasets.csvfast import read_table, to_float

    header, t = read_table(frames_csv)
    for col in ("frame", "altitude_m"):
        if col not in header:
            raise DataError(f"missing column {col!r} (need frame,timestamp,altitude_m)", frames_csv)
    alt, bad = to_float(t["altitude_m"])
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DataError(f"row {i + 2}: altitude_m is not a number ({t['altitude_m'][i]!r})", frames_csv)
    by_frame = dict(zip(t["frame"], alt.tolist(), strict=True))
    src = labels.image if labels.source is None else np.where(labels.source != "", labels.source, labels.image)
    stems = [Path(s.replace("\\", "/")).stem for s in src.tolist()]
    missing = [s for s in stems if s not in by_frame]
    if missing:
        raise DataError(f"frame {missing[0]!r} (from labels) is not in frames.csv; "
                        f"{len(missing)} image(s) without altitude", frames_csv)
    image_alt = np.array([by_frame[s] for s in stems], dtype=float)
    edges = _parse_bands(bands, image_alt)
    rows = []
    for i, (lo, hi) in enumerate(zip(edges, edges[1:], strict=False)):
        last = i == len(edges) - 2
        inside = (image_alt >= lo) & ((image_alt <= hi) if last else (image_alt < hi))
        if not inside.any():
            continue
        sub = labels.subset(inside)
        keep = np.isin(predictions.image, sub.image)
        rows.append(metrics_row_arrays(sub, predictions.subset(keep), settings, condition=f"{lo:g}-{hi:g} m"))
    return rows


def write_plots(conditions: list[tuple[str, Any]], folder: Path, iou: float) -> list[Path]:
    """PR and F1-confidence curves of ``(label, Prepared)`` conditions -> folder/{pr_curve,f1_confidence}.png."""
    from artuga.metrics.curves import confidence_curves, pr_curve
    from artuga.metrics.plots import plot_f1_curves, plot_pr_curves

    prs = [(label, *pr_curve(prep)) for label, prep in conditions]
    f1s = [(label, confidence_curves(prep, iou=iou)) for label, prep in conditions]
    return [plot_pr_curves(prs, folder / "pr_curve.png"), plot_f1_curves(f1s, folder / "f1_confidence.png")]


def prepare_arrays(labels: LabelArrays, predictions: PredictionArrays) -> Any:
    """:class:`artuga.metrics.detection.Prepared` of the array readers' output."""
    from artuga.metrics.detection import Prepared

    return Prepared(labels.image, labels.boxes, labels.objectness, predictions.image, predictions.score,
                    predictions.boxes)


def eval_labels(labels_csv: Path, predictions_csv: Path, settings: EvalSettings, split: str | None,
                altitude: Path | None, bands: str | None, plots: Path | None = None
                ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The ``--labels/--predictions`` mode: (overall row, per-altitude rows). Reads both files
    without pandas (its import costs more than evaluating 10,000 images)."""
    import numpy as np
    from artuga.datasets.labels_arrays import read_label_arrays
    from artuga.datasets.predictions import read_prediction_arrays

    labels = read_label_arrays(labels_csv)
    if len(labels) == 0:
        raise DataError("has no rows (nothing to evaluate)", labels_csv)
    predictions = read_prediction_arrays(predictions_csv, known_images=labels.image)
    if split is not None:
        labels = labels.subset(labels.split == split)
        if len(labels) == 0:
            raise DataError(f"no image has split {split!r}", labels_csv)
        predictions = predictions.subset(np.isin(predictions.image, labels.image))
    overall = metrics_row_arrays(labels, predictions, settings)
    rows = altitude_rows(labels, predictions, altitude, bands, settings) if altitude is not None else []
    if plots is not None:
        write_plots([("all images", prepare_arrays(labels, predictions))], plots, settings.iou)
    return overall, rows


def eval_(
    labels: Path | None = typer.Option(None, "--labels",
                                        help="labels.csv of a fused dataset (docs/formats.md#labels)."),
    predictions: Path | None = typer.Option(
        None, "--predictions", help="predictions.csv: image,score,xmin,ymin,xmax,ymax (docs/formats.md#predictions)."),
    coco_gt: Path | None = typer.Option(None, "--coco-gt", help="COCO ground-truth JSON (instances_*.json)."),
    coco_dt: Path | None = typer.Option(None, "--coco-dt",
                                        help="COCO bbox results JSON (a list of detections)."),
    conf: float = typer.Option(0.5, "--conf", min=0.0, max=1.0,
                               help="Confidence threshold tau for TPR/TNR and TP/FP/FN (AP: every score)."),
    iou: float = typer.Option(0.5, "--iou", min=0.0, max=1.0, help="IoU for a true positive (TP/FP/FN)."),
    alpha: float = typer.Option(0.5, "--alpha", min=0.0, max=1.0,
                                help="acc_obj = alpha*TPR + (1-alpha)*TNR (paper, Training)."),
    acc_weight: float = typer.Option(0.5, "--acc-weight", min=0.0, max=1.0,
                                     help="acc = w*acc_box + (1-w)*acc_obj (paper's w_acc)."),
    split: str | None = typer.Option(None, "--split",
                                     help="Only images of this split: train, val, test or all (with --model the "
                                     "default is test, or all when there is no test split)."),
    altitude: Path | None = typer.Option(None, "--altitude", metavar="FRAMES_CSV",
                                         help="frames.csv with altitude_m: also break the metrics down by "
                                         "altitude band."),
    bands: str | None = typer.Option(None, "--bands", metavar="EDGES",
                                     help="Altitude band edges e.g. 0,2,4,8 (default: quartiles)."),
    plots: Path | None = typer.Option(None, "--plots", metavar="DIR",
                                      help="Also write DIR/pr_curve.png and DIR/f1_confidence.png."),
    out: Path | None = typer.Option(None, "--out", metavar="STEM|DIR",
                                    help="Also write STEM.csv, STEM.md and STEM.json with the table rows "
                                    "(with --model: the output folder)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object with the metrics on stdout."),
    model: Path | None = typer.Option(None, "--model", metavar="CKPT",
                                      help="Run this ViTAL checkpoint on --data (default with --data, --disable, "
                                      "--ablation or --weather: best.pt of the latest run under runs/train)."),
    data: Path | None = typer.Option(None, "--data", metavar="DIR",
                                     help="Fused dataset folder for --model (default: ./dataset)."),
    disable: str | None = typer.Option(None, "--disable", metavar="MODALITIES",
                                       help="Zero these channels before inference: visual, thermal, lidar "
                                       "(comma-separated)."),
    ablation: bool = typer.Option(False, "--ablation",
                                  help="Run the paper's seven modality combinations (Table II)."),
    weather: bool = typer.Option(False, "--weather",
                                 help="Run the paper's weather restrictions (Table III) with artuga augment's "
                                 "transforms."),
    seed: int = typer.Option(0, "--seed", help="Seed of the --weather transforms (same seed, same numbers)."),
    batch: int = typer.Option(64, "--batch", min=1, help="Inference batch size (--model)."),
    device: str = typer.Option("auto", "--device", help="auto (cuda, mps, cpu), cpu, cuda or mps (--model)."),
    samples: int = typer.Option(4, "--samples", min=0,
                                help="Images per condition in samples.png (--model; 0: no figure)."),
    threads: int | None = typer.Option(None, "--threads", min=1, help="CPU threads for torch (--model; default: "
                                       "torch's)."),
) -> None:
    """Evaluate detections: TPR, TNR, recall, precision, F1, AP50, AP50:95 (docs/metrics.md), or COCO's 12 stats."""
    from artuga.metrics.tables import json_safe, write_tables

    csv_mode = labels is not None or predictions is not None
    coco_mode = coco_gt is not None or coco_dt is not None
    if model is not None or data is not None or disable is not None or ablation or weather:
        from artuga.commands.eval_model import ModelEvalOptions, run_model_eval

        if csv_mode or coco_mode:
            raise UsageError("--model, --data, --disable, --ablation and --weather do not go with "
                             "--labels/--predictions or --coco-gt/--coco-dt")
        if plots is not None:
            raise UsageError("--plots applies to --labels/--predictions (with --model the figures go to --out)")
        run_model_eval(ModelEvalOptions(model, data, split, disable, ablation, weather, out, as_json, seed, batch,
                                        device, samples, threads, altitude, bands),
                       EvalSettings(conf=conf, iou=iou, alpha=alpha, w=acc_weight))
        return
    if csv_mode == coco_mode:
        raise UsageError("give either --labels and --predictions, --coco-gt and --coco-dt, or --model and --data")
    if csv_mode and (labels is None or predictions is None):
        raise UsageError("--labels and --predictions go together")
    if coco_mode and (coco_gt is None or coco_dt is None):
        raise UsageError("--coco-gt and --coco-dt go together")
    if split is not None and split not in ("train", "val", "test", "all"):
        raise UsageError(f"--split must be train, val, test or all (got {split!r})")
    if split == "all":
        split = None
    if coco_mode and (split is not None or altitude is not None or plots is not None):
        raise UsageError("--split, --altitude and --plots apply to --labels/--predictions only")
    if bands is not None and altitude is None:
        raise UsageError("--bands needs --altitude")

    if coco_mode:
        from artuga.metrics.coco import evaluate_coco_files

        assert coco_gt is not None and coco_dt is not None
        stats = evaluate_coco_files(coco_gt, coco_dt)
        if out is not None:
            write_tables([{"condition": "COCO bbox", **stats}], out)
        if as_json:
            emit_json(stats)
        else:
            from rich.table import Table

            table = Table(title=f"COCO bbox evaluation: {coco_dt.name} vs {coco_gt.name}",
                          title_justify="left")
            table.add_column("Stat", style="bold")
            table.add_column("Metric")
            table.add_column("Value", justify="right")
            for key, desc in COCO_DESCRIPTIONS:
                table.add_row(key, desc, f"{stats[key]:.4f}")
            _wide_console().print(table)
        return

    assert labels is not None and predictions is not None
    settings = EvalSettings(conf=conf, iou=iou, alpha=alpha, w=acc_weight)
    overall, band_rows = eval_labels(labels, predictions, settings, split, altitude, bands, plots)
    rows = [{"condition": "All", **overall}, *band_rows]
    if out is not None:
        write_tables(rows, out)
    if as_json:
        payload = dict(overall)
        if altitude is not None:
            payload["altitude"] = band_rows
        emit_json(json_safe(payload))
    else:
        title = f"{predictions.name} vs {labels.name}" + (f" ({split})" if split else "") + \
            f"  conf {conf:g}, IoU {iou:g}"
        show_rows(rows, title)


def register(app: typer.Typer) -> None:
    app.command("eval", help=(eval_.__doc__ or "") + "\n\n" + EXAMPLES)(eval_)
