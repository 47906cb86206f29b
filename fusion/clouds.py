"""Point-cloud files: PCD (ascii, binary, binary_compressed), PLY and KITTI .bin.

Every reader returns a :class:`Cloud`: ``xyz`` (N, 3) float64 in the sensor
frame, ``intensity`` (N,) float64 (zeros when the file has none), and
``index`` (N,) int64, the row of each point in the file, so that a point kept
after dropping NaN/inf rows can still be named by its original index.
Points with a non-finite coordinate or intensity are dropped and counted in
``dropped``.

PCD: the header is parsed here (so a truncated file is caught: the data must
hold POINTS points) and all three encodings are decoded here with numpy
(``ascii``: parsed as float64; ``binary``: a structured dtype;
``binary_compressed``: liblzf decompression, then one column per field). The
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

CLOUD_SUFFIXES = (".pcd", ".ply", ".bin")
INTENSITY_NAMES = ("intensity", "intensities", "reflectance", "scalar_intensity", "remission", "i")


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
        return _read_pcd(path)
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


# --------------------------------------------------------------------------- PCD

@dataclass(frozen=True)
class PcdHeader:
    fields: list[str]
    sizes: list[int]
    types: list[str]
    counts: list[int]
    width: int
    height: int
    points: int
    data: str
    data_offset: int  # byte offset of the data section


_PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")


def parse_pcd_header(blob: bytes, path: Path | None = None) -> PcdHeader:
    """Parse a PCD header from the start of the file's bytes."""
    entries: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = blob.find(b"\n", pos)
        if end < 0:
            raise DataError("PCD header has no DATA line", path)
        try:
            line = blob[pos:end].decode("ascii").strip()
        except UnicodeDecodeError as exc:
            raise DataError("not a PCD file (binary bytes in the header)", path) from exc
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, _, rest = line.partition(" ")
        key = key.upper()
        if key not in _PCD_KEYS:
            raise DataError(f"not a PCD file (unexpected header line {line[:40]!r})", path)
        entries[key] = rest.split()
        if key == "DATA":
            break
    for key in ("FIELDS", "SIZE", "TYPE", "DATA"):
        if key not in entries:
            raise DataError(f"PCD header has no {key} line", path)
    fields = entries["FIELDS"]
    n = len(fields)
    try:
        sizes = [int(v) for v in entries["SIZE"]]
        counts = [int(v) for v in entries.get("COUNT", ["1"] * n)]
        width = int(entries.get("WIDTH", ["0"])[0])
        height = int(entries.get("HEIGHT", ["1"])[0])
        points = int(entries["POINTS"][0]) if "POINTS" in entries else width * height
    except (ValueError, IndexError) as exc:
        raise DataError("PCD header has a non-integer SIZE/COUNT/WIDTH/HEIGHT/POINTS", path) from exc
    types = [t.upper() for t in entries["TYPE"]]
    if not (len(sizes) == len(types) == len(counts) == n):
        raise DataError("PCD header FIELDS, SIZE, TYPE and COUNT have different lengths", path)
    for t, s in zip(types, sizes, strict=True):
        if t not in ("F", "I", "U") or s not in (1, 2, 4, 8) or (t == "F" and s not in (4, 8)):
            raise DataError(f"PCD header has an unsupported field type {t}{s}", path)
    if points < 0:
        raise DataError("PCD header POINTS is negative", path)
    data = entries["DATA"][0].lower() if entries["DATA"] else ""
    if data not in ("ascii", "binary", "binary_compressed"):
        raise DataError(f"PCD DATA {data!r} is not ascii, binary or binary_compressed", path)
    for axis in ("x", "y", "z"):
        if axis not in fields:
            raise DataError(f"PCD has no {axis} field (FIELDS {' '.join(fields)})", path)
    return PcdHeader(fields, sizes, types, counts, width, height, points, data, pos)


def _numpy_dtype(t: str, s: int) -> str:
    return {"F": "f", "I": "i", "U": "u"}[t] + str(s)


def _pcd_columns(header: PcdHeader) -> dict[str, tuple[int, str]]:
    """Field name -> (first scalar column index, numpy dtype)."""
    out: dict[str, tuple[int, str]] = {}
    col = 0
    for name, t, s, c in zip(header.fields, header.types, header.sizes, header.counts, strict=True):
        out[name] = (col, _numpy_dtype(t, s))
        col += c
    return out


def _intensity_field(names: list[str]) -> str | None:
    lower = {n.lower(): n for n in names}
    for cand in INTENSITY_NAMES:
        if cand in lower:
            return lower[cand]
    return None


def _read_pcd(path: Path) -> Cloud:
    try:
        blob = path.read_bytes()
    except OSError as exc:
        raise DataError(f"cannot read ({exc})", path) from exc
    header = parse_pcd_header(blob, path)
    if header.points == 0:
        return make_cloud(np.zeros((0, 3)), np.zeros(0), path)
    if header.data == "binary":
        return _pcd_binary(blob, header, path)
    if header.data == "ascii":
        return _pcd_ascii(blob, header, path)
    return _pcd_binary_compressed(blob, header, path)


