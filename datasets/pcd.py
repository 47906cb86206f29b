"""PCD files (Point Cloud Library format v0.7): the one PCD reader and writer.

The header is parsed here (so a truncated file is caught: the data must hold POINTS
points) and all three encodings are decoded with numpy (``ascii``: parsed as float64;
``binary``: a structured dtype; ``binary_compressed``: liblzf decompression, then one
column per field). :func:`pcd_bytes` writes binary x y z intensity (float32), as
Ouster/PCL tools and open3d read it; ``artuga synth`` writes every cloud with it.
:mod:`artuga.datasets.clouds` wraps both into the cloud reader for every format.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from artuga.core.errors import DataError
from artuga.core.io import atomic_path

INTENSITY_NAMES = ("intensity", "intensities", "reflectance", "scalar_intensity", "remission", "i")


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


def intensity_field(names: list[str]) -> str | None:
    """The field that holds intensity (first of INTENSITY_NAMES, any case), or None."""
    lower = {n.lower(): n for n in names}
    for cand in INTENSITY_NAMES:
        if cand in lower:
            return lower[cand]
    return None


def read_pcd(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Decode a PCD file (ascii, binary or binary_compressed) -> xyz (N, 3) float64, intensity (N,) or None.

    Raises DataError naming the file when it is unreadable, malformed or truncated.
    """
    try:
        blob = path.read_bytes()
    except OSError as exc:
        raise DataError(f"cannot read ({exc})", path) from exc
    header = parse_pcd_header(blob, path)
    if header.points == 0:
        return np.zeros((0, 3)), np.zeros(0)
    if header.data == "binary":
        return _pcd_binary(blob, header, path)
    if header.data == "ascii":
        return _pcd_ascii(blob, header, path)
    return _pcd_binary_compressed(blob, header, path)


def _pcd_binary(blob: bytes, header: PcdHeader, path: Path) -> tuple[np.ndarray, np.ndarray | None]:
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
    return _columns_from_record(rec, header, fields, path)


def _columns_from_record(rec: np.ndarray, header: PcdHeader, fields: list,
                         path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    by_name = {name: fields[i][0] for i, name in enumerate(header.fields)}
    xyz = np.stack([rec[by_name[a]].astype(np.float64).reshape(-1) for a in ("x", "y", "z")], axis=1)
    iname = intensity_field(header.fields)
    inten = None if iname is None else rec[by_name[iname]].astype(np.float64).reshape(len(rec), -1)[:, 0]
    return xyz, inten


def _pcd_ascii(blob: bytes, header: PcdHeader, path: Path) -> tuple[np.ndarray, np.ndarray | None]:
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
    iname = intensity_field(header.fields)
    return xyz, None if iname is None else rows[:, cols[iname][0]]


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


def _pcd_binary_compressed(blob: bytes, header: PcdHeader, path: Path) -> tuple[np.ndarray, np.ndarray | None]:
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
    iname = intensity_field(header.fields)
    return xyz, None if iname is None else cols[iname][:, 0]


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
