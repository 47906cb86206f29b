"""The one place ingest touches the capture layout and its writers (a seam, easy to repoint).

Paths and columns come from artuga.datasets.capture, calibration.yaml validation and
writing and the camera model from artuga.geometry, the PCD bytes from artuga.datasets.pcd
(the one PCD writer).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from artuga.datasets.capture import CALIBRATION, CAPTURE_INFO, FRAMES, FRAMES_COLUMNS, CaptureLayout, frame_name
from artuga.datasets.pcd import pcd_bytes
from artuga.geometry.calibration import Calibration, calibration_from_dict, load_calibration
from artuga.geometry.camera import CameraModel

__all__ = ["CALIBRATION", "CAPTURE_META", "FRAMES", "FRAME_COLUMNS", "LEFT_OUT", "Calibration", "CameraModel",
           "CaptureLayout", "calibration_from_dict", "frame_name", "load_calibration", "write_cloud", "write_png"]

# frames.csv of an ingested capture: the documented first three columns (no simulator pose)
FRAME_COLUMNS = FRAMES_COLUMNS[:3]
LEFT_OUT = "left_out.csv"  # ingest only: visual messages that did not become frames, and why
CAPTURE_META = CAPTURE_INFO


def _png_params() -> list[int]:
    import cv2

    # Stored (zlib level 0) and unfiltered: lossless and about the size of the raw pixels, like the
    # bag they come from. Deflate at level 1 costs ~20 ms a frame (720x540 BGR + 640x512 16-bit) on
    # this 2-core machine, which alone would hold ingest under 100 frames/s (docs/ingest.md#speed).
    return [cv2.IMWRITE_PNG_COMPRESSION, 0, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]


_PARAMS: list[int] = []


def write_png(path: Path, image: np.ndarray) -> None:
    """Write an 8- or 16-bit, 1- or 3-channel image losslessly (inside a folder renamed when complete)."""
    import cv2

    if not _PARAMS:
        _PARAMS.extend(_png_params())
    ok, buf = cv2.imencode(".png", image, _PARAMS)
    if not ok:  # pragma: no cover - OpenCV encodes every uint8/uint16 1/3-channel array
        raise ValueError(f"cannot encode {path.name}")
    with open(path, "wb") as fh:  # the encoded buffer as it is (no copy)
        fh.write(buf)


def write_cloud(path: Path, xyz: np.ndarray, intensity: np.ndarray | None) -> None:
    """Write the frame's cloud as binary PCD (x y z intensity, float32). xyz: (N, 3); intensity: (N,) or None."""
    path.write_bytes(pcd_bytes(xyz, intensity))
