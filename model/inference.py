"""The one inference path of ViTAL: arrays in, scores and boxes out.

Training's validation, `artuga predict`, `artuga eval --model` and the lander all go
through here, so a model sees exactly what it was trained on::

    images (N, H, W, 3) uint8, channel i = channels[i] (dataset.yaml order; None: the model's)
      -> switched-off modalities zeroed by name              artuga.datasets.fused.zero_modalities
                                                             (the rule of augment's modality dropout)
      -> resized to S x S: cv2 INTER_AREA when shrinking, INTER_LINEAR when growing, none at S
      -> reordered to the model's channel order               (N, 3, S, S) uint8     preprocess()
      -> float32 / 255, the network in batches of ``batch``   logits (N,), boxes (N, 4)  forward()
      -> score = sigmoid(logit) (N,); box = clip(xyxy, 0, 1) * (W, H, W, H) (N, 4)   Detections

Boxes are float xyxy pixels of the *input* images (docs/formats.md#conventions): the model's
normalized boxes do not change under the resize. A :class:`Detector` wraps a checkpoint
(PyTorch, any device; the network in its inference form, ``artuga.model.vital_fused``: the
same function with BatchNorm folded and the wide stem convolution as Winograd) or an exported ONNX
model (ONNX Runtime, CPU) behind one API::

    det = Detector.load("runs/train/exp/best.pt", device="auto", batch=64)
    found = det.detect(images, channels=["visual", "thermal", "lidar"], disable=("lidar",))
    found.score, found.boxes                     # (N,), (N, 4) pixels of the images
    score, box = det.detect_one(image)           # batch 1: float, (4,)

The result is the same whatever the batch size up to float rounding (about 1e-6 px).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import torch
from artuga.core.errors import DataError, UsageError
from artuga.datasets.fused import zero_modalities
from artuga.fusion.thermal import ThermalMapping, model_mapping
from artuga.model.device import autocast, pick_device
from artuga.model.vital_fused import fuse_for_inference

if TYPE_CHECKING:
    import pandas as pd
    from artuga.datasets.predictions import PredictionArrays


def channel_order(have: Sequence[str], want: Sequence[str] | None, where: Path | None = None) -> list[int]:
    """Indices that reorder channels ``have`` into ``want`` (identity when want is None or equal);
    DataError naming ``where`` when they are not the same modalities."""
    if want is None or list(want) == list(have):
        return [0, 1, 2]
    if sorted(want) != sorted(have):
        raise DataError(f"channels {list(have)} do not match the model's {list(want)}", where)
    return [list(have).index(c) for c in want]


def check_disable(disable: Sequence[str], channels: Sequence[str]) -> tuple[str, ...]:
    """``disable`` as a tuple; UsageError naming --disable when a name is not one of ``channels``."""
    for name in disable:
        if name not in channels:
            raise UsageError(f"--disable: unknown modality {name!r} (choose from {', '.join(channels)}, "
                             "comma-separated)")
    return tuple(disable)


def resize(image: np.ndarray, size: int) -> np.ndarray:
    """(H, W, C) uint8 -> (S, S, C): INTER_AREA when shrinking, INTER_LINEAR when growing, as is at S."""
    h, w = image.shape[:2]
    if (w, h) == (size, size):
        return image
    return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA if w > size else cv2.INTER_LINEAR)


def preprocess(images: np.ndarray, size: int, channels: Sequence[str] | None = None,
               model_channels: Sequence[str] | None = None, disable: Sequence[str] = (),
               where: Path | None = None) -> np.ndarray:
    """(N, H, W, 3) or (H, W, 3) uint8 in ``channels`` order -> (N, 3, S, S) uint8 in the model's order.

    ``disable`` names modalities to zero (by name in ``channels``; None: the model's order);
    ``where`` is the file a channel mismatch is reported against.
    """
    arr = np.asarray(images)
    if arr.ndim == 3:
        arr = arr[None]
    if arr.ndim != 4 or arr.shape[-1] != 3 or arr.dtype != np.uint8:
        raise DataError(f"expected (N, H, W, 3) uint8 images, got {arr.shape} {arr.dtype}", where)
    have = list(channels) if channels is not None else list(model_channels) if model_channels is not None else None
    if disable:
        if have is None:
            raise UsageError("--disable needs the channel order of the images")
        arr = zero_modalities(arr, have, check_disable(disable, have))
    perm = channel_order(have, model_channels, where) if have is not None else [0, 1, 2]
    out = np.empty((len(arr), 3, size, size), dtype=np.uint8)
    for i in range(len(arr)):
        out[i] = resize(arr[i], size).transpose(2, 0, 1)[perm]
    return out


@torch.no_grad()
def forward(model: torch.nn.Module, x: np.ndarray, device: torch.device, batch: int = 64,
            amp: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """Raw outputs of ``model`` (put in eval mode) on preprocessed images x (N, 3, S, S) uint8:
    (objectness logits (N,), normalized xyxy boxes (N, 4)), float32 on the CPU."""
    model.eval()
    objs, boxes = [], []
    for start in range(0, len(x), max(1, int(batch))):
        t = torch.from_numpy(np.ascontiguousarray(x[start:start + batch])).to(device, non_blocking=True)
        with autocast(device, amp):
            o, b = model(t.float().div_(255.0))
        objs.append(o.float().cpu())
        boxes.append(b.float().cpu())
    if not objs:
        return torch.zeros(0), torch.zeros(0, 4)
    return torch.cat(objs), torch.cat(boxes)


@dataclass
class Detections:
    """score: (N,) float64 objectness in [0, 1]; boxes: (N, 4) float64 xyxy pixels of the images."""

    score: np.ndarray
    boxes: np.ndarray

    def __len__(self) -> int:
        return len(self.score)

    @classmethod
    def decode(cls, score: torch.Tensor, box: torch.Tensor, width: float, height: float) -> Detections:
        """Probabilities (N,) and normalized xyxy (N, 4) -> boxes clipped to [0, 1] times (W, H, W, H)."""
        scale = torch.tensor([width, height, width, height], dtype=box.dtype, device=box.device)
        return cls(score.double().cpu().numpy(), (box.clamp(0.0, 1.0) * scale).double().cpu().numpy())

    @classmethod
    def from_logits(cls, logit: torch.Tensor, box: torch.Tensor, width: float, height: float) -> Detections:
        return cls.decode(torch.sigmoid(logit), box, width, height)

    @classmethod
    def concat(cls, parts: Sequence[Detections]) -> Detections:
        if not parts:
            return cls(np.zeros(0), np.zeros((0, 4)))
        return cls(np.concatenate([p.score for p in parts]), np.concatenate([p.boxes for p in parts]))

    def arrays(self, names: Sequence[str]) -> PredictionArrays:
        """docs/formats.md#predictions rows, one per image."""
        from artuga.datasets.predictions import PredictionArrays

        return PredictionArrays(np.array([str(n) for n in names], dtype=str), self.score, self.boxes)

    def frame(self, names: Sequence[str]) -> pd.DataFrame:
        """docs/formats.md#predictions as a DataFrame (image, score, xmin, ymin, xmax, ymax)."""
        from artuga.datasets.predictions import predictions_frame

        return predictions_frame(names, self.score, self.boxes)


class Detector:
    """A trained ViTAL ready for batched or single-frame inference (see the module docstring).

    input_size: S; channels: the model's channel order (None: unknown, images are taken as
    they are); backend: 'torch' or 'onnx'; preset, epoch: from the checkpoint (epoch None for ONNX).
    """

    def __init__(self, backend: str, input_size: int, channels: Sequence[str] | None, batch: int = 64,
                 path: Path | None = None, model: torch.nn.Module | None = None,
                 device: torch.device | None = None, session: Any = None, preset: str = "",
                 epoch: int | None = None, thermal: ThermalMapping | None = None) -> None:
        self.backend = backend
        self.input_size = int(input_size)
        self.channels = [str(c) for c in channels] if channels else None
        self.batch = max(1, int(batch))
        self.path = path
        self.model = model
        self.device = device or torch.device("cpu")
        self.session = session
        self.preset = preset
        self.epoch = epoch
        self.thermal = thermal  # how its training data's thermal channel was fused (None: not recorded)

    @classmethod
    def load(cls, path: str | Path, device: str = "auto", batch: int = 64, kind: str = "auto",
             threads: int | None = None) -> Detector:
        """A checkpoint written by `artuga train` or (kind 'onnx', or 'auto' and a .onnx name) an
        ONNX model written by `artuga export`; one-line DataError naming the file otherwise."""
        path = Path(path)
        if kind == "onnx" or (kind == "auto" and path.suffix.lower() == ".onnx"):
            from artuga.model.export import onnx_metadata, onnx_session

            session = onnx_session(path, threads)
            meta = onnx_metadata(session)
            config = meta.get("config", {})
            size = int(config.get("input_size", session.get_inputs()[0].shape[-1]))
            return cls("onnx", size, meta.get("channels"), batch, path, session=session,
                       preset=str(config.get("preset", "")), thermal=model_mapping(meta))
        from artuga.model.checkpoint import model_from_checkpoint

        dev = pick_device(device)
        net, ckpt = model_from_checkpoint(path, map_location="cpu")
        return cls("torch", net.config.input_size, ckpt.get("channels"), batch, path,
                   model=fuse_for_inference(net).to(dev), device=dev,
                   preset=str(ckpt.get("config", {}).get("preset", "")), epoch=ckpt.get("epoch"),
                   thermal=model_mapping(ckpt))

    @classmethod
    def from_model(cls, model: torch.nn.Module, channels: Sequence[str] | None = None,
                   device: torch.device | None = None, batch: int = 64) -> Detector:
        """A Detector around a ViTAL already in memory (its ``config.input_size``), in its inference form."""
        dev = device or next(model.parameters()).device
        return cls("torch", model.config.input_size, channels, batch, model=fuse_for_inference(model).to(dev),
                   device=dev, preset=str(model.config.preset))

    def prepare(self, images: np.ndarray, channels: Sequence[str] | None = None,
                disable: Sequence[str] = ()) -> np.ndarray:
        """:func:`preprocess` for this model: (N, 3, S, S) uint8 in its channel order."""
        return preprocess(images, self.input_size, channels, self.channels, disable, self.path)

    def raw(self, x: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Preprocessed x (N, 3, S, S) uint8 -> (score (N,), normalized xyxy (N, 4)), float32 on the CPU."""
        if self.backend == "torch":
            logit, box = forward(self.model, x, self.device, self.batch)
            return torch.sigmoid(logit), box
        scores, boxes = [], []
        for start in range(0, len(x), self.batch):
            s, b = self.session.run(None, {"images": x[start:start + self.batch].astype(np.float32) / 255.0})
            scores.append(torch.from_numpy(s))
            boxes.append(torch.from_numpy(b))
        if not scores:
            return torch.zeros(0), torch.zeros(0, 4)
        return torch.cat(scores), torch.cat(boxes)

    def detect(self, images: np.ndarray, channels: Sequence[str] | None = None,
               disable: Sequence[str] = ()) -> Detections:
        """Images (N, H, W, 3) or (H, W, 3) uint8 in ``channels`` order (None: the model's) -> one
        detection per image, boxes in pixels of these images."""
        arr = np.asarray(images)
        h, w = arr.shape[-3:-1]
        score, box = self.raw(self.prepare(arr, channels, disable))
        return Detections.decode(score, box, float(w), float(h))

    def detect_one(self, image: np.ndarray, channels: Sequence[str] | None = None,
                   disable: Sequence[str] = ()) -> tuple[float, np.ndarray]:
        """One (H, W, 3) frame -> (score, xyxy box (4,) in its pixels)."""
        found = self.detect(image, channels, disable)
        return float(found.score[0]), found.boxes[0]
