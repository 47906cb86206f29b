"""The images of a fused dataset (docs/formats.md#dataset) for training and inference.

:func:`load_images` decodes images at dataset resolution, ``(N, H, W, 3)`` uint8 in
dataset.yaml channel order (what predict and eval feed the one inference path).
:class:`FusedDataset` is the torch Dataset of training: each item is ``(image, objectness,
box, index)``: image (3, S, S) float32 in [0, 1], preprocessed by
``artuga.model.inference.preprocess`` (the resize and channel order every inference uses);
objectness float 0/1; box (4,) normalized xyxy (pixels / (W, H) of the dataset image, so
resizing does not change it; zeros for negatives). Images are decoded once and kept as
uint8 in memory (6890 images at 96x96 take 190 MB).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from artuga.core.errors import DataError
from artuga.datasets.fused import DatasetInfo, read_dataset_info, read_image
from artuga.datasets.labels import BOX_COLUMNS, LABELS, read_labels, refuse_unlabelled, resolve_image
from artuga.model.inference import channel_order, preprocess
from torch.utils.data import Dataset


def load_image(path: Path, expect_wh: tuple[int, int] | None) -> np.ndarray:
    """Read a 3-channel 8-bit PNG -> (H, W, 3) uint8; DataError naming the file otherwise."""
    return read_image(path, expect_wh)[1]


def load_images(root: Path, names: Sequence[str], size: tuple[int, int], labels_path: Path | None = None,
                first_row: int = 2) -> np.ndarray:
    """Images ``names`` (relative to ``root``) -> (N, H, W, 3) uint8; errors name the image (or the
    labels.csv row ``first_row + i`` for a path that leaves the folder)."""
    w, h = size
    out = np.empty((len(names), h, w, 3), dtype=np.uint8)
    for i, rel in enumerate(names):
        out[i] = load_image(resolve_image(root, rel, labels_path, first_row + i), (w, h))
    return out


def select_split(df: pd.DataFrame, split: str | Sequence[str] | None) -> pd.DataFrame:
    """The rows of one split, of several, or (None or 'all') every row; index 0..N-1."""
    if split is None or split == "all":
        return df.reset_index(drop=True)
    splits = [split] if isinstance(split, str) else list(split)
    return df[df["split"].isin(splits)].reset_index(drop=True)


class FusedDataset(Dataset):
    """Images and labels of one or more splits of a fused dataset, resized to ``input_size``."""

    def __init__(self, root: str | Path, split: str | Sequence[str] | None, input_size: int,
                 channels: Sequence[str] | None = None, labels: pd.DataFrame | None = None,
                 info: DatasetInfo | None = None) -> None:
        self.root = Path(root)
        self.info = info if info is not None else read_dataset_info(self.root)
        all_labels = labels if labels is not None else read_labels(self.root / LABELS, self.root)
        self.labels = select_split(all_labels, split)
        self.input_size = int(input_size)
        where = self.root / "dataset.yaml"
        channel_order(self.info.channels, channels, where)  # a mismatch fails before any image is read
        w, h = self.info.image_size
        s = self.input_size
        self.images = np.empty((len(self.labels), 3, s, s), dtype=np.uint8)
        for i, rel in enumerate(self.labels["image"]):
            img = load_image(resolve_image(self.root, rel), (w, h))
            self.images[i] = preprocess(img, s, self.info.channels, channels, where=where)[0]
        self.objectness = self.labels["objectness"].to_numpy(dtype=np.float32)
        boxes = self.labels[BOX_COLUMNS].to_numpy(dtype=np.float64) / np.array([w, h, w, h], dtype=np.float64)
        self.boxes = np.nan_to_num(boxes, nan=0.0).astype(np.float32)

    def __len__(self) -> int:
        return len(self.labels)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
        img = torch.from_numpy(self.images[i]).float().div_(255.0)
        return img, torch.tensor(self.objectness[i]), torch.from_numpy(self.boxes[i]), i


def check_training_data(root: str | Path) -> tuple[DatasetInfo, pd.DataFrame]:
    """Read a dataset for training; DataError on no training positives or no validation split."""
    root = Path(root)
    info = read_dataset_info(root)
    labels_path = root / LABELS
    labels = read_labels(labels_path, root)
    refuse_unlabelled(labels["objectness"].to_numpy(), labels_path, "training")
    train = labels[labels["split"] == "train"]
    val = labels[labels["split"] == "val"]
    if len(train) == 0:
        raise DataError("no images in the train split", labels_path)
    if int(train["objectness"].sum()) == 0:
        raise DataError("no positive samples (objectness 1) in the train split: nothing to learn boxes from",
                        labels_path)
    if len(val) == 0:
        raise DataError("no validation split (no row has split 'val'; run `artuga split` first)", labels_path)
    return info, labels
