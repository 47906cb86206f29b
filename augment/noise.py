"""Salt-and-pepper noise with an independent mask per channel.

Each sensor has its own dead and saturated pixels, so the visual, thermal and
LiDAR channels each get their own random set of hit pixels (a pixel dead in the
thermal camera is not dead in the visual one). Every value of a channel is hit
independently with probability ``amount``; a hit becomes 0 (pepper) or 255
(salt) with equal odds.
"""

from __future__ import annotations

import numpy as np


def salt_pepper(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator, amount: float = 0.002
                ) -> tuple[np.ndarray, np.ndarray, str]:
    """Set a fraction ``amount`` of each channel's pixels to 0 or 255.

    image ``(H, W, C)`` uint8 -> new ``(H, W, C)`` uint8; boxes ``(N, 4)`` are
    returned unchanged (a copy). The number of hits per channel is
    Binomial(H*W, amount) and their positions are drawn without replacement,
    so the expected fraction is exactly ``amount`` (also for large amounts).
    """
    if not 0.0 <= amount <= 1.0:
        raise ValueError(f"amount must be in [0, 1], got {amount}")
    out = image.copy()
    h, w = image.shape[:2]
    c = 1 if image.ndim == 2 else image.shape[2]
    n = h * w
    flat = out.reshape(-1)
    if amount > 0.0:
        for ch in range(c):
            k = int(rng.binomial(n, amount))
            if k == 0:
                continue
            idx = rng.choice(n, size=k, replace=False) if k < n else np.arange(n)
            flat[idx * c + ch] = rng.integers(0, 2, size=k, dtype=np.uint8) * np.uint8(255)
    return out, np.array(boxes, dtype=np.float64).reshape(-1, 4), f"salt_pepper({amount:g})"
