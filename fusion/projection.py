"""Project LiDAR points into a camera and render them as an image (pure, vectorized numpy).

Conventions
-----------
* Camera frames follow OpenCV (x right, y down, z forward); ``T`` (4, 4) maps a
  point in the LiDAR frame into the camera frame.
* A point is *in front* when its camera z exceeds ``min_depth`` (default 1 mm);
  points behind (or on) the image plane are never projected nor drawn.
* Distortion is OpenCV's full model (``cv2.projectPoints``): 4, 5, 8, 12 or 14
  coefficients ``k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tauX tauY]]]]``.
  Unlike ``cv2.projectPoints``, a non-zero skew ``K[0, 1]`` is applied.
* Pixel raster: OpenCV's convention, the one ``K`` is calibrated in: the centre
  of pixel (row r, column c) is at (u, v) = (c, r), so the pixel covers
  u in [c - 0.5, c + 0.5). A point is inside a W x H image when
  -0.5 <= u < W - 0.5 and -0.5 <= v < H - 0.5, and falls into column
  floor(u + 0.5), row floor(v + 0.5). (the docs/formats.md#dataset  continuous box coordinates put
  the centre of pixel c at c + 0.5: add 0.5 to convert.)
* Z-buffer: every pixel keeps its nearest return (smallest camera z).
* Rendered values: 0 means "no return"; a return is at least 1. ``depth`` is the
  camera z, ``range`` the Euclidean distance from the LiDAR origin, both scaled
  linearly so that ``max_range`` metres is the largest code (2**bits - 1);
  ``intensity`` is scaled so that ``intensity_max`` is the largest code.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

MIN_DEPTH = 1e-3  # metres: points with camera z at or below this are behind the camera
RENDER_MODES = ("intensity", "range", "depth")
DEFAULT_MAX_RANGE = 80.0


def transform_points(T: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Apply a rigid transform. T: (4, 4); xyz: (N, 3) -> (N, 3) float64."""
    T = np.asarray(T, dtype=np.float64)
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    return xyz @ T[:3, :3].T + T[:3, 3]


def full_dist(dist: np.ndarray | None) -> np.ndarray:
    """Pad OpenCV coefficients (4, 5, 8, 12 or 14) to the 14 of the full model. -> (14,)"""
    out = np.zeros(14)
    if dist is not None:
        d = np.asarray(dist, dtype=np.float64).ravel()
        if d.size not in (0, 4, 5, 8, 12, 14):
            raise ValueError(f"dist must have 4, 5, 8, 12 or 14 coefficients, got {d.size}")
        out[: d.size] = d
    return out


def tilt_matrix(tau_x: float, tau_y: float) -> np.ndarray:
    """OpenCV's computeTiltProjectionMatrix (tilted sensors, Scheimpflug). -> (3, 3)"""
    cx, sx, cy, sy = np.cos(tau_x), np.sin(tau_x), np.cos(tau_y), np.sin(tau_y)
    rot_x = np.array([[1, 0, 0], [0, cx, sx], [0, -sx, cx]])
    rot_y = np.array([[cy, 0, -sy], [0, 1, 0], [sy, 0, cy]])
    rot_xy = rot_y @ rot_x
    proj_z = np.array([[rot_xy[2, 2], 0, -rot_xy[0, 2]], [0, rot_xy[2, 2], -rot_xy[1, 2]], [0, 0, 1]])
    return proj_z @ rot_xy