def _pcd_binary(blob: bytes, header: PcdHeader, path: Path) -> Cloud:
    specs = zip(header.fields, header.types, header.sizes, header.counts, strict=True)
    fields = [(f"f{i}_{name}", _numpy_dtype(t, s), (c,) if c > 1 else ())
              for i, (name, t, s, c) in enumerate(specs)]
    dtype = np.dtype([(n, "<" + d, shape) for n, d, shape in fields])
    need = dtype.itemsize * header.points
    have = len(blob) - header.data_offset
    if have < need:
        raise DataError(f"PCD binary data is truncated: {have} bytes for {header.points} points of "
                        f"{dtype.itemsize} bytes", path)
    rec = np.frombuffer(blob, dtype=dtype, count=header.points, offset=header.data_offset)
    return _cloud_from_record(rec, header, fields, path)


def _cloud_from_record(rec: np.ndarray, header: PcdHeader, fields: list, path: Path) -> Cloud:
    by_name = {name: fields[i][0] for i, name in enumerate(header.fields)}
    xyz = np.stack([rec[by_name[a]].astype(np.float64).reshape(-1) for a in ("x", "y", "z")], axis=1)
    iname = _intensity_field(header.fields)
    inten = None if iname is None else rec[by_name[iname]].astype(np.float64).reshape(len(rec), -1)[:, 0]
    return make_cloud(xyz, inten, path)


def _pcd_ascii(blob: bytes, header: PcdHeader, path: Path) -> Cloud:
    text = blob[header.data_offset:].decode("ascii", errors="replace")
    ncols = sum(header.counts)
    try:
        values = np.array(text.split(), dtype=np.float64)
    except ValueError as exc:
        raise DataError(f"PCD ascii data has a non-numeric value ({str(exc)[:60]})", path) from exc
    if values.size < ncols * header.points:
        raise DataError(f"PCD ascii data is truncated: {values.size // ncols} of {header.points} points",
                        path)
    rows = values[: ncols * header.points].reshape(header.points, ncols)
    cols = _pcd_columns(header)
    xyz = rows[:, [cols["x"][0], cols["y"][0], cols["z"][0]]]
    iname = _intensity_field(header.fields)
    return make_cloud(xyz, None if iname is None else rows[:, cols[iname][0]], path)


def lzf_decompress(data: bytes, size: int) -> bytes:
    """Decompress LZF (liblzf format, as PCD binary_compressed uses) to exactly ``size`` bytes."""
    out = bytearray(size)
    ip = op = 0
    n = len(data)
    while ip < n:
        ctrl = data[ip]
        ip += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            length = ctrl + 1
            if ip + length > n or op + length > size:
                raise ValueError("literal run past the end")
            out[op:op + length] = data[ip:ip + length]
            ip += length
            op += length
        else:  # back reference
            length = ctrl >> 5
            ref = op - ((ctrl & 0x1F) << 8) - 1
            if length == 7:
                length += data[ip]
                ip += 1
            ref -= data[ip]
            ip += 1
            length += 2
            if ref < 0 or op + length > size:
                raise ValueError("back reference out of range")
            if ref + length <= op:
                out[op:op + length] = out[ref:ref + length]
            else:
                for k in range(length):
                    out[op + k] = out[ref + k]
            op += length
    if op != size:
        raise ValueError(f"decompressed {op} bytes, expected {size}")
    return bytes(out)


def _pcd_binary_compressed(blob: bytes, header: PcdHeader, path: Path) -> Cloud:
    off = header.data_offset
    if len(blob) < off + 8:
        raise DataError("PCD binary_compressed data is truncated (no size words)", path)
    csize, usize = np.frombuffer(blob, dtype="<u4", count=2, offset=off)
    payload = blob[off + 8: off + 8 + int(csize)]
    if len(payload) < int(csize):
        raise DataError("PCD binary_compressed data is truncated", path)
    try:
        raw = lzf_decompress(payload, int(usize))
    except (ValueError, IndexError) as exc:
        raise DataError(f"PCD binary_compressed data is corrupt ({exc})", path) from exc
    # binary_compressed stores each field as a contiguous column (structure of arrays)
    n = header.points
    cols: dict[str, np.ndarray] = {}
    pos = 0
    for name, t, s, c in zip(header.fields, header.types, header.sizes, header.counts, strict=True):
        nbytes = n * s * c
        if pos + nbytes > len(raw):
            raise DataError("PCD binary_compressed data is shorter than POINTS says", path)
        cols[name] = np.frombuffer(raw, dtype="<" + _numpy_dtype(t, s), count=n * c, offset=pos).reshape(n, c)
        pos += nbytes
    xyz = np.stack([cols[a][:, 0].astype(np.float64) for a in ("x", "y", "z")], axis=1)
    iname = _intensity_field(header.fields)
    return make_cloud(xyz, None if iname is None else cols[iname][:, 0], path)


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
    iname = _intensity_field([k for k in keys if k != "positions"])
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


# --------------------------------------------------------------------------- writing

def pcd_bytes(xyz: np.ndarray, intensity: np.ndarray | None = None) -> bytes:
    """Binary PCD v0.7 with fields x y z intensity (float32). xyz: (N, 3); intensity: (N,) or None."""
    xyz = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
    n = xyz.shape[0]
    inten = np.zeros(n, np.float32) if intensity is None else np.asarray(intensity, np.float32).reshape(n)
    body = np.empty((n, 4), dtype="<f4")
    body[:, :3] = xyz
    body[:, 3] = inten
    head = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\n"
            f"TYPE F F F F\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n"
            "DATA binary\n")
    return head.encode("ascii") + body.tobytes()


def write_pcd(path: str | Path, xyz: np.ndarray, intensity: np.ndarray | None = None) -> None:
    """Write a binary PCD (x y z intensity, float32) atomically."""
    data = pcd_bytes(xyz, intensity)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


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
