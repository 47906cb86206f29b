"""How a visual image is fitted onto the square fused raster: letterbox, crop or stretch.

``letterbox`` (default: scale to fit, centre, pad with 0; the whole field of view stays),
``crop`` (scale to fill, centre crop; boxes clipped, a box cut away entirely makes the
label negative) or ``stretch`` (aspect ratio not kept). Boxes go through the same map:
x' = x * sx + ox, y' = y * sy + oy (continuous coordinates, docs/formats.md#conventions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from artuga.fusion.options import FIT_MODES


@dataclass(frozen=True)
class Fit:
    """Map from visual pixels (continuous coordinates) to the output raster: X = x * sx + ox.

    new_w, new_h: the resized visual image; ox, oy: where its top-left corner lands (may be < 0: crop).
    """

    size: int
    sx: float
    sy: float
    ox: int
    oy: int
    new_w: int
    new_h: int

    @property
    def content(self) -> tuple[int, int, int, int]:
        """Output pixels covered by the image: x0, y0, x1, y1 (clipped to the raster)."""
        return (max(0, self.ox), max(0, self.oy), min(self.size, self.ox + self.new_w),
                min(self.size, self.oy + self.new_h))

    def boxes(self, xyxy: np.ndarray) -> np.ndarray:
        """(N, 4) visual-pixel boxes -> output boxes, clipped to the content. -> (N, 4)"""
        b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4).copy()
        b[:, [0, 2]] = b[:, [0, 2]] * self.sx + self.ox
        b[:, [1, 3]] = b[:, [1, 3]] * self.sy + self.oy
        x0, y0, x1, y1 = self.content
        b[:, [0, 2]] = np.clip(b[:, [0, 2]], x0, x1)
        b[:, [1, 3]] = np.clip(b[:, [1, 3]], y0, y1)
        return b

    def camera(self, K: np.ndarray) -> np.ndarray:
        """Intrinsics of the output raster (pixel centres at integers, as K). -> (3, 3)"""
        K2 = np.array(K, dtype=np.float64)
        K2[0, 0] *= self.sx
        K2[0, 1] *= self.sx
        K2[0, 2] = self.sx * (K[0, 2] + 0.5) + self.ox - 0.5
        K2[1, 1] *= self.sy
        K2[1, 2] = self.sy * (K[1, 2] + 0.5) + self.oy - 0.5
        return K2

    def apply(self, channel: np.ndarray) -> np.ndarray:
        """Resize (INTER_AREA) and place one (H, W) channel on the size x size raster (0 outside)."""
        import cv2

        small = cv2.resize(channel, (self.new_w, self.new_h), interpolation=cv2.INTER_AREA)
        out = np.zeros((self.size, self.size), dtype=small.dtype)
        x0, y0, x1, y1 = self.content
        out[y0:y1, x0:x1] = small[y0 - self.oy: y1 - self.oy, x0 - self.ox: x1 - self.ox]
        return out


def make_fit(width: int, height: int, size: int, mode: str) -> Fit:
    if mode == "stretch":
        return Fit(size, size / width, size / height, 0, 0, size, size)
    if mode not in FIT_MODES:
        raise ValueError(f"fit must be letterbox, crop or stretch, got {mode!r}")
    s = min(size / width, size / height) if mode == "letterbox" else max(size / width, size / height)
    nw, nh = max(1, round(width * s)), max(1, round(height * s))
    return Fit(size, nw / width, nh / height, (size - nw) // 2, (size - nh) // 2, nw, nh)
