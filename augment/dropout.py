"""Modality dropout: zero whole channels, as a failed sensor delivers nothing.

Zero is what `artuga eval --disable` feeds the detector for a disabled
modality, so a model trained with dropout sees the same input at test time: both
call the one rule, :func:`artuga.datasets.fused.zero_modalities`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from artuga.augment.channels import CHANNELS
from artuga.datasets.fused import zero_modalities


def drop_modalities(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator | None = None,
                    drop: Sequence[str] = (), channels: Sequence[str] = CHANNELS
                    ) -> tuple[np.ndarray, np.ndarray, str]:
    """Zero the channels named in ``drop``. image ``(H, W, C)`` uint8; boxes unchanged."""
    out = zero_modalities(image, channels, drop)
    return out, np.array(boxes, dtype=np.float64).reshape(-1, 4), f"drop({'+'.join(drop)})"


def random_drop(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator, candidates: Sequence[str],
                p: float, channels: Sequence[str] = CHANNELS) -> tuple[np.ndarray, np.ndarray, str | None]:
    """Drop each modality in ``candidates`` independently with probability ``p``.

    At least one channel of the image always survives: if the draw would zero
    every channel, one of the drawn ones (uniformly) is kept. Returns the op
    string, or None when nothing was dropped.
    """
    chosen = [name for name in candidates if rng.random() < p]
    if len(chosen) == len(channels) and chosen:
        chosen.pop(int(rng.integers(len(chosen))))
    if not chosen:
        return image, np.array(boxes, dtype=np.float64).reshape(-1, 4), None
    return drop_modalities(image, boxes, rng, chosen, channels)
