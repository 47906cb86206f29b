"""Render projected LiDAR points as an image: z-buffer, value encoding, densification, overlay.

The projection itself (transform, cull, distort, keep what lands in the image) is
:func:`artuga.geometry.projection.project_cloud`; this module turns its
:class:`~artuga.geometry.projection.Projection` into pixels (pure, vectorized numpy).

* Pixel raster: the centre of pixel (row r, column c) is at (u, v) = (c, r); a point
  falls into column floor(u + 0.5), row floor(v + 0.5).
* Z-buffer: every pixel keeps its nearest return (smallest camera z).
* Rendered values: 0 means "no return"; a return is at least 1. ``depth`` is the
  camera z, ``range`` the Euclidean distance from the LiDAR origin, both scaled
  linearly so that ``max_range`` metres is the largest code (2**bits - 1);
  ``intensity`` is scaled so that ``intensity_max`` is the largest code.
"""

from __future__ import annotations

import numpy as np
from artuga.fusion.options import RENDER_MODES, RenderConfig
from artuga.geometry.projection import Projection


def pixel_index(uv: np.ndarray, width: int) -> np.ndarray:
    """Flat pixel index (row * width + column) of in-image points (pixel centres at integer uv).

    uv: (M, 2) -> (M,) int64."""
    col = (uv[:, 0] + 0.5).astype(np.int64)  # uv >= -0.5 here, so truncation is floor
    row = (uv[:, 1] + 0.5).astype(np.int64)
    return row * width + col


