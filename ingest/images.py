"""sensor_msgs/Image and sensor_msgs/CompressedImage -> the capture's visual and thermal arrays.

Visual (docs/formats.md#capture: gray or BGR):
  mono8 / 8UC1 -> (H, W) uint8; bgr8 / 8UC3 as they are; rgb8, bgra8, rgba8 -> BGR;
  bayer_{rggb,bggr,gbrg,grbg}8 (and 16) demosaiced by OpenCV (cv_bridge's code mapping);
  yuv422 (UYVY) and yuv422_yuy2 (YUYV) -> BGR; mono16 / 16UC1 / bgr16 / rgb16 stay 16-bit
  (fuse scales 16-bit visual to 8). CompressedImage (jpeg, png): OpenCV's decoder (BGR).
Thermal (the capture stores temperature in centi-kelvin, docs/ingest.md#thermal-units):
  mono16 / 16UC1 (and a 16-bit png) are taken as centi-kelvin and kept bit for bit;
  mono8 / 8UC1 (and jpeg) stay 8-bit ("already normalised"); 32FC1 / 64FC1 are kelvin or
  degrees Celsius (``thermal_units``): centi-kelvin = round(100 * K), clipped to
  0..65535, NaN -> 0. Colour thermal images carry no temperature and are refused.

Rows may be padded (``step`` > width * bytes per pixel) and multi-byte pixels may be
big-endian (``is_bigendian``). A message this module cannot read raises a DataError
naming the bag and topic.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError

THERMAL_UNITS = ("kelvin", "celsius")
KELVIN_OFFSET = 273.15
# encoding -> (channels, numpy dtype)
LAYOUT = {
    "mono8": (1, "u1"), "8UC1": (1, "u1"), "bgr8": (3, "u1"), "rgb8": (3, "u1"), "8UC3": (3, "u1"),
    "bgra8": (4, "u1"), "rgba8": (4, "u1"), "8UC4": (4, "u1"),
    "mono16": (1, "u2"), "16UC1": (1, "u2"), "bgr16": (3, "u2"), "rgb16": (3, "u2"), "16UC3": (3, "u2"),
    "bgra16": (4, "u2"), "rgba16": (4, "u2"),
    "32FC1": (1, "f4"), "64FC1": (1, "f8"),
    "yuv422": (2, "u1"), "uyvy": (2, "u1"), "yuv422_yuy2": (2, "u1"), "yuyv": (2, "u1"),
    **{f"bayer_{p}{b}": (1, "u1" if b == 8 else "u2") for p in ("rggb", "bggr", "gbrg", "grbg") for b in (8, 16)},
}
VISUAL_ENCODINGS = tuple(e for e in LAYOUT if not e.endswith("FC1"))
THERMAL_ENCODINGS = ("mono8", "8UC1", "mono16", "16UC1", "32FC1", "64FC1")


def _fail(topic: str, bag: Path, what: str) -> DataError:
    return DataError(f"{topic}: {what}", bag)


def raw_pixels(msg: Any, topic: str, bag: Path) -> np.ndarray:
    """The pixels of a sensor_msgs/Image as (H, W) or (H, W, C) in native byte order (rows unpadded)."""
    enc = str(msg.encoding)
    if enc not in LAYOUT:
        raise _fail(topic, bag, f"image encoding {enc!r} is not supported (supported: {', '.join(LAYOUT)})")
    channels, kind = LAYOUT[enc]
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * channels * dtype.itemsize
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if h <= 0 or w <= 0:
        raise _fail(topic, bag, f"image is {w}x{h}")
    if step < row or data.size < step * (h - 1) + row:
        raise _fail(topic, bag, f"{enc} image {w}x{h} needs rows of {row} bytes: step {step}, "
                    f"{data.size} bytes of data")
    rows = np.lib.stride_tricks.as_strided(data, shape=(h, row), strides=(step, 1)) if step != row else \
        data[: h * row].reshape(h, row)
    pixels = np.ascontiguousarray(rows).view(dtype).reshape((h, w) if channels == 1 else (h, w, channels))
    return pixels.astype(dtype.newbyteorder("="), copy=False) if dtype.itemsize > 1 else pixels


def _bayer_code(enc: str) -> int:
    import cv2

    # ROS names the first two pixels; OpenCV the second row's middle pair (cv_bridge's mapping)
    pattern = enc[len("bayer_"):len("bayer_") + 4]
    return {"rggb": cv2.COLOR_BayerBG2BGR, "bggr": cv2.COLOR_BayerRG2BGR, "gbrg": cv2.COLOR_BayerGR2BGR,
            "grbg": cv2.COLOR_BayerGB2BGR}[pattern]


def visual_from_image(msg: Any, topic: str, bag: Path) -> np.ndarray:
    """A sensor_msgs/Image as the capture's visual array: (H, W) gray or (H, W, 3) BGR, uint8 (or uint16)."""
    import cv2

    enc = str(msg.encoding)
    if enc in ("32FC1", "64FC1"):
        raise _fail(topic, bag, f"image encoding {enc!r} is a float image, not a visual camera's")
    px = raw_pixels(msg, topic, bag)
    if enc.startswith("bayer_"):
        return cv2.cvtColor(px, _bayer_code(enc))
    if enc in ("yuv422", "uyvy"):
        return cv2.cvtColor(px, cv2.COLOR_YUV2BGR_UYVY)
    if enc in ("yuv422_yuy2", "yuyv"):
        return cv2.cvtColor(px, cv2.COLOR_YUV2BGR_YUY2)
    if enc.startswith("rgb"):
        return np.ascontiguousarray(px[..., 2::-1])
    if px.ndim == 3 and px.shape[2] == 4:
        return np.ascontiguousarray(px[..., :3])
    return px


