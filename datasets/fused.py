"""The fused dataset folder (docs/formats.md#dataset): dataset.yaml, images/, labels.csv.

    dataset/
      dataset.yaml   name, image_size [W, H], channels [visual, thermal, lidar], (source, seed, counts)
      images/<name>.png   3-channel 8-bit; array channel i is modality i
      labels.csv     image,xmin,ymin,xmax,ymax,objectness[,split][,source,ops]

Boxes are float xyxy pixels with continuous coordinates (no +1). A negative
sample has objectness 0 and empty box cells. ``image`` is relative to the
dataset folder and may not escape it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np
import pandas as pd
import yaml
from artuga.core.errors import DataError
from artuga.core.io import atomic_path, write_text_atomic

DATASET_YAML = "dataset.yaml"
LABELS = "labels.csv"
CHANNELS = ["visual", "thermal", "lidar"]
BOX_COLUMNS = ["xmin", "ymin", "xmax", "ymax"]
LABEL_COLUMNS = ["image", *BOX_COLUMNS, "objectness"]
OPTIONAL_COLUMNS = ["split", "source", "ops"]
SPLITS = ("train", "val", "test")


@dataclass
class DatasetInfo:
    """Contents of dataset.yaml."""

    name: str
    image_size: tuple[int, int]  # (W, H)
    channels: list[str] = field(default_factory=lambda: list(CHANNELS))
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "image_size": [int(self.image_size[0]), int(self.image_size[1])],
                "channels": list(self.channels), **self.extra}


def read_dataset_info(root: str | Path) -> DatasetInfo:
    """Read ``root/dataset.yaml``; raise DataError naming the file on problems."""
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
    write_text_atomic(Path(root) / DATASET_YAML, yaml.safe_dump(info.to_dict(), sort_keys=False))


def resolve_image(root: str | Path, rel: str, labels_path: Path | None = None, row: int | None = None) -> Path:
    """Return ``root/rel``; reject absolute paths and paths that leave ``root``."""
    where = f"row {row}: " if row is not None else ""
    p = PurePosixPath(str(rel).replace("\\", "/"))
    if p.is_absolute() or Path(str(rel)).is_absolute() or ".." in p.parts or str(rel).strip() == "":
        raise DataError(f"{where}image path {rel!r} leaves the dataset folder", labels_path)
    return Path(root) / Path(*p.parts)


def read_labels(path: str | Path, root: str | Path | None = None) -> pd.DataFrame:
    """Read and validate labels.csv.

    Returns a DataFrame with LABEL_COLUMNS (boxes float, NaN for negatives,
    objectness int) plus ``split`` (filled with 'train' when absent) and any of
    ``source``/``ops``. Errors name the file and the CSV line (header = line 1).
    """
    path = Path(path)
    try:
        df = pd.read_csv(path, dtype={"image": str, "split": str, "source": str, "ops": str},
                         keep_default_na=True)
    except FileNotFoundError as exc:
        raise DataError("file not found", path) from exc
    except pd.errors.EmptyDataError as exc:
        raise DataError("file is empty", path) from exc
    except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot parse CSV ({str(exc).splitlines()[0]})", path) from exc
    missing = [c for c in LABEL_COLUMNS if c not in df.columns]
    if missing:
        raise DataError(f"missing columns {missing} (need {','.join(LABEL_COLUMNS)})", path)
    for col in [*BOX_COLUMNS, "objectness"]:
        values = pd.to_numeric(df[col], errors="coerce")
        bad = values.isna() & df[col].notna()
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise DataError(f"row {i + 2}: {col} is not a number ({df[col].iloc[i]!r})", path)
        df[col] = values.astype(float)
    obj = df["objectness"].to_numpy()
    bad_obj = ~np.isin(obj, (0.0, 1.0))
    if bad_obj.any():
        i = int(np.flatnonzero(bad_obj)[0])
        raise DataError(f"row {i + 2}: objectness must be 0 or 1", path)
    boxes = df[BOX_COLUMNS].to_numpy(dtype=float)
    pos = obj == 1.0
    bad_pos = pos & (~np.isfinite(boxes).all(axis=1) | (boxes[:, 2] < boxes[:, 0]) | (boxes[:, 3] < boxes[:, 1]))
    if bad_pos.any():
        i = int(np.flatnonzero(bad_pos)[0])
        raise DataError(f"row {i + 2}: a positive needs a finite box with xmin <= xmax and ymin <= ymax", path)
    bad_neg = ~pos & np.isfinite(boxes).any(axis=1)
    if bad_neg.any():
        i = int(np.flatnonzero(bad_neg)[0])
        raise DataError(f"row {i + 2}: a negative (objectness 0) must have empty box cells", path)
    df["objectness"] = obj.astype(int)
    if df["image"].isna().any():
        i = int(np.flatnonzero(df["image"].isna().to_numpy())[0])
        raise DataError(f"row {i + 2}: image is empty", path)
    dup = df["image"].duplicated()
    if dup.any():
        i = int(np.flatnonzero(dup.to_numpy())[0])
        raise DataError(f"row {i + 2}: image {df['image'].iloc[i]!r} is listed twice", path)
    base = Path(root) if root is not None else path.parent
    for i, rel in enumerate(df["image"]):
        resolve_image(base, rel, path, i + 2)
    if "split" in df.columns:
        df["split"] = df["split"].fillna("train")
        bad_split = ~df["split"].isin(SPLITS)
        if bad_split.any():
            i = int(np.flatnonzero(bad_split.to_numpy())[0])
            raise DataError(f"row {i + 2}: split must be train, val or test, got {df['split'].iloc[i]!r}", path)
    else:
        df["split"] = "train"
    return df


def write_labels(path: str | Path, df: pd.DataFrame) -> None:
    """Write labels.csv atomically; negatives get empty box cells, unlabelled images (objectness NaN)
    an empty objectness cell too (docs/formats.md#labels)."""
    cols = LABEL_COLUMNS + [c for c in OPTIONAL_COLUMNS if c in df.columns]
    out = df[cols].copy()
    out["objectness"] = out["objectness"].astype("Int64")
    with atomic_path(path) as tmp:
        out.to_csv(tmp, index=False, float_format="%.4f")


def boxes_xyxy(df: pd.DataFrame) -> np.ndarray:
    """(N, 4) float xyxy boxes of a labels frame; NaN rows for negatives."""
    return df[BOX_COLUMNS].to_numpy(dtype=float)
