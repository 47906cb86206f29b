"""Model-driven evaluation: run a ViTAL checkpoint over a fused dataset under test conditions.

Used by ``artuga eval --model CKPT --data DIR`` (``--disable``, ``--ablation``, ``--weather``).

- :func:`load_split` decodes the images of one split (or ``all``) once, at dataset
  resolution, in dataset.yaml channel order: ``(N, H, W, 3)`` uint8.
- A :class:`Condition` says which modalities are zeroed (sensor failure) and which
  named weather condition of ``artuga.augment`` is applied first.
  :func:`condition_images` renders a condition: weather per image with
  ``numpy.random.default_rng([seed, condition_index, row])`` (same seed, same bytes,
  whatever the batch size), then the disabled channels set to 0.
- :class:`ModelRunner` loads the checkpoint (``artuga.model.checkpoint``) and returns
  docs/formats.md#predictions predictions (one row per image). Images are resized to the model input
  exactly as ``artuga.model.data.FusedDataset`` does (so the predictions equal
  ``artuga predict``'s) and decoded with ``artuga.model.train.predictions_frame``.

torch, cv2 and pandas are imported inside the functions, so importing ``artuga.metrics``
stays numpy-only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from artuga.core.errors import DataError, UsageError
from artuga.metrics.paper import ABLATION, MODALITIES

if TYPE_CHECKING:
    import pandas as pd

#: Display names of the modalities (paper spelling).
MODALITY_LABELS = {"visual": "Visual", "thermal": "Thermal", "lidar": "LiDAR"}
SPLIT_CHOICES = ("train", "val", "test", "all")


@dataclass(frozen=True)
class Condition:
    """One evaluation row: its label, the zeroed modalities, an optional weather condition key."""

    label: str
    disabled: tuple[str, ...] = ()
    weather: str | None = None  # a key of artuga.augment.CONDITIONS, e.g. "fog50-90"

    @property
    def slug(self) -> str:
        """File-name-safe form of the label ('Fog [50%,90%]' -> 'fog_50_90')."""
        out = "".join(c.lower() if c.isalnum() else "_" for c in self.label)
        return "_".join(p for p in out.split("_") if p) or "all"


@dataclass
class EvalImages:
    """The images and labels of one split.

    labels: the split's labels.csv rows (read_labels frame, index 0..N-1);
    images: (N, H, W, 3) uint8 in dataset.yaml channel order; channels: that order;
    size: (W, H); lidar_encoding: for the fog model.
    """

    root: Path
    split: str
    labels: pd.DataFrame
    images: np.ndarray
    channels: list[str]
    size: tuple[int, int]
    lidar_encoding: str = "intensity"
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return [str(s) for s in self.labels["image"]]


def parse_disable(text: str | None) -> tuple[str, ...]:
    """'lidar,thermal' -> ('thermal', 'lidar') (paper order, duplicates dropped); UsageError on unknown names."""
    if text is None:
        return ()
    names = [t.strip().lower() for t in text.split(",") if t.strip()]
    if not names:
        raise UsageError(f"--disable needs modality names ({', '.join(MODALITIES)}), got {text!r}")
    bad = [n for n in names if n not in MODALITIES]
    if bad:
        raise UsageError(f"--disable: unknown modality {bad[0]!r} (choose from {', '.join(MODALITIES)}, "
                         "comma-separated)")
    return tuple(m for m in MODALITIES if m in names)


def modality_label(disabled: Sequence[str]) -> str:
    """Label of the active modalities in the paper's Table II spelling ('All', 'LiDAR+Thermal', ...)."""
    active = tuple(m for m in MODALITIES if m not in disabled)
    if not active:
        return "None"
    for row in ABLATION:
        if set(row.active) == set(active):
            return row.condition
    return "+".join(MODALITY_LABELS[m] for m in active)  # pragma: no cover - ABLATION covers every subset


def ablation_conditions(weather: str | None = None) -> list[Condition]:
    """The seven rows of Table II (paper order)."""
    return [Condition(a.condition, a.disabled, weather) for a in ABLATION]


