"""Stratified train/val/test assignment for labels.csv (`artuga split`).

Images are grouped (an augmented copy stays with the image it came from, through
the ``source`` column), groups are stratified by objectness and shuffled by the
seed, and the totals follow the ratios with largest-remainder rounding, so
80/10/10 of 914 images gives exactly 731/92/91 (train/val/test: the one image left over by
the rounding goes to val, the first of the tied remainders), split the same way every time.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from artuga.core.errors import UsageError
from artuga.datasets.labels import SPLITS


def parse_ratios(text: str) -> tuple[float, float, float]:
    """'80/10/10' -> (0.8, 0.1, 0.1); raises UsageError naming --ratios."""
    try:
        parts = [float(p) for p in text.replace(":", "/").replace(",", "/").split("/")]
    except ValueError as exc:
        raise UsageError(f"--ratios must look like 80/10/10 (got {text!r})") from exc
    if len(parts) != 3 or any(p < 0 or not np.isfinite(p) for p in parts) or sum(parts) <= 0:
        raise UsageError(f"--ratios needs three non-negative numbers for train/val/test (got {text!r})")
    total = sum(parts)
    return (parts[0] / total, parts[1] / total, parts[2] / total)


def _cut(n: int, ratios: tuple[float, float, float]) -> list[int]:
    raw = np.array(ratios) * n
    counts = np.floor(raw).astype(int)
    for i in np.argsort(-(raw - counts), kind="stable")[: n - counts.sum()]:
        counts[i] += 1
    return counts.tolist()


def assign_splits(labels: pd.DataFrame, ratios: tuple[float, float, float], seed: int) -> pd.Series:
    """Split name per row of ``labels`` (columns image, objectness[, source])."""
    if "source" in labels.columns:
        group = labels["source"].where(labels["source"].notna() & (labels["source"] != ""), labels["image"])
    else:
        group = labels["image"]
    per_group = labels.assign(_g=group.to_numpy()).groupby("_g", sort=True)["objectness"].max()
    rng = np.random.default_rng([seed, 0x5B117])
    # Shuffle each stratum, give its members evenly spaced positions in [0, 1), merge the strata by
    # position and cut the merged order by the global counts: every split gets each stratum in
    # proportion (within one image) and the totals are exact.
    names, positions = [], []
    for value in sorted(per_group.unique()):
        members = per_group.index[per_group == value].to_numpy()
        members = members[rng.permutation(len(members))]
        names.extend(str(m) for m in members)
        positions.extend((np.arange(len(members)) + 0.5) / len(members))
    order = np.argsort(np.asarray(positions), kind="stable")
    chosen: dict[str, str] = {}
    start = 0
    for split, count in zip(SPLITS, _cut(len(order), ratios), strict=True):
        for k in order[start:start + count]:
            chosen[names[k]] = split
        start += count
    return pd.Series([chosen[str(g)] for g in group], index=labels.index, name="split")
