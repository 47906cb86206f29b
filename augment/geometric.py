"""Flips and zoom that move boxes exactly.

Boxes are float xyxy pixels in continuous coordinates: a pixel column ``c``
covers ``[c, c+1)``, so mirroring an image of width ``W`` maps ``x`` to
``W - x`` and a box ``[x1, x2]`` to ``[W - x2, W - x1]`` (no ``-1``). NaN rows
(negatives) stay NaN.
"""

from __future__ import annotations

import cv2
import numpy as np
from artuga.geometry.marker import POSITIVE_MIN_FRACTION
from artuga.metrics.boxes import box_area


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


def zoom_boxes(boxes: np.ndarray, x0: float, y0: float, scale: float, size: tuple[int, int]) -> np.ndarray:
    """Boxes ``(N, 4)`` xyxy after cropping the window at ``(x0, y0)`` of ``scale`` times the image
    ``size`` (W, H) and resizing it back to ``size``.

    A box is clipped to the new image; one that keeps less than POSITIVE_MIN_FRACTION of its area
    and covers less than that share of the image becomes a negative (NaN row): the labelling rule
    of a capture (artuga.geometry.marker), with the box's area standing in for the pad's.
    """
    w, h = size
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    out = (b - [x0, y0, x0, y0]) / scale
    clipped = np.clip(out, 0.0, [w, h, w, h])
    full, kept = box_area(out), box_area(clipped)
    seen = (kept >= POSITIVE_MIN_FRACTION * full) | (kept >= POSITIVE_MIN_FRACTION * w * h)
    clipped[~(seen & (kept > 0))] = np.nan
    return clipped


def zoom(image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator, factor: float = 1.0
         ) -> tuple[np.ndarray, np.ndarray, str]:
    """Magnify by ``factor`` >= 1, as if the rig flew lower: a window of 1/factor of each side,
    resized back to the image size (bilinear). The window's position is uniform among those that
    hold the first box's centre (anywhere in the image for a negative).

    image ``(H, W, C)`` uint8, boxes ``(N, 4)``; boxes follow :func:`zoom_boxes`.
    """
    if not factor >= 1.0:
        raise ValueError(f"zoom factor must be >= 1, got {factor}")
    h, w = image.shape[:2]
    scale = 1.0 / factor
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    cx, cy = ((b[0, 0] + b[0, 2]) / 2, (b[0, 1] + b[0, 3]) / 2) if len(b) and np.isfinite(b[0]).all() else (None, None)
    x0 = _window_start(rng, w, w * scale, cx)
    y0 = _window_start(rng, h, h * scale, cy)
    m = np.array([[factor, 0.0, -x0 * factor], [0.0, factor, -y0 * factor]])
    # pixel centres: output pixel u samples input x0 + (u + 0.5) * scale - 0.5
    m[:, 2] += 0.5 * (factor - 1.0)
    out = cv2.warpAffine(image, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(image.shape), zoom_boxes(boxes, x0, y0, scale, (w, h)), f"zoom x{factor:.2f}"


def _window_start(rng: np.random.Generator, side: float, window: float, centre: float | None) -> float:
    """Uniform start of a ``window`` in ``[0, side]`` that holds ``centre`` (anywhere when None)."""
    lo, hi = 0.0, side - window
    if centre is not None:
        lo, hi = max(lo, centre - window), min(hi, centre)
    return float(rng.uniform(lo, hi)) if hi > lo else lo