def zbuffer(uv: np.ndarray, depth: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Nearest return per pixel.

    uv: (M, 2) in-image coordinates; depth: (M,) > 0. Returns (pixels (P,), winners (P,)):
    the flat index of each pixel hit and the row in uv/depth of its nearest point.
    ``np.minimum.at`` scatters the per-pixel minimum depth (float32) into a W*H buffer;
    the points that reach it are the candidates, and an owner buffer keeps exactly one
    per pixel when two share that depth (O(M + W*H), no sort).
    """
    m = depth.shape[0]
    if m == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    pix = pixel_index(uv, width)
    d32 = depth.astype(np.float32)
    best = np.full(width * height, np.inf, dtype=np.float32)
    np.minimum.at(best, pix, d32)
    cand = np.flatnonzero(d32 == best[pix])
    if cand.size == np.count_nonzero(best != np.inf):  # no ties: one candidate per pixel
        return pix[cand], cand
    owner = np.full(width * height, -1, dtype=np.int64)
    owner[pix[cand]] = cand
    hit = np.flatnonzero(owner >= 0)
    win = owner[hit]
    return hit, win


def default_intensity_max(intensity: np.ndarray) -> float:
    """Intensity scale when none is given: 1 for reflectance in [0, 1] (KITTI), 255 for
    8-bit intensities (most spinning LiDARs), else 65535."""
    if intensity.size == 0:
        return 1.0
    top = float(np.max(intensity))
    return 1.0 if top <= 1.0 else 255.0 if top <= 255.0 else 65535.0


def encode(values: np.ndarray, vmax: float, bits: int) -> np.ndarray:
    """Scale values linearly so vmax -> 2**bits - 1, clip, and keep returns >= 1. -> uint8/uint16"""
    top = (1 << bits) - 1
    codes = np.clip(np.rint(values * (top / vmax)), 1, top)
    return codes.astype(np.uint8 if bits == 8 else np.uint16)


def render(proj: Projection, mode: str = RenderConfig.mode, intensity: np.ndarray | None = None,
           bits: int = RenderConfig.bits, max_range: float = RenderConfig.max_range,
           intensity_max: float | None = RenderConfig.intensity_max,
           densify: int = RenderConfig.densify) -> np.ndarray:
    """Render a projection as a (H, W) uint8/uint16 image (0 = no return).

    mode: intensity | range | depth; intensity: (N,) per input point (indexed by proj.index);
    densify: fill empty pixels from the nearest return in a (2n+1) x (2n+1) window (0: off).
    """
    if mode not in RENDER_MODES:
        raise ValueError(f"render mode must be one of {RENDER_MODES}, got {mode!r}")
    if bits not in (8, 16):
        raise ValueError("bits must be 8 or 16")
    h, w = proj.height, proj.width
    dtype = np.uint8 if bits == 8 else np.uint16
    img = np.zeros(h * w, dtype=dtype)
    pix, win = zbuffer(proj.uv, proj.depth, w, h)
    if pix.size:
        if mode == "depth":
            vals = encode(proj.depth[win], max_range, bits)
        elif mode == "range":
            vals = encode(proj.range[win], max_range, bits)
        else:
            inten = np.zeros(0) if intensity is None else np.asarray(intensity, dtype=np.float64)
            src = inten[proj.index[win]] if inten.size else np.zeros(win.size)
            scale = intensity_max if intensity_max is not None else default_intensity_max(inten)
            vals = encode(src, scale, bits)
        img[pix] = vals
    img = img.reshape(h, w)
    if densify > 0 and pix.size:
        depth = np.full(h * w, np.inf, dtype=np.float32)
        depth[pix] = proj.depth[win]
        img = densify_nearest(img, depth.reshape(h, w), densify)
    return img


def densify_nearest(values: np.ndarray, depth: np.ndarray, radius: int) -> np.ndarray:
    """Fill empty pixels with the value of the nearest return within ``radius`` pixels.

    values: (H, W) codes, 0 = empty; depth: (H, W) float, inf where empty. A pixel
    that already has a return keeps it; an empty pixel takes the value of the pixel
    with the smallest depth in its (2r+1) x (2r+1) window (a grey erosion of the
    depth map, i.e. a dilation of the nearest surface), so foreground edges win over
    background and no value is invented: every filled pixel copies a real return.
    """
    import cv2

    k = 2 * radius + 1
    nearest = cv2.erode(depth, np.ones((k, k), np.uint8), borderType=cv2.BORDER_CONSTANT,
                        borderValue=float("inf"))
    empty = (values == 0) & np.isfinite(nearest)
    out = values.copy()
    if not empty.any():
        return out
    h, w = values.shape
    wp = w + 2 * radius
    pad_v = np.pad(values, radius).ravel()
    pad_d = np.pad(depth, radius, constant_values=np.inf).ravel()
    rows, cols = np.nonzero(empty)
    centre = (rows + radius) * wp + (cols + radius)  # flat index in the padded arrays
    target = nearest[rows, cols]
    fill = np.zeros(centre.size, dtype=values.dtype)
    todo = np.ones(centre.size, dtype=bool)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            idx = centre + (dy * wp + dx)
            hit = todo & (pad_d[idx] == target)
            fill[hit] = pad_v[idx[hit]]
            todo &= ~hit
    out[rows, cols] = fill
    return out


def overlay(image: np.ndarray, proj: Projection, max_range: float | None = None, radius: int = 2,
            alpha: float = 1.0) -> np.ndarray:
    """Draw projected points on an image, coloured by depth (turbo: near red, far blue), far first.

    Colours span 0..max_range metres, or the 1st-99th percentile of the depths when None.

    image: (H, W) or (H, W, 3) uint8/uint16 -> (H, W, 3) uint8 BGR.
    """
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    base = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img[..., :3].copy()
    if len(proj) == 0:
        return base
    if max_range is not None:
        lo, hi = 0.0, float(max_range)
    else:  # spread the colours over the depths present (1st-99th percentile)
        lo, hi = (float(v) for v in np.percentile(proj.depth, [1, 99]))
    t = np.clip((proj.depth - lo) / max(hi - lo, 1e-6), 0, 1)
    codes = (255 * (1.0 - t)).astype(np.uint8)
    colours = cv2.applyColorMap(codes.reshape(-1, 1), cv2.COLORMAP_TURBO).reshape(-1, 3)
    drawn = base.copy()
    order = np.argsort(-proj.depth)
    uv = np.floor(proj.uv[order] + 0.5).astype(np.int64)
    for (u, v), c in zip(uv, colours[order], strict=True):
        colour = (int(c[0]), int(c[1]), int(c[2]))
        cv2.circle(drawn, (int(u), int(v)), radius, colour, -1, lineType=cv2.LINE_8)
    if alpha >= 1.0:
        return drawn
    return cv2.addWeighted(drawn, alpha, base, 1.0 - alpha, 0.0)


def points_csv(proj: Projection, source_index: np.ndarray | None = None) -> str:
    """points.csv text: point_index,u,v,depth of every kept point (index = row in the cloud file)."""
    idx = proj.index if source_index is None else np.asarray(source_index)[proj.index]
    lines = ["point_index,u,v,depth"]
    if len(proj):
        body = np.column_stack([idx.astype(np.float64), proj.uv, proj.depth])
        rows = [f"{int(i)},{u:.6f},{v:.6f},{d:.6f}" for i, u, v, d in body.tolist()]
        lines.extend(rows)
    return "\n".join(lines) + "\n"
