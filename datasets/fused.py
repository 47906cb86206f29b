"""The fused dataset folder (docs/formats.md#dataset): dataset.yaml and the modality channels.

    dataset/
      dataset.yaml   name, image_size [W, H], channels [visual, thermal, lidar], (source, seed, counts)
      images/<name>.png   3-channel 8-bit; array channel i is modality i
      labels.csv     see artuga.datasets.labels (its one reader and writer)

``CHANNELS`` is the modality list (the default channel order); :func:`zero_modalities` is the
one rule for a switched-off modality (its channel is all zeros), used alike by augment's
modality dropout, ``predict --disable`` and ``eval --disable/--ablation``. This module imports
numpy only (yaml inside the functions), so the numpy-only packages can use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError
from artuga.core.io import write_text_atomic

DATASET_YAML = "dataset.yaml"
#: The modalities, in the default channel order of a fused image.
CHANNELS: tuple[str, ...] = ("visual", "thermal", "lidar")


@dataclass
class DatasetInfo:
    """Contents of dataset.yaml."""

    name: str
    image_size: tuple[int, int]  # (W, H)
    channels: list[str] = field(default_factory=lambda: list(CHANNELS))
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def labelled(self) -> bool:
        """False when dataset.yaml says ``labelled: false`` (fused from a capture without ground truth)."""
        return bool(self.extra.get("labelled", True))

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "image_size": [int(self.image_size[0]), int(self.image_size[1])],
                "channels": list(self.channels), **self.extra}


def read_dataset_info(root: str | Path) -> DatasetInfo:
    """Read ``root/dataset.yaml``; raise DataError naming the file on problems."""
    import yaml

    path = Path(root) / DATASET_YAML
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise DataError("not found (is this a dataset folder written by `artuga fuse`?)", path) from exc
    except (OSError, yaml.YAMLError) as exc:
        raise DataError(f"cannot read ({str(exc).splitlines()[0]})", path) from exc
    if not isinstance(data, dict):
        raise DataError("not a mapping", path)
    try:
        w, h = (int(v) for v in data["image_size"])
        channels = [str(c) for c in data.get("channels", CHANNELS)]
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError("image_size must be [W, H]", path) from exc
    if len(channels) != 3:
        raise DataError(f"channels must list 3 modalities, got {channels}", path)
    extra = {k: v for k, v in data.items() if k not in ("name", "image_size", "channels")}
    return DatasetInfo(str(data.get("name", Path(root).name)), (w, h), channels, extra)


def write_dataset_info(root: str | Path, info: DatasetInfo) -> None:
    import yaml

    write_text_atomic(Path(root) / DATASET_YAML, yaml.safe_dump(info.to_dict(), sort_keys=False))


def read_image(path: str | Path, image_size: tuple[int, int] | None,
               row: int | None = None) -> tuple[bytes, np.ndarray]:
    """Read one dataset image: (file bytes, ``(H, W, 3)`` uint8 array), the one reader of images/*.png.

    Refused with a DataError naming the file: unreadable, empty or undecodable, not 3-channel
    8-bit, or not ``image_size`` (W, H) of dataset.yaml.
    """
    import cv2

    path = Path(path)
    where = f" (labels.csv row {row})" if row is not None else ""
    try:
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise DataError(f"image not found{where}", path) from exc
    except OSError as exc:
        raise DataError(f"cannot read image{where} ({exc.strerror or exc})", path) from exc
    if not data:
        raise DataError(f"image file is empty (0 bytes){where}", path)
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DataError(f"not a readable image{where}", path)
    channels = 1 if image.ndim == 2 else image.shape[2]
    if channels != 3:
        raise DataError(f"image has {channels} channel{'s' if channels != 1 else ''}, a fused image needs 3 "
                        "(visual, thermal, lidar)", path)
    if image.dtype != np.uint8:
        raise DataError(f"image is {image.dtype}, a fused image is 8-bit", path)
    if image_size is not None and (image.shape[1], image.shape[0]) != tuple(image_size):
        raise DataError(f"image is {image.shape[1]}x{image.shape[0]} but dataset.yaml image_size is "
                        f"{image_size[0]}x{image_size[1]} (all images of a dataset have that size)", path)
    return data, image


def channel_index(channels: Sequence[str], name: str) -> int:
    """Index of modality ``name`` in ``channels`` (dataset.yaml order); ValueError if absent."""
    try:
        return list(channels).index(name)
    except ValueError as exc:
        raise ValueError(f"modality {name!r} is not one of the channels {list(channels)}") from exc


def zero_modalities(images: np.ndarray, channels: Sequence[str], names: Sequence[str]) -> np.ndarray:
    """A switched-off modality reads all zeros: a copy of ``images`` with the channels named in
    ``names`` set to 0, found by name in ``channels`` (the array's channel order).

    images: (..., C) uint8, channel-last ((H, W, C) or (N, H, W, C)); ValueError on an unknown name.
    """
    out = np.array(images, copy=True)
    for name in names:
        out[..., channel_index(channels, name)] = 0
    return out
