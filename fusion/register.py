"""Thermal registration: where each visual pixel's scene point lands in the thermal image.

Every visual pixel's ray is intersected with the scene to get a 3D point, which goes to
the thermal camera through ``T_visual_thermal`` and is projected with the thermal
intrinsics and distortion (the projector of :mod:`artuga.geometry.camera`). The scene
depth is a ground plane fitted to the frame's LiDAR cloud (RANSAC, 0.15 m, then least
squares) in the visual camera frame, or per pixel the nearest LiDAR return
(see :func:`artuga.fusion.frame.fuse_frame`).
"""

from __future__ import annotations

import numpy as np
from artuga.geometry.calibration import Calibration
from artuga.geometry.camera import CameraModel, pixels
from artuga.geometry.projection import MIN_DEPTH
from artuga.geometry.se3 import invert

PLANE_THRESHOLD_M = 0.15
PLANE_MIN_POINTS = 30
PLANE_MIN_INLIERS = 0.2
FAR_DEPTH_M = 1e4
REGISTRATION_STEP = 8  # visual pixels between exactly solved points of the plane registration


_RAYS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def pixel_rays(cam: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted normalized coordinates (x/z, y/z) of every pixel centre, each (H*W,) float64 (cached)."""
    key = (cam.width, cam.height, np.asarray(cam.K).tobytes(), np.asarray(cam.dist, float).tobytes())
    if key not in _RAYS:
        rays = cam.pixel_grid_rays()
        if len(_RAYS) >= 2:
            _RAYS.clear()
        _RAYS[key] = rays
    return _RAYS[key]


_GRIDS: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[int, int]]] = {}


def coarse_rays(cam: CameraModel, step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                       tuple[int, int]]:
    """Rays of a coarse grid spanning the image corner to corner, and the maps that upsample it.

    Returns xn, yn ((hs*ws,) normalized coordinates of grid points at u = j*(W-1)/(ws-1),
    v = i*(H-1)/(hs-1)), gx, gy ((H, W) float32 grid coordinates of every pixel, for
    ``cv2.remap`` with bilinear interpolation: exact at the grid points and the borders)
    and the grid shape (hs, ws).
    """
    key = (cam.width, cam.height, np.asarray(cam.K).tobytes(), np.asarray(cam.dist, float).tobytes(), step)
    if key not in _GRIDS:
        W, H = cam.width, cam.height
        ws, hs = -(-(W - 1) // step) + 1, -(-(H - 1) // step) + 1
        u, v = np.meshgrid(np.linspace(0, W - 1, ws), np.linspace(0, H - 1, hs))
        n = cam.undistort(np.stack([u.ravel(), v.ravel()], 1))
        gx = np.broadcast_to((np.arange(W) * ((ws - 1) / max(W - 1, 1))).astype(np.float32), (H, W))
        gy = np.broadcast_to((np.arange(H) * ((hs - 1) / max(H - 1, 1))).astype(np.float32)[:, None], (H, W))
        if len(_GRIDS) >= 2:
            _GRIDS.clear()
        _GRIDS[key] = (np.ascontiguousarray(n[:, 0]), np.ascontiguousarray(n[:, 1]), np.ascontiguousarray(gx),
                       np.ascontiguousarray(gy), (hs, ws))
    return _GRIDS[key]


def fit_plane(points: np.ndarray, seed: int, iterations: int = 64,
              threshold: float = PLANE_THRESHOLD_M) -> tuple[np.ndarray, float] | None:
    """RANSAC plane n . p + d = 0 (|n| = 1) through (N, 3) points, refined by least squares on the inliers.

    Returns (n (3,), d) with the camera origin on the positive side (d > 0), or None.
    """
    n_pts = points.shape[0]
    if n_pts < PLANE_MIN_POINTS:
        return None
    rng = np.random.default_rng(seed)
    sample = points if n_pts <= 2000 else points[rng.choice(n_pts, 2000, replace=False)]
    tri = sample[rng.integers(0, sample.shape[0], (iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-9
    if not ok.any():
        return None
    normals = normals[ok] / norms[ok, None]
    ds = -np.einsum("ij,ij->i", normals, tri[ok, 0])
    dist = np.abs(sample @ normals.T + ds)  # (S, iterations)
    counts = (dist < threshold).sum(axis=0)
    best = int(np.argmax(counts))
    n, d = normals[best], ds[best]
    inliers = points[np.abs(points @ n + d) < threshold]
    if inliers.shape[0] < max(PLANE_MIN_POINTS, PLANE_MIN_INLIERS * n_pts):
        return None
    centre = inliers.mean(axis=0)
    _, _, vt = np.linalg.svd(inliers - centre, full_matrices=False)
    n = vt[2]
    d = -float(n @ centre)
    if d < 0:
        n, d = -n, -d
    return n, d


def plane_depth(xn: np.ndarray, yn: np.ndarray, n: np.ndarray, d: float) -> np.ndarray:
    """Camera z where each ray (xn, yn, 1) meets the plane n . p + d = 0; FAR_DEPTH_M where it does not."""
    denom = n[0] * xn + n[1] * yn + n[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = -d / denom
    z[~(z > 0.05) | ~np.isfinite(z)] = FAR_DEPTH_M
    return z


def thermal_maps(calib: Calibration, z: np.ndarray, xn: np.ndarray,
                 yn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each visual pixel's scene point lands in the thermal image. z, xn, yn: (H*W,) -> map_x, map_y."""
    assert calib.thermal is not None and calib.T_visual_thermal is not None
    T_tv = invert(np.asarray(calib.T_visual_thermal, dtype=np.float64))
    R, t = T_tv[:3, :3], T_tv[:3, 3]
    X, Y = xn * z, yn * z
    xt = R[0, 0] * X + R[0, 1] * Y + R[0, 2] * z + t[0]
    yt = R[1, 0] * X + R[1, 1] * Y + R[1, 2] * z + t[1]
    zt = R[2, 0] * X + R[2, 1] * Y + R[2, 2] * z + t[2]
    behind = zt <= MIN_DEPTH
    zt[behind] = 1.0
    cam = calib.thermal
    u, v = pixels(xt, yt, zt, np.asarray(cam.K, dtype=np.float64), cam.dist)
    u[behind] = -1e6
    v[behind] = -1e6
    return u.astype(np.float32), v.astype(np.float32)
