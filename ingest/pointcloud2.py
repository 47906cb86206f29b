"""sensor_msgs/PointCloud2 -> points (N, 3) and intensity (N,), whatever the field layout.

A cloud is ``height`` rows of ``width`` points; a point is ``point_step`` bytes, a row
``row_step`` bytes (rows may be padded), and each field sits at its own ``offset`` with
its own type (INT8 ... FLOAT64) in the byte order ``is_bigendian`` says. Every field is
read in place with a strided view, so padding, gaps between fields and extra fields (time,
ring, ambient, ...) cost nothing.

x, y and z are required. The intensity is the field named by ``intensity_field`` when
given, else the first of ``INTENSITY_FIELDS`` the cloud has (none: the capture's
intensity is 0). Points with a non-finite coordinate (organised clouds mark "no return"
with NaN) are left out and counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError

# sensor_msgs/PointField datatypes
DATATYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
INTENSITY_FIELDS = ("intensity", "reflectivity", "intensities", "reflectance", "remission", "signal", "i")


@dataclass(frozen=True)
class DecodedCloud:
    """xyz: (N, 3) float32 in the LiDAR frame; intensity: (N,) float32 or None; dropped: non-finite points."""

    xyz: np.ndarray
    intensity: np.ndarray | None
    dropped: int
    intensity_field: str | None


def field_names(msg: Any) -> list[str]:
    return [str(f.name) for f in msg.fields]


def choose_intensity(names: list[str], wanted: str | None, topic: str, bag: Path) -> str | None:
    """The intensity field: ``wanted`` (which must exist), else the first known name present, else None."""
    if wanted is not None:
        if wanted not in names:
            raise DataError(f"{topic}: the cloud has no field {wanted!r} (--intensity-field); its fields are "
                            f"{', '.join(names) or 'none'}", bag)
        return wanted
    lower = {n.lower(): n for n in names}
    return next((lower[c] for c in INTENSITY_FIELDS if c in lower), None)


def _field_view(msg: Any, data: np.ndarray, name: str, topic: str, bag: Path) -> np.ndarray:
    """(height, width) view of one field's first element, in native byte order."""
    field = next(f for f in msg.fields if f.name == name)
    if int(field.datatype) not in DATATYPES:
        raise DataError(f"{topic}: field {name!r} has an unknown PointField datatype {field.datatype}", bag)
    dtype = np.dtype(DATATYPES[int(field.datatype)]).newbyteorder(">" if msg.is_bigendian else "<")
    off, step = int(field.offset), int(msg.point_step)
    if off + dtype.itemsize > step:
        raise DataError(f"{topic}: field {name!r} at offset {off} does not fit in point_step {step}", bag)
    view = np.ndarray(shape=(int(msg.height), int(msg.width)), dtype=dtype, buffer=data, offset=off,
                      strides=(int(msg.row_step), step))
    return view


def decode_cloud(msg: Any, topic: str, bag: Path, intensity_field: str | None = None) -> DecodedCloud:
    """Decode a PointCloud2 message; DataError naming bag and topic when it has no x/y/z or is inconsistent."""
    names = field_names(msg)
    missing = [a for a in ("x", "y", "z") if a not in names]
    if missing:
        raise DataError(f"{topic}: the cloud has no {'/'.join(missing)} field (its fields are "
                        f"{', '.join(names) or 'none'})", bag)
    h, w = int(msg.height), int(msg.width)
    step, row_step = int(msg.point_step), int(msg.row_step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if h * w == 0:
        return DecodedCloud(np.zeros((0, 3), np.float32), None, 0,
                            choose_intensity(names, intensity_field, topic, bag))
    if step <= 0 or row_step < w * step or data.size < (h - 1) * row_step + w * step:
        raise DataError(f"{topic}: cloud of {h}x{w} points of {step} bytes (row_step {row_step}) does not fit "
                        f"in {data.size} bytes of data", bag)
    xyz = np.empty((h * w, 3), np.float32)
    for i, axis in enumerate("xyz"):
        xyz[:, i] = _field_view(msg, data, axis, topic, bag).reshape(-1)
    iname = choose_intensity(names, intensity_field, topic, bag)
    inten = None if iname is None else _field_view(msg, data, iname, topic, bag).astype(np.float32).reshape(-1)
    finite = np.isfinite(xyz).all(axis=1)
    dropped = int(finite.size - np.count_nonzero(finite))
    if dropped:
        xyz = xyz[finite]
        inten = None if inten is None else inten[finite]
    return DecodedCloud(xyz, inten, dropped, iname)
