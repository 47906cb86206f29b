"""Point-cloud files: PCD (ascii, binary, binary_compressed), PLY and KITTI .bin.

Every reader returns a :class:`Cloud`: ``xyz`` (N, 3) float64 in the sensor
frame, ``intensity`` (N,) float64 (zeros when the file has none), and
``index`` (N,) int64, the row of each point in the file, so that a point kept
after dropping NaN/inf rows can still be named by its original index.
Points with a non-finite coordinate or intensity are dropped and counted in
``dropped``.

PCD is decoded by :mod:`artuga.datasets.pcd` (the header parsed there, so a truncated
file is caught; ascii, binary and binary_compressed decoded with numpy). The
tests check every decoder against open3d's tensor API
(``open3d.t.io.read_point_cloud``), which reads the same files with their
intensity; ours is used because it is faster than open3d's ascii reader, keeps
float64 precision, and reports a truncated file instead of returning fewer
points. :func:`read_cloud_open3d` is the open3d path. PLY goes through open3d.
``.bin`` is KITTI's float32 x, y, z, intensity.
"""

from __future__ import annotations

import contextlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from artuga.core.errors import DataError
from artuga.core.io import atomic_path
from artuga.datasets.pcd import intensity_field, read_pcd

CLOUD_SUFFIXES = (".pcd", ".ply", ".bin")


@dataclass(frozen=True)
class Cloud:
    """A point cloud after dropping non-finite points.

    xyz: (N, 3) float64; intensity: (N,) float64; index: (N,) int64 row of each
    point in the file; dropped: number of rows removed (NaN/inf); total = N + dropped.
    """

    xyz: np.ndarray
    intensity: np.ndarray
    index: np.ndarray
    dropped: int
    path: Path | None = None

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    @property
    def has_intensity(self) -> bool:
        return bool(self.intensity.size) and bool(np.any(self.intensity != 0))


def make_cloud(xyz: np.ndarray, intensity: np.ndarray | None = None, path: Path | None = None) -> Cloud:
    """Build a :class:`Cloud` from raw rows, dropping rows with a non-finite value.

    xyz: (N, 3); intensity: (N,) or None (zeros).
    """
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    if intensity is None:
        inten = np.zeros(xyz.shape[0], dtype=np.float64)
    else:
        inten = np.asarray(intensity, dtype=np.float64).reshape(-1)
        if inten.shape[0] != xyz.shape[0]:
            raise DataError(f"intensity has {inten.shape[0]} values for {xyz.shape[0]} points", path)
    finite = np.isfinite(xyz).all(axis=1) & np.isfinite(inten)
    if finite.all():
        return Cloud(xyz, inten, np.arange(xyz.shape[0], dtype=np.int64), 0, path)
    idx = np.flatnonzero(finite).astype(np.int64)
    return Cloud(xyz[idx], inten[idx], idx, int(xyz.shape[0] - idx.size), path)


def read_cloud(path: str | Path) -> Cloud:
    """Read a .pcd, .ply or KITTI .bin file; raise DataError naming it when missing or malformed."""
    path = Path(path)
    if not path.exists():
        raise DataError("point cloud not found", path)
    if not path.is_file():
        raise DataError("point cloud is not a file", path)
    suffix = path.suffix.lower()
    if suffix == ".bin":
        return _read_kitti_bin(path)
    if suffix == ".pcd":
        xyz, intensity = read_pcd(path)
        return make_cloud(xyz, intensity, path)
    if suffix == ".ply":
        return _read_ply(path)
    raise DataError(f"unknown point-cloud format {suffix!r} (expected .pcd, .ply or .bin)", path)


# --------------------------------------------------------------------------- KITTI .bin

def _read_kitti_bin(path: Path) -> Cloud:
    try:
        blob = path.read_bytes()
    except OSError as exc:
        raise DataError(f"cannot read ({exc})", path) from exc
    if len(blob) % 16:
        raise DataError(f"KITTI .bin size {len(blob)} bytes is not a multiple of 16 "
                        "(x, y, z, intensity float32)", path)
    rows = np.frombuffer(blob, dtype="<f4").reshape(-1, 4)
    return make_cloud(rows[:, :3], rows[:, 3], path)


def _open3d_tensor():
    try:
        import open3d as o3d
    except (ImportError, OSError):
        return None
    with contextlib.suppress(Exception):
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def _cloud_from_o3d(pc, path: Path) -> Cloud:
    keys = list(pc.point)
    if "positions" not in keys:
        return make_cloud(np.zeros((0, 3)), None, path)
    xyz = pc.point["positions"].numpy()
    iname = intensity_field([k for k in keys if k != "positions"])
    inten = None if iname is None else pc.point[iname].numpy().reshape(xyz.shape[0], -1)[:, 0]
    return make_cloud(xyz, inten, path)


def read_cloud_open3d(path: str | Path) -> Cloud:
    """Read any cloud open3d knows (PCD, PLY, ...) through ``open3d.t.io.read_point_cloud``."""
    path = Path(path)
    o3d = _open3d_tensor()
    if o3d is None:
        raise DataError("open3d cannot be imported here", path)
    if not path.is_file():
        raise DataError("point cloud not found", path)
    try:
        pc = o3d.t.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)
    except Exception as exc:  # noqa: BLE001
        raise DataError(f"open3d cannot read it ({exc})", path) from exc
    return _cloud_from_o3d(pc, path)


# --------------------------------------------------------------------------- PLY

def _read_ply(path: Path) -> Cloud:
    with open(path, "rb") as fh:
        magic = fh.read(4)
    if magic[:3] != b"ply":
        raise DataError("not a PLY file (no 'ply' magic)", path)
    o3d = _open3d_tensor()
    if o3d is None:
        raise DataError("reading PLY needs open3d, which cannot be imported here", path)
    try:
        pc = o3d.t.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)
    except Exception as exc:  # noqa: BLE001
        raise DataError(f"cannot read PLY ({exc})", path) from exc
    cloud = _cloud_from_o3d(pc, path)
    m = re.search(rb"element vertex (\d+)", Path(path).read_bytes()[:4096])
    if m and int(m.group(1)) != len(cloud) + cloud.dropped:
        raise DataError(f"PLY is truncated or malformed: read {len(cloud) + cloud.dropped} of "
                        f"{int(m.group(1))} vertices", path)
    return cloud


# --------------------------------------------------------------------------- KITTI .bin writing

def write_kitti_bin(path: str | Path, xyz: np.ndarray, intensity: np.ndarray | None = None) -> None:
    """Write a KITTI .bin (float32 x, y, z, intensity) atomically."""
    xyz = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
    n = xyz.shape[0]
    body = np.zeros((n, 4), dtype="<f4")
    body[:, :3] = xyz
    if intensity is not None:
        body[:, 3] = np.asarray(intensity, np.float32).reshape(n)
    with atomic_path(path) as tmp:
        tmp.write_bytes(body.tobytes())