def weather_conditions(disabled: Sequence[str] = ()) -> list[Condition]:
    """Table III: the nine restrictions of ``artuga.augment.WEATHER_CONDITIONS`` then 'No restrictions'."""
    from artuga.augment import WEATHER_CONDITIONS, condition_label

    keys = [*WEATHER_CONDITIONS, "none"]
    return [Condition(condition_label(k), tuple(disabled), None if k == "none" else k) for k in keys]


def _split_counts(labels: pd.DataFrame) -> str:
    counts = labels["split"].value_counts()
    return ", ".join(f"{s} {int(counts.get(s, 0))}" for s in ("train", "val", "test"))


def default_split(data: str | Path) -> str:
    """'test' when labels.csv has test rows, else 'all'."""
    from artuga.datasets.fused import LABELS, read_labels

    if not Path(data).is_dir():
        raise DataError("dataset folder not found", data)
    labels = read_labels(Path(data) / LABELS, data)
    return "test" if (labels["split"] == "test").any() else "all"


def load_split(data: str | Path, split: str = "test") -> EvalImages:
    """Read dataset.yaml, labels.csv and the images of ``split`` ('all': every row).

    DataError (naming labels.csv) when the split has no images; image problems
    (missing, not 3x8-bit, wrong size) name the image file.
    """
    from artuga.augment.dataset import lidar_encoding_of
    from artuga.datasets.fused import LABELS, read_dataset_info, read_labels, resolve_image
    from artuga.model.data import load_image, select_split

    root = Path(data)
    if not root.is_dir():
        raise DataError("dataset folder not found", root)
    if split not in SPLIT_CHOICES:
        raise UsageError(f"--split must be one of {', '.join(SPLIT_CHOICES)} (got {split!r})")
    info = read_dataset_info(root)
    labels_path = root / LABELS
    all_labels = read_labels(labels_path, root)
    labels = select_split(all_labels, None if split == "all" else split)
    if len(labels) == 0:
        if len(all_labels) == 0:
            raise DataError("has no rows (nothing to evaluate)", labels_path)
        raise DataError(f"no image has split {split!r} (rows per split: {_split_counts(all_labels)}); "
                        "use --split all for every image", labels_path)
    w, h = info.image_size
    images = np.empty((len(labels), h, w, 3), dtype=np.uint8)
    for i, rel in enumerate(labels["image"]):
        images[i] = load_image(resolve_image(root, rel, labels_path, i + 2), (w, h))
    return EvalImages(root, split, labels, images, list(info.channels), (w, h), lidar_encoding_of(info),
                      dict(info.extra))


def channel_indices(channels: Sequence[str], disabled: Sequence[str], where: Path | None = None) -> list[int]:
    """Array channel index of each disabled modality in ``channels`` (dataset.yaml order)."""
    out = []
    for name in disabled:
        if name not in channels:
            raise DataError(f"channels {list(channels)} have no {name!r} channel to disable", where)
        out.append(list(channels).index(name))
    return out


def condition_images(ev: EvalImages, cond: Condition, seed: int, index: int,
                     rows: Sequence[int] | None = None) -> np.ndarray:
    """The images of ``ev`` (or of ``rows`` only) under ``cond``: (N', H, W, 3) uint8, a new array.

    Weather first (rng ``default_rng([seed, index, row])`` per image), then the
    disabled channels zeroed.
    """
    sel = np.arange(len(ev.images)) if rows is None else np.asarray(rows, dtype=np.int64)
    out = ev.images[sel].copy()
    if cond.weather is not None:
        from artuga.augment import apply_condition

        for j, row in enumerate(sel.tolist()):
            rng = np.random.default_rng([int(seed), int(index), int(row)])
            out[j], _, _ = apply_condition(out[j], cond.weather, rng, channels=ev.channels,
                                           lidar_encoding=ev.lidar_encoding)
    for c in channel_indices(ev.channels, cond.disabled, ev.root / "dataset.yaml"):
        out[..., c] = 0
    return out


