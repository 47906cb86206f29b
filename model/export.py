"""ONNX export of a ViTAL checkpoint.

The exported graph is :class:`artuga.model.vital.ViTALInference` around the checkpoint's
inference form (:func:`artuga.model.vital_fused.fuse_for_inference`: BatchNorm folded, the
wide stem convolution as Winograd F(2x2, 3x3)):
input ``images`` (batch, 3, S, S) float32 in [0, 1] (channels as the checkpoint's
``channels``), outputs ``score`` (batch,) objectness in [0, 1] and ``box`` (batch, 4) normalized
xyxy in [0, 1] (multiply by the image width/height for pixels). The batch axis is dynamic;
opset 17 (TorchScript exporter; the dynamo exporter needs onnxscript). The model's config and
channel order are stored as ONNX metadata (``artuga.config``, ``artuga.channels``).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import torch
from artuga.core.errors import OutputError
from artuga.core.io import atomic_path
from artuga.datasets.fused import CHANNELS
from artuga.model.checkpoint import model_from_checkpoint
from artuga.model.options import ExportOptions
from artuga.model.vital import ViTALInference
from artuga.model.vital_fused import fuse_for_inference

OPSET = ExportOptions.opset


def export_onnx(model_path: str | Path, onnx_path: str | Path, opset: int = OPSET) -> dict[str, Any]:
    """Write ``onnx_path`` from the checkpoint ``model_path``; returns a summary dict."""
    import onnx

    model, ckpt = model_from_checkpoint(model_path)
    cfg = model.config
    wrapper = ViTALInference(fuse_for_inference(model)).eval()
    dummy = torch.rand(2, 3, cfg.input_size, cfg.input_size)
    onnx_path = Path(onnx_path)
    if onnx_path.is_dir():
        raise OutputError("is a folder; give a file name such as model.onnx", onnx_path)
    with atomic_path(onnx_path) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(wrapper, (dummy,), str(tmp), input_names=["images"], output_names=["score", "box"],
                          dynamic_axes={"images": {0: "batch"}, "score": {0: "batch"}, "box": {0: "batch"}},
                          opset_version=opset, dynamo=False)
        proto = onnx.load(str(tmp))
        meta = {"artuga.config": json.dumps(ckpt["config"]),
                "artuga.channels": json.dumps(list(ckpt.get("channels", CHANNELS))),
                "artuga.format": "artuga.vital.onnx/1"}
        if isinstance(ckpt.get("thermal"), dict):  # the fuse thermal mapping of the training data
            meta["artuga.thermal"] = json.dumps(ckpt["thermal"])
        for k, v in meta.items():
            entry = proto.metadata_props.add()
            entry.key, entry.value = k, v
        onnx.checker.check_model(proto)
        onnx.save(proto, str(tmp))
    return {"onnx": str(onnx_path), "opset": opset, "input": [None, 3, cfg.input_size, cfg.input_size],
            "preset": cfg.preset, "bytes": onnx_path.stat().st_size}


def onnx_session(path: str | Path, threads: int | None = None) -> Any:
    """An onnxruntime CPU InferenceSession (DataError naming the file when it is not an ONNX model)."""
    import onnxruntime as ort
    from artuga.core.errors import DataError

    path = Path(path)
    if not path.is_file():
        raise DataError("ONNX model not found", path)
    opts = ort.SessionOptions()
    if threads:
        opts.intra_op_num_threads = threads
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own exception types
        raise DataError(f"not a loadable ONNX model ({str(exc).splitlines()[0][:160]})", path) from exc


def onnx_metadata(session: Any) -> dict[str, Any]:
    meta = session.get_modelmeta().custom_metadata_map
    out: dict[str, Any] = {}
    if "artuga.config" in meta:
        out["config"] = json.loads(meta["artuga.config"])
    if "artuga.channels" in meta:
        out["channels"] = json.loads(meta["artuga.channels"])
    if "artuga.thermal" in meta:
        out["thermal"] = json.loads(meta["artuga.thermal"])
    return out