def thermal_from_image(msg: Any, topic: str, bag: Path, units: str = "kelvin") -> np.ndarray:
    """A sensor_msgs/Image as the capture's thermal array: (H, W) uint16 centi-kelvin, or uint8 normalised."""
    enc = str(msg.encoding)
    if enc not in THERMAL_ENCODINGS:
        raise _fail(topic, bag, f"image encoding {enc!r} is not a thermal image (single channel: "
                    f"{', '.join(THERMAL_ENCODINGS)})")
    px = raw_pixels(msg, topic, bag)
    if px.dtype.kind != "f":
        return px
    return centikelvin(px, units)


def centikelvin(temperature: np.ndarray, units: str) -> np.ndarray:
    """(H, W) float kelvin or Celsius -> uint16 centi-kelvin: round(100 * K), clipped to 0..65535, NaN -> 0."""
    if units not in THERMAL_UNITS:
        raise ValueError(f"units must be one of {THERMAL_UNITS}")
    k = temperature.astype(np.float64) + (KELVIN_OFFSET if units == "celsius" else 0.0)
    ck = np.rint(np.nan_to_num(k, nan=0.0, posinf=655.35, neginf=0.0) * 100.0)
    return np.clip(ck, 0, 65535).astype(np.uint16)


def decode_compressed(msg: Any, topic: str, bag: Path) -> np.ndarray:
    """A sensor_msgs/CompressedImage (jpeg or png; compressedDepth png) decoded by OpenCV, as stored."""
    import cv2

    fmt = str(msg.format).lower()
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if "compresseddepth" in fmt:
        if "png" not in fmt or not fmt.startswith("16uc1"):
            raise _fail(topic, bag, f"compressedDepth format {msg.format!r} is not supported (16UC1 png only)")
        data = data[12:]  # compressed_depth_image_transport's ConfigHeader (format + 2 floats)
    elif not any(k in fmt for k in ("jpeg", "jpg", "png")):
        raise _fail(topic, bag, f"compressed format {msg.format!r} is not supported (jpeg or png)")
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise _fail(topic, bag, f"cannot decode the {msg.format!r} compressed image ({data.size} bytes)")
    return img


def visual_from_compressed(msg: Any, topic: str, bag: Path) -> np.ndarray:
    img = decode_compressed(msg, topic, bag)
    return np.ascontiguousarray(img[..., :3]) if img.ndim == 3 and img.shape[2] == 4 else img


def thermal_from_compressed(msg: Any, topic: str, bag: Path) -> np.ndarray:
    img = decode_compressed(msg, topic, bag)
    if img.ndim == 3:
        raise _fail(topic, bag, "compressed thermal image has colour channels (a thermal image is single channel)")
    return img
