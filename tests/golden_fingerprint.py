"""CPU-independent fingerprints of the PNG and PCD files that tests/test_golden.py pins.

The synth -> fuse -> augment chain is deterministic on one machine (same seed, same bytes),
but float maths is not bit-identical across CPUs: OpenCV and numpy pick SIMD kernels per
CPU (OpenCV's float filters without AVX2 round differently; numpy's transcendental
functions have per-ISA kernels), so a pixel may land one level away or a LiDAR point one
float32 ulp away on another machine. A byte pin of those files then fails for no change of
behaviour. The golden test therefore checks each PNG and PCD by its sha256 first and, when
that differs, by the fingerprint below. The tolerances sit well above the noise measured
between kernels (OpenCV with and without AVX2, numpy with and without AVX-512 and AVX2,
OpenBLAS's Zen, Haswell and SkylakeX kernels, 2026-12-20: block means 0.02 levels, cloud
chunk means 1e-5 m, nothing else moved) and far below a real change
(tests/test_golden.py::test_fingerprint_tolerates_reencoding_and_catches_changes).

* PNG: shape and dtype exactly; per channel the min and max (within 2 levels) and the mean
  of each block of a grid of up to 16 x 16 blocks of at least 8 x 8 pixels (within 0.3
  levels, so a 64 x 64 image is checked in 8 x 8 blocks of 64 pixels).
* PCD: the header (fields, types, point count) exactly; per field the mean of each of 32
  consecutive chunks of points (scan order, so a change is localised) within 1e-3, and the
  quantiles 0, 1, 5, 25, 50, 75, 95, 99, 100 % within 1e-3 (an order statistic moves at most
  as far as the largest point does).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

GRID = 16  # blocks per side, at most
MIN_BLOCK = 8  # pixels per block side, at least
PCD_CHUNKS = 32
QUANTILES = (0, 1, 5, 25, 50, 75, 95, 99, 100)
TOL = {"png_block": 0.3, "png_range": 2.0, "pcd": 1e-3}


def _block_means(a: np.ndarray) -> np.ndarray:
    """Means of a grid of blocks. a: (H, W, C) float64 -> (gh, gw, C)."""
    h, w, _ = a.shape
    gh, gw = max(1, min(GRID, h // MIN_BLOCK)), max(1, min(GRID, w // MIN_BLOCK))
    r0 = np.linspace(0, h, gh + 1).astype(int)
    c0 = np.linspace(0, w, gw + 1).astype(int)
    sums = np.add.reduceat(np.add.reduceat(a, r0[:-1], axis=0), c0[:-1], axis=1)
    counts = np.diff(r0)[:, None, None] * np.diff(c0)[None, :, None]
    return sums / counts


def png_fingerprint(path: Path) -> dict:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path}: not a readable image")
    a = img.reshape(img.shape[0], img.shape[1], -1).astype(np.float64)
    return {"shape": list(img.shape), "dtype": str(img.dtype), "min": a.min((0, 1)).tolist(),
            "max": a.max((0, 1)).tolist(), "blocks": np.round(_block_means(a), 2).ravel().tolist()}


def pcd_fingerprint(path: Path) -> dict:
    from artuga.datasets.pcd import parse_pcd_header, read_pcd

    header = parse_pcd_header(path.read_bytes(), path)
    xyz, intensity = read_pcd(path)
    cols = [xyz[:, 0], xyz[:, 1], xyz[:, 2]] + ([] if intensity is None else [intensity])
    types = [[t, str(n)] for t, n in zip(header.types, header.sizes, strict=True)]
    out: dict = {"fields": list(header.fields), "types": types, "points": header.points, "data": header.data,
                 "chunks": [], "quantiles": []}
    for c in cols:
        c = np.asarray(c, np.float64)
        out["chunks"].append([round(float(x.mean()), 5) if len(x) else 0.0 for x in np.array_split(c, PCD_CHUNKS)])
        out["quantiles"].append(np.round(np.percentile(c, QUANTILES), 5).tolist() if len(c) else [])
    return out


def fingerprint(path: Path) -> dict | None:
    """The fingerprint of a .png or .pcd file; None for other files (pinned by sha256 alone)."""
    if path.suffix == ".png":
        return png_fingerprint(path)
    if path.suffix == ".pcd":
        return pcd_fingerprint(path)
    return None


def _max_dev(a: list, b: list) -> float:
    x, y = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if x.shape != y.shape:
        return float("inf")
    return float(np.abs(x - y).max()) if x.size else 0.0


def differences(got: dict, pinned: dict) -> list[str]:
    """What differs beyond CPU noise between two fingerprints of one file (empty: the same)."""
    exact = [k for k in pinned if k not in ("min", "max", "blocks", "chunks", "quantiles")]
    bad = [f"{k} {got.get(k)!r} != {pinned[k]!r}" for k in exact if got.get(k) != pinned[k]]
    if bad:
        return bad
    if "blocks" in pinned:
        limits = {"min": TOL["png_range"], "max": TOL["png_range"], "blocks": TOL["png_block"]}
    else:
        limits = {"chunks": TOL["pcd"], "quantiles": TOL["pcd"]}
    for key, tol in limits.items():
        dev = _max_dev(got[key], pinned[key])
        if not dev <= tol:
            bad.append(f"{key} off by {dev:.3g} (tolerance {tol:g})")
    return bad
