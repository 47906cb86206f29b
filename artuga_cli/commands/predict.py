"""`artuga predict`: run a trained ViTAL over a fused dataset -> predictions.csv (docs/formats.md#predictions)."""

from __future__ import annotations

from pathlib import Path

import typer
from artuga.core.console import emit_json, info
from artuga.core.errors import UsageError
from artuga.model.options import SPLIT_CHOICES, PredictOptions

D = PredictOptions  # the defaults of every option below

EXAMPLES = """
Examples:

  artuga predict --model runs/train/exp/best.pt --data dataset --out predictions.csv

  artuga predict --model runs/train/exp/best.pt --data dataset --split test --out test_predictions.csv

  artuga predict --onnx vital.onnx --data dataset --split test --out predictions.csv
"""


def predict(
    model: Path | None = typer.Option(
        None, "--model", help="Checkpoint written by `artuga train` (best.pt)."
    ),
    data: Path | None = typer.Option(None, "--data", help="Fused dataset folder (docs/formats.md#dataset)."),
    capture: Path | None = typer.Option(
        None, "--capture", help="Raw capture folder -> detections.csv (docs/formats.md#detections); "
        "needs `artuga fuse`."
    ),
    split: str = typer.Option(D.split, "--split", help="train, val, test or all."),
    out: Path = typer.Option(D.out, "--out", help="Output CSV."),
    onnx: Path | None = typer.Option(
        None, "--onnx", help="Use this exported ONNX model (ONNX Runtime) instead of --model."
    ),
    disable: str = typer.Option(
        "", "--disable", help="Zero these channels first, e.g. lidar or lidar,thermal."
    ),
    device: str = typer.Option(D.device, "--device", help="auto, cpu, cuda or mps (PyTorch only)."),
    batch: int = typer.Option(D.batch, "--batch", min=1, help="Inference batch size."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON summary on stdout."),
) -> None:
    """Predict one box and objectness score per image (image,score,xmin,ymin,xmax,ymax in pixels)."""
    if (data is None) == (capture is None):
        raise UsageError("give exactly one of --data DIR or --capture DIR")
    if model is None and onnx is None:
        raise UsageError("give --model CKPT or --onnx FILE")
    if split not in SPLIT_CHOICES:
        raise UsageError(f"--split must be train, val, test or all (got {split!r})")
    disabled = tuple(c.strip() for c in disable.split(",") if c.strip())
    opts = PredictOptions(model=model, onnx=onnx, data=data, capture=capture, split=split, out=out,
                          disable=disabled, device=device, batch=batch)
    if capture is not None:
        from artuga.model.predict import predict_capture

        df = predict_capture(opts)
        info(f"wrote {out} ({len(df)} frames)")
        if as_json:
            emit_json({"out": str(out), "frames": len(df)})
        return
    from artuga.datasets.predictions import write_predictions
    from artuga.model.predict import predict_dataset

    df = predict_dataset(opts)
    write_predictions(out, df)
    info(f"wrote {out} ({len(df)} images, {int((df['score'] >= 0.5).sum())} with score >= 0.5)")
    if as_json:
        emit_json({"out": str(out), "images": len(df), "positive_at_0.5": int((df["score"] >= 0.5).sum())})


def register(app: typer.Typer) -> None:
    app.command("predict", help=(predict.__doc__ or "") + "\n\n" + EXAMPLES)(predict)
