"""Inference over a fused dataset: predictions.csv (docs/formats.md#predictions), one row per image.

``predict_dataset`` runs a checkpoint (PyTorch) or an exported ONNX model (onnxruntime)
over the images of a split, optionally zeroing modalities (``disable``, channel names of
dataset.yaml) before inference, and returns a DataFrame ``image,score,xmin,ymin,xmax,ymax``
in pixels of the dataset images. ``artuga eval --model`` can call it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from artuga.core.errors import DataError, UsageError
from artuga.core.io import atomic_path
from artuga.datasets.fused import LABELS, read_dataset_info, read_labels
from artuga.model.data import FusedDataset
from artuga.model.train import pick_device, predict_arrays, predictions_frame

PREDICTION_COLUMNS = ["image", "score", "xmin", "ymin", "xmax", "ymax"]


def _disable_indices(channels: Sequence[str], disable: Sequence[str]) -> list[int]:
    out = []
    for name in disable:
        if name not in channels:
            raise UsageError(f"--disable {name!r}: the model's channels are {', '.join(channels)}")
        out.append(list(channels).index(name))
    return out


def predict_dataset(
    model: str | Path | None,
    data: str | Path,
    split: str | None = None,
    disable: Sequence[str] = (),
    device: str = "auto",
    onnx: str | Path | None = None,
    batch: int = 64,
) -> pd.DataFrame:
    """Predictions for every image of ``split`` (None or 'all': every image) of a fused dataset."""
    data = Path(data)
    info = read_dataset_info(data)
    labels = read_labels(data / LABELS, data)
    if onnx is not None:
        from artuga.model.export import onnx_metadata, onnx_session

        session = onnx_session(onnx)
        meta = onnx_metadata(session)
        shape = session.get_inputs()[0].shape
        size = int(meta.get("config", {}).get("input_size", shape[-1]))
        channels = list(meta.get("channels", info.channels))
    else:
        if model is None:
            raise UsageError("give --model CKPT (or --onnx FILE)")
        from artuga.model.checkpoint import model_from_checkpoint

        net, ckpt = model_from_checkpoint(model)
        size = net.config.input_size
        channels = list(ckpt.get("channels", info.channels))
    ds = FusedDataset(data, split, size, channels, labels=labels, info=info)
    if len(ds) == 0:
        raise DataError(f"no images in split {split!r}", data / LABELS)
    for idx in _disable_indices(channels, disable):
        ds.images[:, idx] = 0
    w, h = info.image_size
    if onnx is not None:
        objs, boxes = [], []
        for start in range(0, len(ds), batch):
            x = ds.images[start : start + batch].astype(np.float32) / 255.0
            score, box = session.run(None, {"images": x})
            objs.append(score)
            boxes.append(box)
        score = np.concatenate(objs).astype(np.float64)
        # the ONNX graph outputs probabilities; turn them back into logits for the shared decoder
        logit = torch.logit(torch.from_numpy(score).clamp(1e-12, 1 - 1e-12))
        return predictions_frame(ds.labels["image"], logit, torch.from_numpy(np.concatenate(boxes)), w, h)
    dev = pick_device(device)
    net.to(dev)
    obj, box = predict_arrays(net, ds, dev, batch=batch)
    return predictions_frame(ds.labels["image"], obj, box, w, h)


def write_predictions(path: str | Path, df: pd.DataFrame) -> None:
    """predictions.csv atomically (6 decimals)."""
    with atomic_path(path) as tmp:
        df[PREDICTION_COLUMNS].to_csv(tmp, index=False, float_format="%.6f")


DETECTION_COLUMNS = ["frame", "timestamp", "altitude_m", "score", "xmin", "ymin", "xmax", "ymax"]


def predict_capture(
    model: str | Path | None,
    capture: str | Path,
    out: str | Path,
    onnx: str | Path | None = None,
    device: str = "auto",
    batch: int = 64,
    disable: Sequence[str] = (),
    size: int = 160,
    fit: str = "letterbox",
    workers: int = 1,
) -> pd.DataFrame:
    """Fuse a raw capture on the fly (``artuga fuse`` defaults), detect, write detections.csv
    (docs/formats.md#detections).

    Boxes are mapped back from the fused raster to visual-camera pixels (inverse of the fuse
    fit, clipped to the image); frames the fuser skipped get no row.
    """
    import tempfile

    from artuga.datasets.capture import CaptureLayout
    from artuga.fusion.fuse import FuseConfig, fuse_capture, make_fit
    from artuga.geometry.calibration import load_calibration

    capture, out = Path(capture), Path(out)
    layout = CaptureLayout(capture)
    calib = load_calibration(layout.calibration)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".predict-fuse.", dir=out.parent) as tmp:
        fused = Path(tmp) / "fused"
        fuse_capture(capture, fused, FuseConfig(size=size, fit=fit), workers=workers)
        preds = predict_dataset(model, fused, None, disable, device, onnx, batch)
    m = make_fit(calib.visual.width, calib.visual.height, size, fit)
    w, h = calib.visual.width, calib.visual.height
    xyxy = preds[["xmin", "ymin", "xmax", "ymax"]].to_numpy(dtype=np.float64).copy()
    xyxy[:, [0, 2]] = np.clip((xyxy[:, [0, 2]] - m.ox) / m.sx, 0, w)
    xyxy[:, [1, 3]] = np.clip((xyxy[:, [1, 3]] - m.oy) / m.sy, 0, h)
    frames = pd.read_csv(layout.frames, dtype={"frame": str})
    det = pd.DataFrame(
        {
            "frame": [Path(p).stem for p in preds["image"]],
            "score": preds["score"],
            "xmin": xyxy[:, 0],
            "ymin": xyxy[:, 1],
            "xmax": xyxy[:, 2],
            "ymax": xyxy[:, 3],
        }
    )
    cols = [c for c in ("frame", "timestamp", "altitude_m") if c in frames.columns]
    det = det.merge(frames[cols], on="frame", how="left")
    for c in ("timestamp", "altitude_m"):
        if c not in det.columns:
            det[c] = np.nan
    det = det[DETECTION_COLUMNS]
    with atomic_path(out) as tmp_csv:
        det.to_csv(tmp_csv, index=False, float_format="%.6f")
    return det
