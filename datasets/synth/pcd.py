"""A minimal binary PCD writer (x y z intensity, float32), as Ouster/PCL tools read it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from artuga.core.io import atomic_path


def pcd_bytes(xyz: np.ndarray, intensity: np.ndarray) -> bytes:
    """Binary PCD v0.7 of points (N, 3) and intensity (N,)."""
    n = len(xyz)
    data = np.empty((n, 4), "<f4")
    data[:, :3] = xyz
    data[:, 3] = intensity
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    )
    return header.encode("ascii") + data.tobytes()


def write_pcd(path: str | Path, xyz: np.ndarray, intensity: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(pcd_bytes(xyz, intensity))
