"""sensor_msgs/CameraInfo -> the capture's camera model (intrinsics + OpenCV distortion).

ROS 1 spells the matrices ``K D R P``, ROS 2 ``k d r p``; both are read. The image topic's
CameraInfo is looked up beside it: for ``/ns/image_raw`` (or ``/ns/image_raw/compressed``)
the first CameraInfo topic found walking up from ``/ns`` as ``<ns>/camera_info``.

Distortion models: ``plumb_bob`` (k1 k2 p1 p2 k3) and ``rational_polynomial`` (k1 k2 p1 p2
k3 k4 k5 k6) are OpenCV's own order and are copied; an empty D means none. Other models
(``equidistant`` fisheye, ...) are refused with a message. ``K`` describes the raw image; the
capture stores raw images, so K and D are used and R, P (rectification) are not needed.
Binning and a region of interest, when set, are applied to K as image_geometry does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError

CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
DISTORTION_MODELS = ("plumb_bob", "rational_polynomial")


def info_topic_for(image_topic: str, info_topics: list[str]) -> str | None:
    """The CameraInfo topic beside an image topic (walking up its namespace), or None."""
    parts = [p for p in image_topic.split("/") if p]
    if parts and parts[-1] in ("compressed", "compressedDepth", "theora"):
        parts = parts[:-1]
    for depth in range(len(parts) - 1, -1, -1):
        candidate = "/" + "/".join(parts[:depth] + ["camera_info"])
        if candidate in info_topics:
            return candidate
    return None


def _field(msg: Any, name: str) -> np.ndarray:
    for key in (name, name.lower()):
        if hasattr(msg, key):
            return np.asarray(getattr(msg, key), dtype=np.float64).reshape(-1)
    raise AttributeError(name)


def camera_from_info(msg: Any, topic: str, bag: Path) -> tuple[int, int, np.ndarray, np.ndarray]:
    """(width, height, K (3, 3), dist (n,)) from a CameraInfo message; DataError naming bag and topic."""
    try:
        K = _field(msg, "K")
        D = _field(msg, "D")
    except AttributeError as exc:
        raise DataError(f"{topic}: not a CameraInfo message (no K/k or D/d)", bag) from exc
    model = str(msg.distortion_model)
    if K.size != 9 or not np.all(np.isfinite(K)) or K[0] <= 0 or K[4] <= 0:
        raise DataError(f"{topic}: K is not a camera matrix ({K.tolist()}); is the camera calibrated?", bag)
    K = K.reshape(3, 3).copy()
    if D.size and model not in (*DISTORTION_MODELS, ""):
        raise DataError(f"{topic}: distortion model {model!r} is not supported (plumb_bob or rational_polynomial); "
                        "give --calibration", bag)
    if D.size == 0:
        D = np.zeros(5)
    elif D.size not in (4, 5, 8, 12, 14):
        raise DataError(f"{topic}: {model or 'distortion'} with {D.size} coefficients is not OpenCV's", bag)
    width, height = int(msg.width), int(msg.height)
    bx, by = max(int(msg.binning_x), 1), max(int(msg.binning_y), 1)
    roi = msg.roi
    if int(roi.width) and int(roi.height) and (int(roi.width), int(roi.height)) != (width, height):
        K[0, 2] -= int(roi.x_offset)
        K[1, 2] -= int(roi.y_offset)
        width, height = int(roi.width), int(roi.height)
    if bx > 1 or by > 1:
        K[0] /= bx
        K[1] /= by
        width, height = width // bx, height // by
    if width <= 0 or height <= 0:
        raise DataError(f"{topic}: image size {width}x{height} is not positive", bag)
    return width, height, K, D
