"""`artuga eval --model CKPT --data DIR`: the model-driven modes of `artuga eval`.

Not a command module of its own (no ``register``): ``artuga.commands.eval`` calls
:func:`run_model_eval` when ``--model`` is given. One run evaluates one or more
conditions (a :class:`artuga.metrics.model_eval.Condition` each):

- plain / ``--disable``: one row (the active modalities' label, e.g. "All", "LiDAR+Thermal");
- ``--ablation``: the seven modality combinations of the paper's Table II;
- ``--weather``: Table III's nine restrictions plus "No restrictions" (with ``--disable``,
  under that sensor failure).

and writes, into the ``--out`` folder (built under a temporary name, then renamed)::

    metrics.{csv,md,json} | ablation.{csv,md,json} | weather.{csv,md,json}
    predictions.csv  (plain mode) | predictions/<condition>.csv  (one per row)
    pr_curve.png  f1_confidence.png  samples.png  eval_run.json
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from artuga.core.console import emit_json, err_console, info, progress
from artuga.core.errors import OutputError, UsageError

if TYPE_CHECKING:
    from artuga.commands.eval import EvalSettings
    from artuga.metrics.model_eval import Condition, EvalImages

RUN_FILE = "eval_run.json"
EVAL_ROOT = Path("runs/eval")


@dataclass
class ModelEvalOptions:
    """Everything ``artuga eval --model`` was given (validated by :func:`run_model_eval`)."""

    model: Path | None = None  # None: best.pt of the latest run under runs/train
    data: Path | None = None   # None: ./dataset
    split: str | None = None
    disable: str | None = None
    ablation: bool = False
    weather: bool = False
    out: Path | None = None
    as_json: bool = False
    seed: int = 0
    batch: int = 64
    device: str = "auto"
    samples: int = 4
    threads: int | None = None
    altitude: Path | None = None
    bands: str | None = None


TRAIN_ROOT = Path("runs/train")
DEFAULT_DATA = Path("dataset")


def default_model(root: Path = TRAIN_ROOT) -> Path:
    """best.pt (else last.pt) of the most recent run under ``root``; UsageError when there is none."""
    from artuga.model.train import latest_run_dir

    run = latest_run_dir(root)
    if run is None:
        raise UsageError(f"no --model given and no run with a checkpoint under {root} (train one with "
                         "`artuga train`, or give --model CKPT)")
    return run / "best.pt" if (run / "best.pt").is_file() else run / "last.pt"


def _mode(opts: ModelEvalOptions) -> str:
    return "ablation" if opts.ablation else "weather" if opts.weather else "metrics"


def check_options(opts: ModelEvalOptions) -> tuple[str, ...]:
    """Usage checks that need no file; returns the disabled modalities."""
    from artuga.metrics.model_eval import SPLIT_CHOICES, parse_disable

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


def _conditions(opts: ModelEvalOptions, disabled: tuple[str, ...]) -> tuple[list[Condition], list[dict[str, Any]]
                                                                             | None, str]:
    """(conditions, paper rows to compare with or None, table title)."""
    from artuga.metrics.model_eval import Condition, ablation_conditions, modality_label, weather_conditions
    from artuga.metrics.paper import PAPER_TABLE_II, PAPER_TABLE_III

    if opts.ablation:
        return ablation_conditions(), PAPER_TABLE_II, "Modality failure (paper Table II)"
    if opts.weather:
        paper = PAPER_TABLE_III if not disabled else None
        title = "Weather restrictions (paper Table III)" + (
            f", with {'+'.join(disabled)} disabled" if disabled else "")
        return weather_conditions(disabled), paper, title
    label = modality_label(disabled)
    return [Condition(label, disabled)], PAPER_TABLE_II, "Evaluation" + (
        f" with {', '.join(disabled)} disabled" if disabled else "")


def _rng_index(cond: Condition) -> int:
    from artuga.augment import CONDITIONS

    return list(CONDITIONS).index(cond.weather) + 1 if cond.weather is not None else 0


def _label_arrays(ev: EvalImages) -> Any:
    import numpy as np
    from artuga.datasets.labels_arrays import LabelArrays

    df = ev.labels
    source = df["source"].fillna("").astype(str).to_numpy() if "source" in df.columns else None
    return LabelArrays(df["image"].astype(str).to_numpy(), df[["xmin", "ymin", "xmax", "ymax"]].to_numpy(float),
                       df["objectness"].to_numpy(dtype=np.int64), df["split"].astype(str).to_numpy(), source)


def _pred_arrays(preds: Any) -> Any:
    from artuga.datasets.predictions import PredictionArrays

    return PredictionArrays(preds["image"].astype(str).to_numpy(), preds["score"].to_numpy(float),
                            preds[["xmin", "ymin", "xmax", "ymax"]].to_numpy(float))


def show_comparison(rows: list[dict[str, Any]], paper: list[dict[str, Any]] | None, title: str) -> None:
    """Rich table on stderr: the paper's five columns (paper's value in brackets), then more."""
    from artuga.metrics.tables import PAPER_COLUMNS, format_value
    from rich import box
    from rich.table import Table

    ref = {r["condition"]: r for r in paper or []}
    table = Table(title=title, title_justify="left", box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False,
                  caption="(paper's value in brackets)" if paper else None, caption_justify="left")
    table.add_column("Condition", style="bold", no_wrap=True)
    table.add_column("Images (pos.)", justify="right", no_wrap=True)
    for _, header in PAPER_COLUMNS:
        table.add_column(header, justify="right", no_wrap=True)
    extra = [("precision", "Prec."), ("tnr", "TNR"), ("acc", "acc")]
    for _, header in extra:
        table.add_column(header, justify="right", no_wrap=True)
    for r in rows:
        p = ref.get(r["condition"])
        cells = []
        for k, _ in PAPER_COLUMNS:
            cell = format_value(r.get(k), 3)
            if p is not None:
                cell += f" ({format_value(p.get(k), 2)})"
            cells.append(cell)
        table.add_row(str(r["condition"]), f"{r['n_images']} ({r['n_positive']})", *cells,
                      *[format_value(r.get(k), 3) for k, _ in extra])
    console = err_console
    if console.width < 140 and not console.is_terminal:  # rich would crop the table to 80 columns in a pipe
        from rich.console import Console

        console = Console(stderr=True, highlight=False, width=140)
    console.print(table)


def _markdown(rows: list[dict[str, Any]], paper: list[dict[str, Any]] | None, title: str, about: str) -> str:
    from artuga.metrics.paper import comparison_markdown
    from artuga.metrics.tables import rows_to_markdown

    parts = [f"## {title}", "", about, ""]
    if paper is not None:
        parts += ["Ours (paper's value in brackets):", "", comparison_markdown(rows, paper), ""]
    parts += ["All metrics:", "", rows_to_markdown(rows)]
    return "\n".join(parts)


def run_model_eval(opts: ModelEvalOptions, settings: EvalSettings) -> dict[str, Any]:
    """Run the conditions, write the output folder, print the table (or the JSON); return the payload."""
    import numpy as np
    from artuga.commands.eval import metrics_row, write_plots
    from artuga.core.io import atomic_dir, write_text_atomic
    from artuga.datasets.predictions import write_predictions
    from artuga.metrics.detection import Prepared
    from artuga.metrics.model_eval import (
        ModelRunner,
        condition_images,
        default_split,
        load_split,
        run_condition,
        sample_rows,
    )
    from artuga.metrics.samples import SampleRow, plot_samples
    from artuga.metrics.tables import json_safe, rows_to_csv

    disabled = check_options(opts)
    mode = _mode(opts)
    picked = opts.model is None
    if picked:
        opts.model = default_model()
    if opts.data is None:
        opts.data = DEFAULT_DATA
        if not opts.data.is_dir():
            raise UsageError(f"no --data given and no ./{DEFAULT_DATA} folder (give --data DIR)")
    if opts.threads is not None:
        import torch

        torch.set_num_threads(opts.threads)
    if opts.out is not None:
        out = opts.out
    else:
        from artuga.model.train import next_run_dir

        out = next_run_dir(EVAL_ROOT, "exp" if mode == "metrics" else mode)
    check_out(out)
    runner = ModelRunner(opts.model, device=opts.device, batch=opts.batch)
    if picked:
        info(f"model: {opts.model} (the latest run; --model to choose)")
    split = opts.split if opts.split is not None else default_split(opts.data)
    if opts.split is None and split == "all":
        info(f"{opts.data}: no test split, evaluating every image (--split all)")
    ev = load_split(opts.data, split)
    conditions, paper, title = _conditions(opts, disabled)

    picks = sample_rows(ev.labels, opts.samples)
    gt = ev.labels[["xmin", "ymin", "xmax", "ymax"]].to_numpy(dtype=np.float64)
    rows: list[dict[str, Any]] = []
    preds_of: list[Any] = []
    samples: list[SampleRow] = []
    for cond in progress(conditions, len(conditions), "eval conditions"):
        k = _rng_index(cond)
        preds = run_condition(runner, ev, cond, opts.seed, k)
        rows.append(metrics_row(ev.labels, preds, settings, condition=cond.label))
        preds_of.append(preds)
        if picks:  # the same images the model saw: the rng is keyed on (seed, condition, row)
            p = preds.iloc[picks]
            samples.append(SampleRow(cond.label, condition_images(ev, cond, opts.seed, k, rows=picks), gt[picks],
                                     p[["xmin", "ymin", "xmax", "ymax"]].to_numpy(float), p["score"].to_numpy(float),
                                     [ev.names[i] for i in picks]))
    band_rows: list[dict[str, Any]] = []
    if opts.altitude is not None:
        from artuga.commands.eval import altitude_rows

        band_rows = altitude_rows(_label_arrays(ev), _pred_arrays(preds_of[0]), opts.altitude, opts.bands, settings)

    about = (f"Model `{opts.model}` (preset {runner.preset or '?'}, epoch {runner.epoch}) on `{opts.data}`, "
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
            write_predictions(tmp / "predictions.csv", preds_of[0])
        else:
            table_rows = rows
            write_text_atomic(tmp / f"{mode}.csv", rows_to_csv(rows))
            write_text_atomic(tmp / f"{mode}.json", json.dumps(json_safe({"rows": rows, "paper": paper}),
                                                               indent=1) + "\n")
            (tmp / "predictions").mkdir()
            for cond, preds in zip(conditions, preds_of, strict=True):
                write_predictions(tmp / "predictions" / f"{cond.slug}.csv", preds)
        write_text_atomic(tmp / f"{mode}.md", _markdown(table_rows, paper, title, about))
        prepared = [(c.label, Prepared.from_frames(ev.labels, p)) for c, p in zip(conditions, preds_of, strict=True)]
        write_plots(prepared, tmp, settings.iou)
        if samples:
            plot_samples(samples, ev.channels, tmp / "samples.png", conf=settings.conf,
                         title=f"{title}: green ground truth, red prediction (dashed: score < {settings.conf:g}); "
                               "R=visual G=thermal B=LiDAR")
        write_text_atomic(tmp / RUN_FILE, json.dumps(run_info, indent=1) + "\n")

    if mode == "metrics":
        payload: dict[str, Any] = json_safe({**rows[0], "split": split, "out": str(out),
                                             **({"altitude": band_rows} if opts.altitude is not None else {})})
    else:
        payload = json_safe({"rows": rows, "paper": paper, "split": split, "out": str(out)})
    if opts.as_json:
        emit_json(payload)
    else:
        show_comparison(rows, paper, f"{title}: {opts.model.name} on {opts.data} ({split}), "
                                     f"conf {settings.conf:g}, IoU {settings.iou:g}")
        if mode == "metrics":
            r = rows[0]
            err_console.print(f"TP {r['tp']}, FP {r['fp']}, FN {r['fn']}, acc_obj {r['acc_obj']:.3f}, "
                              f"acc_box {r['acc_box']:.3f}", highlight=False, soft_wrap=True)
            if band_rows:
                from artuga.commands.eval import show_rows

                show_rows(band_rows, "By altitude band", first_header="Altitude")
        info(f"wrote {out}/ ({mode}.csv, .md, .json, predictions, pr_curve.png, f1_confidence.png"
             + (", samples.png" if samples else "") + ")")
    return payload
