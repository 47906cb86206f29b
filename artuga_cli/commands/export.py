"""`artuga export`: a trained ViTAL as an ONNX model (dynamic batch, opset 17)."""

from __future__ import annotations

from pathlib import Path

import typer
from artuga.core.console import emit_json, info
from artuga.model.options import ExportOptions

EXAMPLES = """
Examples:

  artuga export --model runs/train/exp/best.pt --onnx vital.onnx

  artuga predict --onnx vital.onnx --data dataset --out predictions.csv
"""

HELP = (
    "Export to ONNX (opset 17, dynamic batch): input `images` (batch, 3, S, S) float in [0, 1]; outputs "
    "`score` (batch,) objectness in [0, 1] and `box` (batch, 4) normalized xyxy."
)


def export(
    model: Path = typer.Option(..., "--model", help="Checkpoint written by `artuga train`."),
    onnx: Path = typer.Option(..., "--onnx", help="ONNX file to write."),
    opset: int = typer.Option(ExportOptions.opset, "--opset", min=14, help="ONNX opset."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON summary on stdout."),
) -> None:
    """Export a ViTAL checkpoint to ONNX (see HELP)."""
    from artuga.model.export import export_onnx

    summary = export_onnx(model, onnx, opset)
    info(
        f"wrote {onnx} (preset {summary['preset']}, opset {summary['opset']}, input batch x 3 x "
        f"{summary['input'][2]} x {summary['input'][3]}, {summary['bytes'] / 1e6:.1f} MB)"
    )
    if as_json:
        emit_json(summary)


def register(app: typer.Typer) -> None:
    app.command("export", help=HELP + "\n\n" + EXAMPLES, short_help="Export a trained ViTAL to ONNX.")(export)
