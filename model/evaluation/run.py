"""`artuga eval --model`: run a ViTAL under the test conditions, score it, write the output folder.

:func:`evaluate_model` evaluates one or more conditions (a
:class:`artuga.model.evaluation.conditions.Condition` each):

- plain / ``disable``: one row (the active modalities' label, e.g. "All", "LiDAR+Thermal");
- ``ablation``: the seven modality combinations of the paper's Table II;
- ``weather``: Table III's nine restrictions plus "No restrictions" (with ``disable``,
  under that sensor failure);

and writes, into the ``out`` folder (built under a temporary name, then renamed)::

    metrics.{csv,md,json} | ablation.{csv,md,json} | weather.{csv,md,json}
    predictions.csv  (plain mode) | predictions/<condition>.csv  (one per row)
    pr_curve.png  f1_confidence.png  samples.png  eval_run.json

It prints nothing but progress and notes: the command renders the returned
:class:`ModelEval` (tables on stderr, or its ``payload`` as JSON).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from artuga.core.console import info, progress
from artuga.core.errors import OutputError, UsageError
from artuga.metrics.settings import EvalSettings
from artuga.model.evaluation.conditions import (
    Condition,
    ablation_conditions,
    modality_label,
    parse_disable,
    weather_conditions,
)
from artuga.model.options import DEFAULT_DATA, SPLIT_CHOICES, ModelEvalOptions
from artuga.model.runs import EVAL_ROOT, latest_checkpoint

RUN_FILE = "eval_run.json"


@dataclass
class ModelEval:
    """What one `artuga eval --model` run did: its rows and where it wrote them.

    mode: 'metrics', 'ablation' or 'weather'; rows: one metrics row per condition;
    band_rows: per-altitude rows (plain mode with ``altitude``); paper: the paper's rows to
    compare with (or None); payload: the ``--json`` object; files: what was written in ``out``.
    """

    mode: str
    model: Path
    data: Path
    split: str
    out: Path
    title: str
    rows: list[dict[str, Any]]
    band_rows: list[dict[str, Any]]
    paper: list[dict[str, Any]] | None
    payload: dict[str, Any]
    files: list[str] = field(default_factory=list)
    picked_model: bool = False


def mode_of(opts: ModelEvalOptions) -> str:
    return "ablation" if opts.ablation else "weather" if opts.weather else "metrics"


def check_options(opts: ModelEvalOptions) -> tuple[str, ...]:
    """Usage checks that need no file; returns the disabled modalities."""
    disabled = parse_disable(opts.disable)
    if opts.ablation and opts.weather:
        raise UsageError("--ablation and --weather are separate runs: give one of them")
    if opts.ablation and disabled:
        raise UsageError("--disable does not go with --ablation (the ablation disables each combination itself)")
    if opts.split is not None and opts.split not in SPLIT_CHOICES:
        raise UsageError(f"--split must be one of {', '.join(SPLIT_CHOICES)} (got {opts.split!r})")
    if (opts.ablation or opts.weather) and opts.altitude is not None:
        raise UsageError("--altitude applies to a single evaluation, not to --ablation or --weather")
    if opts.bands is not None and opts.altitude is None:
        raise UsageError("--bands needs --altitude")
    if opts.samples < 0:
        raise UsageError("--samples must be >= 0")
    return disabled


def check_out(out: Path) -> None:
    """Refuse to replace a non-empty folder that an earlier ``artuga eval --model`` did not write."""
    if out.exists() and not out.is_dir():
        raise OutputError("exists and is not a folder", out)
    if out.is_dir() and any(out.iterdir()) and not (out / RUN_FILE).is_file():
        raise OutputError(f"folder is not empty and has no {RUN_FILE} (not an `artuga eval --model` output); "
                          "choose another --out", out)


def plan(opts: ModelEvalOptions, disabled: tuple[str, ...]) -> tuple[list[Condition], list[dict[str, Any]] | None,
                                                                     str]:
    """(conditions, paper rows to compare with or None, table title)."""
    from artuga.metrics.paper import PAPER_TABLE_II, PAPER_TABLE_III

    if opts.ablation:
        return ablation_conditions(), PAPER_TABLE_II, "Modality failure (paper Table II)"
    if opts.weather:
        paper = PAPER_TABLE_III if not disabled else None
        title = "Weather restrictions (paper Table III)" + (
            f", with {'+'.join(disabled)} disabled" if disabled else "")
        return weather_conditions(disabled), paper, title
    return [Condition(modality_label(disabled), disabled)], PAPER_TABLE_II, "Evaluation" + (
        f" with {', '.join(disabled)} disabled" if disabled else "")


def _markdown(rows: list[dict[str, Any]], paper: list[dict[str, Any]] | None, title: str, about: str) -> str:
    from artuga.metrics.paper import comparison_markdown
    from artuga.metrics.tables import rows_to_markdown

    parts = [f"## {title}", "", about, ""]
    if paper is not None:
        parts += ["Ours (paper's value in brackets):", "", comparison_markdown(rows, paper), ""]
    parts += ["All metrics:", "", rows_to_markdown(rows)]
    return "\n".join(parts)


def _resolve(opts: ModelEvalOptions) -> tuple[ModelEvalOptions, bool]:
    """Defaults that depend on the working folder: the latest run's checkpoint, ./dataset (and str -> Path)."""
    def path(p: Any) -> Path | None:
        return None if p is None else Path(p)

    picked = opts.model is None
    opts = replace(opts, model=latest_checkpoint() if picked else path(opts.model), data=path(opts.data),
                   out=path(opts.out), altitude=path(opts.altitude))
    if opts.data is None:
        if not DEFAULT_DATA.is_dir():
            raise UsageError(f"no --data given and no ./{DEFAULT_DATA} folder (give --data DIR)")
        opts = replace(opts, data=DEFAULT_DATA)
    return opts, picked


