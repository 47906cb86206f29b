"""Flips that move boxes exactly.

Boxes are float xyxy pixels in continuous coordinates: a pixel column ``c``
covers ``[c, c+1)``, so mirroring an image of width ``W`` maps ``x`` to
``W - x`` and a box ``[x1, x2]`` to ``[W - x2, W - x1]`` (no ``-1``). NaN rows
(negatives) stay NaN.
"""

from __future__ import annotations

import cv2
import numpy as np


def flip_boxes(boxes: np.ndarray, size: int, axis: int) -> np.ndarray:
    """Mirror boxes ``(N, 4)`` xyxy about the image centre.

    ``axis`` 1 mirrors x (width ``size``), axis 0 mirrors y (height ``size``).
    Returns a new ``(N, 4)`` float64 array.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    out = b.copy()
    if axis == 1:
        out[:, 0] = size - b[:, 2]
        out[:, 2] = size - b[:, 0]
    elif axis == 0:
        out[:, 1] = size - b[:, 3]
        out[:, 3] = size - b[:, 1]
    else:
        raise ValueError(f"axis must be 0 or 1, got {axis}")
    return out


def hflip(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator | None = None
          ) -> tuple[np.ndarray, np.ndarray, str]:
    """Mirror left-right. image ``(H, W, C)`` uint8, boxes ``(N, 4)``; ``rng`` unused."""
    return cv2.flip(image, 1).reshape(image.shape), flip_boxes(boxes, image.shape[1], 1), "hflip"


def vflip(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator | None = None
          ) -> tuple[np.ndarray, np.ndarray, str]:
    """Mirror top-bottom. image ``(H, W, C)`` uint8, boxes ``(N, 4)``; ``rng`` unused."""
    return cv2.flip(image, 0).reshape(image.shape), flip_boxes(boxes, image.shape[0], 0), "vflip"