class ModelRunner:
    """A ViTAL checkpoint ready for batched inference on dataset-resolution images."""

    def __init__(self, checkpoint: str | Path, device: str = "auto", batch: int = 64) -> None:
        from artuga.model.checkpoint import model_from_checkpoint
        from artuga.model.train import pick_device

        self.path = Path(checkpoint)
        self.device = pick_device(device)
        net, ckpt = model_from_checkpoint(self.path, map_location="cpu")
        self.net = net.to(self.device).eval()
        self.input_size = int(net.config.input_size)
        channels = ckpt.get("channels")
        self.channels: list[str] | None = [str(c) for c in channels] if channels else None
        self.preset = str(ckpt.get("config", {}).get("preset", ""))
        self.epoch = ckpt.get("epoch")
        self.batch = max(1, int(batch))

    def model_input(self, images: np.ndarray, channels: Sequence[str]) -> np.ndarray:
        """(N, H, W, 3) uint8 in ``channels`` order -> (N, 3, S, S) uint8 in the model's channel order."""
        import cv2
        from artuga.model.data import channel_permutation

        perm = channel_permutation(list(channels), self.channels, self.path)
        s = self.input_size
        n, h, w = images.shape[:3]
        out = np.empty((n, 3, s, s), dtype=np.uint8)
        for i in range(n):
            img = images[i]
            if (w, h) != (s, s):  # exactly FusedDataset's resize
                img = cv2.resize(img, (s, s), interpolation=cv2.INTER_AREA if w > s else cv2.INTER_LINEAR)
            out[i] = img.transpose(2, 0, 1)[perm]
        return out

    def predict(self, images: np.ndarray, channels: Sequence[str], names: Sequence[str],
                size: tuple[int, int]) -> pd.DataFrame:
        """Predictions (docs/formats.md#predictions), one row per image, pixels of ``size``."""
        import torch
        from artuga.model.train import predictions_frame

        objs, boxes = [], []
        with torch.inference_mode():
            for start in range(0, len(images), self.batch):
                x = self.model_input(images[start:start + self.batch], channels)
                t = torch.from_numpy(x).to(self.device).float().div_(255.0)
                o, b = self.net(t)
                objs.append(o.float().cpu())
                boxes.append(b.float().cpu())
        obj = torch.cat(objs) if objs else torch.zeros(0)
        box = torch.cat(boxes) if boxes else torch.zeros(0, 4)
        return predictions_frame(list(names), obj, box, float(size[0]), float(size[1]))


def run_condition(runner: ModelRunner, ev: EvalImages, cond: Condition, seed: int, index: int,
                  chunk: int = 1024) -> pd.DataFrame:
    """Predictions of ``runner`` on ``ev`` under ``cond`` (see :func:`condition_images`).

    The condition's images are rendered about ``chunk`` rows (whole batches) at a time, so
    memory stays at one chunk beyond the split's images; the result does not depend on ``chunk``.
    """
    import pandas as pd

    names = ev.names
    chunk = max(runner.batch, chunk // runner.batch * runner.batch)  # whole batches: same floats as unchunked
    parts = []
    for start in range(0, len(names), chunk):
        rows = list(range(start, min(start + chunk, len(names))))
        images = condition_images(ev, cond, seed, index, rows=rows)
        parts.append(runner.predict(images, ev.channels, names[rows[0]:rows[-1] + 1], ev.size))
    return pd.concat(parts, ignore_index=True) if len(parts) != 1 else parts[0]


def sample_rows(labels: pd.DataFrame, k: int) -> list[int]:
    """Up to ``k`` row indices for the sample figure: positives spread evenly over the split
    (negatives fill in when there are fewer than ``k`` positives)."""
    pos = np.flatnonzero(labels["objectness"].to_numpy() == 1)
    neg = np.flatnonzero(labels["objectness"].to_numpy() != 1)
    if k <= 0:
        return []
    take = pos[np.unique(np.linspace(0, len(pos) - 1, min(k, len(pos))).round().astype(int))] if len(pos) else pos
    rest = k - len(take)
    extra = neg[np.unique(np.linspace(0, len(neg) - 1, min(rest, len(neg))).round().astype(int))] \
        if rest > 0 and len(neg) else neg[:0]
    return sorted(int(i) for i in np.r_[take, extra])