def distort_normalized(x: np.ndarray, y: np.ndarray,
                       dist: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV distortion of normalized coordinates x = X/Z, y = Y/Z. x, y: (N,) -> (N,), (N,)"""
    d = full_dist(dist)
    if not d.any():
        return x, y
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tx, ty = (float(v) for v in d)
    x2 = x * x
    y2 = y * y
    r2 = x2 + y2
    # radial = (1 + k1 r2 + k2 r4 + k3 r6) / (1 + k4 r2 + k5 r4 + k6 r6), Horner form, in place
    radial = r2 * k3
    radial += k2
    radial *= r2
    radial += k1
    radial *= r2
    radial += 1.0
    if k4 or k5 or k6:
        den = r2 * k6
        den += k5
        den *= r2
        den += k4
        den *= r2
        den += 1.0
        radial /= den
    xy2 = x * y
    xy2 *= 2.0
    xd = x * radial
    yd = y * radial
    if p1 or p2:
        xd += p1 * xy2
        xd += p2 * (r2 + 2.0 * x2)
        yd += p1 * (r2 + 2.0 * y2)
        yd += p2 * xy2
    if s1 or s2 or s3 or s4:
        r4 = r2 * r2
        xd += s1 * r2 + s2 * r4
        yd += s3 * r2 + s4 * r4
    if tx or ty:
        M = tilt_matrix(tx, ty)
        w = M[2, 0] * xd + M[2, 1] * yd + M[2, 2]
        inv = np.where(w != 0, 1.0 / np.where(w != 0, w, 1.0), 1.0)
        xt = (M[0, 0] * xd + M[0, 1] * yd + M[0, 2]) * inv
        yd = (M[1, 0] * xd + M[1, 1] * yd + M[1, 2]) * inv
        xd = xt
    return xd, yd


def max_valid_radius(dist: np.ndarray | None, r_limit: float = 20.0, samples: int = 20001) -> float:
    """Largest normalized radius r = |(X/Z, Y/Z)| up to which the radial distortion r * radial(r) grows.

    Past it a polynomial model folds back: points far outside the field of view
    (a 360-degree LiDAR sees plenty) would land inside the image, mirrored.
    Returns inf when the model is monotonic up to ``r_limit``.
    """
    d = full_dist(dist)
    return _max_valid_radius(tuple(float(v) for v in d[[0, 1, 4, 5, 6, 7]]), r_limit, samples)


@functools.lru_cache(maxsize=64)
def _max_valid_radius(radial_coefs: tuple[float, ...], r_limit: float, samples: int) -> float:
    k1, k2, k3, k4, k5, k6 = radial_coefs
    if not (k1 or k2 or k3 or k4 or k5 or k6):
        return float("inf")
    r = np.linspace(0.0, r_limit, samples)
    r2 = r * r
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    f = r * radial
    bad = np.flatnonzero(np.diff(f) <= 0)
    return float("inf") if bad.size == 0 else float(r[bad[0]])


def _pixels(x: np.ndarray, y: np.ndarray, z: np.ndarray, K: np.ndarray,
            dist: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame components (z > 0) -> pixel coordinates u, v (each (N,))."""
    inv_z = 1.0 / z
    xd, yd = distort_normalized(x * inv_z, y * inv_z, dist)
    u = xd * K[0, 0]
    if K[0, 1]:
        u += K[0, 1] * yd
    u += K[0, 2]
    v = yd * K[1, 1]
    v += K[1, 2]
    return u, v


def project_camera_points(cam_xyz: np.ndarray, K: np.ndarray, dist: np.ndarray | None = None) -> np.ndarray:
    """Pinhole + OpenCV distortion of camera-frame points (no culling). cam_xyz: (N, 3) -> uv (N, 2).

    Points must have z != 0; cull with :func:`in_front` first.
    """
    c = np.ascontiguousarray(np.asarray(cam_xyz, dtype=np.float64).reshape(-1, 3).T)
    u, v = _pixels(c[0], c[1], c[2], np.asarray(K, dtype=np.float64), dist)
    return np.stack([u, v], axis=1)


def in_front(cam_xyz: np.ndarray, min_depth: float = MIN_DEPTH) -> np.ndarray:
    """Mask of points in front of the camera. cam_xyz: (N, 3) -> (N,) bool."""
    return np.asarray(cam_xyz)[:, 2] > min_depth


@dataclass(frozen=True)
class Projection:
    """Points that land inside the image.

    index: (M,) int64 row in the input cloud; uv: (M, 2) float64 pixel coordinates;
    depth: (M,) camera z (m); range: (M,) distance from the LiDAR origin (m);
    width, height: the image size; n_input, n_front: points given and points in front.
    """

    index: np.ndarray
    uv: np.ndarray
    depth: np.ndarray
    range: np.ndarray
    width: int
    height: int
    n_input: int
    n_front: int

    def __len__(self) -> int:
        return int(self.index.shape[0])


def project_cloud(xyz: np.ndarray, T: np.ndarray, K: np.ndarray, dist: np.ndarray | None, width: int,
                  height: int, min_depth: float = MIN_DEPTH, fold_cull: bool = True) -> Projection:
    """Transform LiDAR points into the camera, cull those behind it, project, keep those inside the image.

    xyz: (N, 3) LiDAR frame; T: (4, 4) camera <- LiDAR; K: (3, 3); dist: OpenCV coefficients.
    fold_cull: also drop points beyond :func:`max_valid_radius`, where the distortion
    polynomial folds back (cv2.projectPoints would draw them, mirrored, inside the image).
    Works on (3, N) component arrays so every step is a contiguous vector operation.
    """
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    T = np.asarray(T, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    cam = T[:3, :3] @ xyz.T  # (3, N), C-contiguous
    cam += T[:3, 3:4]
    front = np.flatnonzero(cam[2] > min_depth)
    n_front = int(front.size)
    x, y, z = cam[0][front], cam[1][front], cam[2][front]
    r_max = max_valid_radius(dist) if fold_cull else float("inf")
    if r_max != float("inf"):
        ok = np.flatnonzero(x * x + y * y < (r_max * r_max) * (z * z))
        front, x, y, z = front[ok], x[ok], y[ok], z[ok]
    u, v = _pixels(x, y, z, K, dist)
    inside = np.flatnonzero((u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5))
    x, y, z = x[inside], y[inside], z[inside]
    uv = np.empty((inside.size, 2))
    uv[:, 0] = u[inside]
    uv[:, 1] = v[inside]
    # distance from the LiDAR origin = |cam - t| (a rigid transform keeps distances)
    x -= T[0, 3]
    y -= T[1, 3]
    dz = z - T[2, 3]
    rng = np.sqrt(x * x + y * y + dz * dz)
    return Projection(front[inside].astype(np.int64), uv, z, rng, int(width), int(height),
                      int(xyz.shape[0]), n_front)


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


def render(proj: Projection, mode: str = "intensity", intensity: np.ndarray | None = None, bits: int = 8,
           max_range: float = DEFAULT_MAX_RANGE, intensity_max: float | None = None,
           densify: int = 0) -> np.ndarray:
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


def lidar_to_camera(calib, camera: str = "visual") -> tuple:
    """(CameraModel, T (4, 4) camera <- LiDAR) of a Calibration's visual or thermal camera.

    thermal: T_thermal_lidar = inv(T_visual_thermal) . T_visual_lidar.
    """
    if camera == "visual":
        return calib.visual, np.asarray(calib.T_visual_lidar, dtype=np.float64)
    if camera == "thermal":
        if calib.thermal is None or calib.T_visual_thermal is None:
            raise ValueError("the calibration describes no thermal camera")
        T = np.linalg.inv(np.asarray(calib.T_visual_thermal, dtype=np.float64)) @ calib.T_visual_lidar
        return calib.thermal, T
    raise ValueError(f"camera must be visual or thermal, got {camera!r}")


def points_csv(proj: Projection, source_index: np.ndarray | None = None) -> str:
    """points.csv text: point_index,u,v,depth of every kept point (index = row in the cloud file)."""
    idx = proj.index if source_index is None else np.asarray(source_index)[proj.index]
    lines = ["point_index,u,v,depth"]
    if len(proj):
        body = np.column_stack([idx.astype(np.float64), proj.uv, proj.depth])
        rows = [f"{int(i)},{u:.6f},{v:.6f},{d:.6f}" for i, u, v, d in body.tolist()]
        lines.extend(rows)
    return "\n".join(lines) + "\n"