def evaluate_model(opts: ModelEvalOptions, settings: EvalSettings | None = None) -> ModelEval:
    """Run the conditions and write the output folder (see the module docstring)."""
    import numpy as np
    from artuga.core.io import atomic_dir, write_text_atomic
    from artuga.datasets.labels import BOX_COLUMNS
    from artuga.datasets.predictions import write_predictions
    from artuga.fusion.thermal import check_same_mapping, dataset_mapping
    from artuga.metrics.plots import write_curves
    from artuga.metrics.rows import altitude_rows, label_arrays, metrics_row, prepare
    from artuga.metrics.samples import SampleRow, plot_samples
    from artuga.metrics.tables import json_safe, rows_to_csv
    from artuga.model.evaluation.conditions import (
        condition_images,
        default_split,
        load_split,
        run_condition,
        sample_rows,
    )
    from artuga.model.inference import Detector
    from artuga.model.runs import next_run_dir

    settings = settings or EvalSettings()
    disabled = check_options(opts)
    mode = mode_of(opts)
    opts, picked = _resolve(opts)
    assert opts.model is not None and opts.data is not None
    if opts.threads is not None:
        import torch

        torch.set_num_threads(opts.threads)
    out = opts.out if opts.out is not None else next_run_dir(EVAL_ROOT, "exp" if mode == "metrics" else mode)
    check_out(out)
    detector = Detector.load(opts.model, device=opts.device, batch=opts.batch, kind="checkpoint")
    if picked:
        info(f"model: {opts.model} (the latest run; --model to choose)")
    split = opts.split if opts.split is not None else default_split(opts.data)
    if opts.split is None and split == "all":
        info(f"{opts.data}: no test split, evaluating every image (--split all)")
    ev = load_split(opts.data, split)
    where = ev.root / "dataset.yaml"
    check_same_mapping(detector.thermal, dataset_mapping(ev.extra, where), where)  # fused as the model's data
    conditions, paper, title = plan(opts, disabled)
    truth = label_arrays(ev.labels)

    picks = sample_rows(ev.labels, opts.samples)
    gt = ev.labels[BOX_COLUMNS].to_numpy(dtype=np.float64)
    rows: list[dict[str, Any]] = []
    preds_of = []
    samples: list[SampleRow] = []
    for cond in progress(conditions, len(conditions), "eval conditions"):
        k = cond.rng_index
        preds = run_condition(detector, ev, cond, opts.seed, k)
        rows.append(metrics_row(truth, preds, settings, condition=cond.label))
        preds_of.append(preds)
        if picks:  # the same images the model saw: the rng is keyed on (seed, condition, row)
            samples.append(SampleRow(cond.label, condition_images(ev, cond, opts.seed, k, rows=picks), gt[picks],
                                     preds.boxes[picks], preds.score[picks], [ev.names[i] for i in picks]))
    band_rows: list[dict[str, Any]] = []
    if opts.altitude is not None:
        band_rows = altitude_rows(truth, preds_of[0], opts.altitude, opts.bands, settings)

    about = (f"Model `{opts.model}` (preset {detector.preset or '?'}, epoch {detector.epoch}) on `{opts.data}`, "
             f"split {split} ({len(ev.labels)} images, {int((ev.labels['objectness'] == 1).sum())} positive); "
             f"conf {settings.conf:g}, IoU {settings.iou:g}" + (f", seed {opts.seed}" if mode == "weather" else "")
             + ".")
    run_info = {"model": str(opts.model), "data": str(opts.data), "split": split, "mode": mode,
                "disable": list(disabled), "seed": opts.seed, "conf": settings.conf, "iou": settings.iou,
                "conditions": [{"condition": c.label, "disabled": list(c.disabled), "weather": c.weather}
                               for c in conditions]}
    with atomic_dir(out, overwrite=True) as tmp:
        if mode == "metrics":
            flat = json_safe({**rows[0], **({"altitude": band_rows} if opts.altitude is not None else {})})
            table_rows = [rows[0], *band_rows]
            write_text_atomic(tmp / "metrics.csv", rows_to_csv(table_rows))
            write_text_atomic(tmp / "metrics.json", json.dumps(flat, indent=1) + "\n")
            write_predictions(tmp / "predictions.csv", preds_of[0].frame())
        else:
            table_rows = rows
            write_text_atomic(tmp / f"{mode}.csv", rows_to_csv(rows))
            write_text_atomic(tmp / f"{mode}.json", json.dumps(json_safe({"rows": rows, "paper": paper}),
                                                               indent=1) + "\n")
            (tmp / "predictions").mkdir()
            for cond, preds in zip(conditions, preds_of, strict=True):
                write_predictions(tmp / "predictions" / f"{cond.slug}.csv", preds.frame())
        write_text_atomic(tmp / f"{mode}.md", _markdown(table_rows, paper, title, about))
        write_curves([(c.label, prepare(truth, p)) for c, p in zip(conditions, preds_of, strict=True)], tmp,
                     settings.iou)
        if samples:
            plot_samples(samples, ev.channels, tmp / "samples.png", conf=settings.conf,
                         title=f"{title}: green ground truth, red prediction (dashed: score < {settings.conf:g}); "
                               "R=visual G=thermal B=LiDAR")
        write_text_atomic(tmp / RUN_FILE, json.dumps(run_info, indent=1) + "\n")
        files = sorted(p.relative_to(tmp).as_posix() for p in tmp.rglob("*") if p.is_file())

    if mode == "metrics":
        payload: dict[str, Any] = json_safe({**rows[0], "split": split, "out": str(out),
                                             **({"altitude": band_rows} if opts.altitude is not None else {})})
    else:
        payload = json_safe({"rows": rows, "paper": paper, "split": split, "out": str(out)})
    return ModelEval(mode, opts.model, opts.data, split, out, title, rows, band_rows, paper, payload, files, picked)
