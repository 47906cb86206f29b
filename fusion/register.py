"""Thermal registration: where each visual pixel's scene point lands in the thermal image.

Every visual pixel's ray is intersected with the scene to get a 3D point, which goes to
the thermal camera through ``T_visual_thermal`` and is projected with the thermal
intrinsics and distortion (the projector of :mod:`artuga.geometry.camera`). The scene
depth is a ground plane fitted to the frame's LiDAR cloud (RANSAC, 0.15 m, then least
squares) in the visual camera frame, or per pixel the nearest LiDAR return
(see :func:`artuga.fusion.frame.fuse_frame`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from artuga.fusion.lidar_render import zbuffer
from artuga.geometry.calibration import Calibration
from artuga.geometry.camera import CameraModel, pixels
from artuga.geometry.projection import MIN_DEPTH, project_cloud
from artuga.geometry.se3 import apply, invert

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


def ransac_plane(points: np.ndarray, seed: int, iterations: int,
                 threshold: float) -> tuple[np.ndarray, float] | None:
    """The RANSAC hypothesis n . p + d = 0 (|n| = 1) through 3 of the (N, 3) points with the most points
    within ``threshold`` (counted on a seeded sample of at most 2000 points); None when every triple
    is degenerate. Seeded numpy only, so the same points and seed give the same plane bit for bit
    (in any process, with any number of threads)."""
    rng = np.random.default_rng(seed)
    n_pts = points.shape[0]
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
    return normals[best], float(ds[best])


def fit_plane(points: np.ndarray, seed: int, iterations: int = 64,
              threshold: float = PLANE_THRESHOLD_M) -> tuple[np.ndarray, float] | None:
    """RANSAC plane n . p + d = 0 (|n| = 1) through (N, 3) points, refined by least squares on the inliers.

    Returns (n (3,), d) with the camera origin on the positive side (d > 0), or None.
    """
    n_pts = points.shape[0]
    if n_pts < PLANE_MIN_POINTS:
        return None
    hypothesis = ransac_plane(points, seed, iterations, threshold)
    if hypothesis is None:
        return None
    n, d = hypothesis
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


@dataclass(frozen=True)
class ScenePlane:
    """The scene for the registration: the plane n . p + d = 0 in the visual camera frame.

    kind: ``lidar`` (fitted to the frame's cloud), ``altitude`` (z = altitude_m in front of a
    nadir camera) or ``infinity`` (no plane: points at infinity, rotation only).
    """

    normal: np.ndarray
    offset: float
    kind: str

    def depth(self, xn: np.ndarray, yn: np.ndarray) -> np.ndarray:
        """Camera z of each ray (xn, yn, 1) on the plane (each (N,)); FAR_DEPTH_M where it misses."""
        if self.kind == "infinity":
            return np.full(xn.shape, FAR_DEPTH_M)
        return plane_depth(xn, yn, self.normal, self.offset)


def scene_plane(calib: Calibration, xyz: np.ndarray, seed: int, altitude: float | None) -> ScenePlane:
    """The ground plane of a frame: fitted to its cloud (xyz (N, 3), LiDAR frame), else z = altitude, else none."""
    cam_pts = apply(calib.T_visual_lidar, xyz) if len(xyz) else np.zeros((0, 3))
    cam_pts = cam_pts[cam_pts[:, 2] > MIN_DEPTH]
    plane = fit_plane(cam_pts, seed)
    if plane is not None:
        return ScenePlane(plane[0], plane[1], "lidar")
    if altitude is not None and np.isfinite(altitude) and altitude > 0:
        return ScenePlane(np.array([0.0, 0.0, -1.0]), float(altitude), "altitude")
    return ScenePlane(np.zeros(3), 0.0, "infinity")


def registration_maps(calib: Calibration, plane: ScenePlane, xyz: np.ndarray | None,
                      densify: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.remap`` maps (map_x, map_y), each (H, W) float32 over the visual image, into the thermal image.

    xyz None: the plane everywhere, solved on a grid every REGISTRATION_STEP pixels and
    interpolated bilinearly (a plane maps visual pixels to thermal pixels smoothly; see
    docs/fusion.md for the error). xyz (N, 3) LiDAR points: per pixel the nearest return
    (z-buffer, then a ``densify``-pixel nearest-return dilation) where there is one, the plane
    elsewhere.
    """
    import cv2

    cam = calib.visual
    if xyz is None:
        xs, ys, gx, gy, (hs, ws) = coarse_rays(cam, REGISTRATION_STEP)
        mx, my = thermal_maps(calib, plane.depth(xs, ys), xs, ys)
        map_x = cv2.remap(mx.reshape(hs, ws), gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        map_y = cv2.remap(my.reshape(hs, ws), gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return map_x, map_y
    xn, yn = pixel_rays(cam)
    z = plane.depth(xn, yn)
    full = project_cloud(xyz, calib.T_visual_lidar, cam.K, cam.dist, cam.width, cam.height)
    pix, win = zbuffer(full.uv, full.depth, cam.width, cam.height)
    depth_img = np.full(cam.width * cam.height, np.inf, dtype=np.float32)
    depth_img[pix] = full.depth[win]
    if densify > 0:
        k = 2 * densify + 1
        depth_img = cv2.erode(depth_img.reshape(cam.height, cam.width), np.ones((k, k), np.uint8),
                              borderType=cv2.BORDER_CONSTANT, borderValue=float("inf")).ravel()
    has = np.isfinite(depth_img)
    z = np.where(has, depth_img.astype(np.float64), z)
    map_x, map_y = thermal_maps(calib, z, xn, yn)
    return map_x.reshape(cam.height, cam.width), map_y.reshape(cam.height, cam.width)
