"""Brightness change of the visual channel only.

Multiplicative model: ``v' = clip(round(v * (1 + percent / 100)), 0, 255)`` on
the visual channel. A change of scene illumination (or of camera exposure and
gain) scales the light each surface sends back, so it multiplies pixel values:
black stays black, and darkening by 90 % keeps the scene's structure at a tenth
of its contrast, as a dusk image does, instead of clipping everything below 230
to black as an additive shift of -0.9 * 255 would. Light does not change
temperature or range, so the thermal and LiDAR channels are left bit-identical.
Applied with one per-channel ``cv2.LUT`` (a 256-entry table), so its cost does
not depend on the factor.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from artuga.augment.channels import CHANNELS, channel_index


def brightness_lut(percent: float) -> np.ndarray:
    """256-entry uint8 table of ``v * (1 + percent/100)``, rounded and clipped."""
    factor = max(0.0, 1.0 + percent / 100.0)
    return np.clip(np.rint(np.arange(256, dtype=np.float64) * factor), 0, 255).astype(np.uint8)


def brightness(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator | None = None,
               percent: float = 0.0, channels: Sequence[str] = CHANNELS
               ) -> tuple[np.ndarray, np.ndarray, str]:
    """Scale the visual channel by ``1 + percent/100`` (signed: negative darkens).

    image ``(H, W, 3)`` uint8 -> new ``(H, W, 3)`` uint8 with only the visual
    channel changed; boxes ``(N, 4)`` unchanged; ``rng`` unused.
    """
    v = channel_index(channels, "visual")
    planes = list(cv2.split(image))
    planes[v] = cv2.LUT(planes[v], brightness_lut(percent))
    out = cv2.merge(planes)
    return out, np.array(boxes, dtype=np.float64).reshape(-1, 4), f"brightness({percent:+.1f}%)"
