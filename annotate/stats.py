"""`artuga stats`: the numbers of a dataset or a capture (the page draws them, --json prints them).

Dataset (docs/formats.md#dataset): counts per split (images, positives, negatives, unlabelled,
augmented copies), the boxes' size, aspect and position, the altitude of the frames the images
came from (dataset.yaml ``source`` -> the capture's frames.csv, matched by frame name; an
augmented copy takes its original's), which modalities are switched on (a channel that is all
zeros is off) and each channel's pixel statistics.

Capture (docs/formats.md#capture): counts from ground_truth.csv (a frame without a row, or with
empty objectness, is unlabelled) and annotations.csv's statuses, boxes in visual pixels, altitude from frames.csv,
which sensor files each frame has, and per-sensor statistics (visual grey level, temperature,
LiDAR returns and intensity) over up to 200 evenly spaced frames (artuga.annotate.capture_stats).

Distributions: artuga.annotate.distributions.
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np
from artuga.annotate.distributions import box_stats, counts_of, summary
from artuga.core.errors import DataError, UsageError

STATS_JSON_KEYS = ("kind", "path", "counts", "boxes", "altitude_m", "modalities", "channels")


def _channel_stats(sums: np.ndarray, sq: np.ndarray, zeros: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   hist: np.ndarray, pixels: int, names: list[str]) -> dict[str, Any]:
    out = {}
    for i, name in enumerate(names):
        mean = sums[i] / pixels
        out[name] = {"mean": round(float(mean), 3), "std": round(float(np.sqrt(max(sq[i] / pixels - mean ** 2, 0))), 3),
                     "zero_fraction": round(float(zeros[i] / pixels), 4), "min": int(lo[i]), "max": int(hi[i]),
                     "hist": {"edges": list(range(0, 257, 256 // 32)), "counts": [int(c) for c in hist[i]]}}
    return out


def image_stats(paths: list[Path], names: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(modality activation shares, per-channel pixel statistics) of 3-channel 8-bit images."""
    import cv2

    k = len(names)
    sums, sq, zeros = np.zeros(k), np.zeros(k), np.zeros(k)
    lo, hi = np.full(k, 255), np.zeros(k)
    hist = np.zeros((k, 32), np.int64)
    active = np.zeros((len(paths), k), bool)
    pixels = 0
    for j, path in enumerate(paths):
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None or img.ndim != 3 or img.shape[2] != k:
            raise DataError(f"not a {k}-channel image", path)
        flat = img.reshape(-1, k)
        f = flat.astype(np.float64)
        sums += f.sum(0)
        sq += (f * f).sum(0)
        zeros += (flat == 0).sum(0)
        lo, hi = np.minimum(lo, flat.min(0)), np.maximum(hi, flat.max(0))
        for i in range(k):
            hist[i] += np.bincount(flat[:, i] >> 3, minlength=32)
        active[j] = flat.max(0) > 0
        pixels += flat.shape[0]
    combos: dict[str, float] = {}
    for row in active:
        key = "+".join(n for n, a in zip(names, row, strict=True) if a) or "none"
        combos[key] = combos.get(key, 0) + 1
    n = max(len(paths), 1)
    modalities = {"images": len(paths), "active": {nm: round(float(active[:, i].mean()), 4) if len(paths) else None
                                                   for i, nm in enumerate(names)},
                  "combinations": {c: round(v / n, 4) for c, v in sorted(combos.items(), key=lambda kv: -kv[1])}}
    return modalities, _channel_stats(sums, sq, zeros, lo, hi, hist, max(pixels, 1), names)


def _capture_altitudes(source: Any) -> dict[str, float]:
    if not source:
        return {}
    frames = Path(str(source)) / "frames.csv"
    if not frames.is_file():
        return {}
    from artuga.datasets.capture import list_frames

    try:
        return list_frames(Path(str(source)))[1]
    except DataError:
        return {}


def dataset_stats(root: str | Path) -> dict[str, Any]:
    """The statistics of a fused dataset (see the module docstring)."""
    from artuga.annotate.exchange.items import read_dataset

    ds = read_dataset(root)
    obj = np.array([it.objectness for it in ds.items])
    split = np.array([it.split for it in ds.items])
    source = ds.labels["source"].fillna("").astype(str).to_numpy() if "source" in ds.labels.columns \
        else np.full(len(obj), "")
    counts: dict[str, Any] = {**counts_of(obj), "augmented": int((source != "").sum()), "by_split": {}}
    for s in ("train", "val", "test"):
        m = split == s
        if m.any():
            counts["by_split"][s] = {**counts_of(obj[m]), "augmented": int((source[m] != "").sum())}
    W, H = ds.info.image_size
    boxes = np.array([it.box for it in ds.items if it.objectness == 1 and it.box is not None]).reshape(-1, 4)
    alt_by_frame = _capture_altitudes(ds.info.extra.get("source"))
    alts = np.array([alt_by_frame.get(PurePosixPath(src or it.image).stem, np.nan)
                     for it, src in zip(ds.items, source, strict=True)], float)
    modalities, channels = image_stats([ds.root / it.image for it in ds.items], list(ds.info.channels))
    return {"kind": "dataset", "path": str(ds.root), "counts": counts, "boxes": box_stats(boxes, W, H),
            "altitude_m": summary(alts) if np.isfinite(alts).any() else None,
            "modalities": modalities, "channels": channels}


def stats(data: str | Path | None = None, capture: str | Path | None = None) -> dict[str, Any]:
    """Statistics of exactly one of a dataset or a capture."""
    if (data is None) == (capture is None):
        raise UsageError("give exactly one of --data DATASET or --capture CAP")
    if data is not None:
        return dataset_stats(data)
    from artuga.annotate.capture_stats import capture_stats

    return capture_stats(capture)  # type: ignore[arg-type]
