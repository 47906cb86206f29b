"""`artuga predict`: a checkpoint or an ONNX model over a fused dataset or a raw capture.

:func:`predict_dataset` runs :class:`artuga.model.inference.Detector` over the images of a
split (at dataset resolution, streamed in chunks of whole batches), optionally zeroing
modalities first (``disable``, channel names of dataset.yaml), and returns the
docs/formats.md#predictions DataFrame ``image,score,xmin,ymin,xmax,ymax`` in pixels of the
dataset images, one row per image (unlabelled images included).
:func:`predict_capture` fuses a raw capture on the fly and writes detections.csv
(docs/formats.md#detections).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from artuga.core.errors import DataError, UsageError
from artuga.core.io import atomic_path
from artuga.datasets.fused import read_dataset_info
from artuga.datasets.labels import BOX_COLUMNS, LABELS, read_labels
from artuga.fusion.thermal import ThermalMapping, check_same_mapping, dataset_mapping
from artuga.model.data import load_images, select_split
from artuga.model.inference import Detections, Detector, check_disable
from artuga.model.options import PredictOptions

#: Images decoded at a time, in whole batches (the result does not depend on it).
CHUNK = 1024
DETECTION_COLUMNS = ["frame", "timestamp", "altitude_m", "score", *BOX_COLUMNS]


def load_detector(opts: PredictOptions) -> Detector:
    """The --onnx model (ONNX Runtime) or else the --model checkpoint."""
    if opts.onnx is not None:
        return Detector.load(opts.onnx, batch=opts.batch, kind="onnx")
    if opts.model is None:
        raise UsageError("give --model CKPT (or --onnx FILE)")
    return Detector.load(opts.model, device=opts.device, batch=opts.batch, kind="checkpoint")


def predict_dataset(opts: PredictOptions, detector: Detector | None = None) -> pd.DataFrame:
    """Predictions for every image of ``opts.split`` ('all': every image) of the dataset ``opts.data``."""
    if opts.data is None:
        raise UsageError("give --data DIR")
    data = Path(opts.data)
    info = read_dataset_info(data)
    labels = read_labels(data / LABELS, data)
    det = detector or load_detector(opts)
    rows = select_split(labels, None if opts.split == "all" else opts.split)
    if len(rows) == 0:
        raise DataError(f"no images in split {opts.split!r}", data / LABELS)
    check_same_mapping(det.thermal, dataset_mapping(info.extra, data / "dataset.yaml"), data / "dataset.yaml")
    disable = check_disable(opts.disable, det.channels or info.channels)
    names = [str(n) for n in rows["image"]]
    chunk = max(det.batch, CHUNK // det.batch * det.batch)
    parts = []
    for start in range(0, len(names), chunk):
        images = load_images(data, names[start:start + chunk], info.image_size)
        parts.append(det.detect(images, info.channels, disable))
    return Detections.concat(parts).frame(names)


def predict_capture(opts: PredictOptions, size: int | None = None, fit: str | None = None,
                    workers: int = 1) -> pd.DataFrame:
    """Fuse the raw capture ``opts.capture`` (``artuga fuse``'s defaults unless ``size``/``fit``
    are given), detect, write ``opts.out`` as detections.csv (docs/formats.md#detections).

    Boxes are mapped back from the fused raster to visual-camera pixels (inverse of the fuse
    fit, clipped to the image); frames the fuser skipped get no row.
    """
    import tempfile
    from dataclasses import replace

    from artuga.datasets.capture import CaptureLayout, read_frames
    from artuga.fusion.fuse import FuseConfig, fuse_capture, make_fit
    from artuga.geometry.calibration import load_calibration

    if opts.capture is None:
        raise UsageError("give --capture DIR")
    capture, out = Path(opts.capture), Path(opts.out)
    layout = CaptureLayout(capture)
    calib = load_calibration(layout.calibration)
    defaults = FuseConfig()
    det = load_detector(opts)
    # fused the way the model's training data was (a model from before the modes: fixed)
    thermal = det.thermal or ThermalMapping("fixed")
    config = FuseConfig(size=size or defaults.size, fit=fit or defaults.fit, **thermal.fuse_options())
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".predict-fuse.", dir=out.parent) as tmp:
        fused = Path(tmp) / "fused"
        fuse_capture(capture, fused, config, workers=workers)
        preds = predict_dataset(replace(opts, data=fused, split="all"), det)
    m = make_fit(calib.visual.width, calib.visual.height, config.size, config.fit)
    w, h = calib.visual.width, calib.visual.height
    xyxy = preds[BOX_COLUMNS].to_numpy(dtype=np.float64).copy()
    xyxy[:, [0, 2]] = np.clip((xyxy[:, [0, 2]] - m.ox) / m.sx, 0, w)
    xyxy[:, [1, 3]] = np.clip((xyxy[:, [1, 3]] - m.oy) / m.sy, 0, h)
    det_df = pd.DataFrame({"frame": [Path(p).stem for p in preds["image"]], "score": preds["score"],
                           **{c: xyxy[:, j] for j, c in enumerate(BOX_COLUMNS)}})
    if layout.frames.is_file():
        table = read_frames(layout.frames)
        frames = pd.DataFrame({"frame": table.frame, "timestamp": table.timestamp, "altitude_m": table.altitude_m})
        det_df = det_df.merge(frames, on="frame", how="left")
    else:
        det_df["timestamp"] = det_df["altitude_m"] = np.nan
    det_df = det_df[DETECTION_COLUMNS]
    with atomic_path(out) as tmp_csv:
        det_df.to_csv(tmp_csv, index=False, float_format="%.6f")
    return det_df
