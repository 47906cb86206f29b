"""The ArTuga marker in a LiDAR cloud: the pad-top plane and the retro-reflective pattern on it.

:func:`fit_lidar` takes the returns near a guessed pad pose, finds the pad-top plane
(a seeded RANSAC on the retro-reflective returns, intensity > HIGH_INTENSITY, then a
least-squares refit), moves every return along its ray onto that plane (this removes the
range noise in the plane), then finds the in-plane centre and yaw by matching the pattern
of retro-reflective returns to the pad's reflectivity map
(:func:`artuga.geometry.marker.marker_textures`): a minAreaRect start, the 90 degree
ambiguity resolved with the guess, then maximum overlap with the blurred map.

The RANSAC is :func:`artuga.fusion.register.ransac_plane` (numpy, seeded by the caller with
the frame's key, :func:`artuga.fusion.frame.frame_seed`), so a fit is the same bit for bit
in every run and worker; open3d's ``segment_plane`` was not, even seeded and on one thread.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from artuga.fusion.marker_pose import LidarFit
from artuga.fusion.register import ransac_plane
from artuga.geometry import marker
from artuga.geometry.se3 import apply, rigid

HIGH_INTENSITY = 120.0  # retro-reflective returns (white field ~160, ring ~240; diffuse <= 100)
RANSAC_ITERATIONS = 300
RANSAC_THRESHOLD_M = 0.04


def _plane_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors e1, e2 with e1 x e2 = n."""
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(a, n)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def _fit_plane(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane n . x = h of (N, 3) points; n (3,) unit, pointing to the origin side."""
    c = pts.mean(0)
    n = np.linalg.svd(pts - c, full_matrices=False)[2][2]
    if n @ c > 0:  # the sensor (origin) is on the +n side: n . (0 - c) > 0
        n = -n
    return n, float(n @ c)


def _high_map(blur_m: float) -> tuple[np.ndarray, int]:
    """Blurred (n, n) float32 map of the pad's retro-reflective (high-intensity) area, 0..1."""
    key = round(blur_m, 4)
    if key not in _HIGH_MAPS:
        n = 512
        high = marker.retroreflective_map(n)
        pad = n // 4  # room outside the pad (zeros)
        big = cv2.copyMakeBorder(high, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0.0)
        sigma = blur_m / (marker.PAD_SIZE / n)
        _HIGH_MAPS[key] = cv2.GaussianBlur(big, (0, 0), sigma)
    return _HIGH_MAPS[key], 512


_HIGH_MAPS: dict[float, np.ndarray] = {}


def _sample_high(xy: np.ndarray, blur_m: float) -> np.ndarray:
    """Blurred high-reflectivity map at (N, 2) pad coordinates (m)."""
    img, n = _high_map(blur_m)
    pad = n // 4
    col, row = marker.pad_texel_coords(xy[:, 0], xy[:, 1], n)
    return cv2.remap(img, (col + pad).reshape(1, -1), (row + pad).reshape(1, -1), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0).ravel()


def _to_pad_xy(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """In-plane coordinates (N, 2) -> pad (x, y) for the in-plane pose p = (cx, cy, theta)."""
    c, s = math.cos(p[2]), math.sin(p[2])
    d = q - p[:2]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], 1)


def fit_lidar(xyz: np.ndarray, intensity: np.ndarray, T_lidar_pad_guess: np.ndarray,
              seed: int) -> tuple[LidarFit | None, str]:
    """Pad pose in the LiDAR frame from the returns near the guessed pad (see the module docstring).

    xyz: (N, 3) LiDAR-frame points; intensity: (N,) (0-255, retro-reflectors above
    HIGH_INTENSITY); T_lidar_pad_guess: (4, 4), e.g. the visual pose through the current
    LiDAR extrinsic: it may be off by a few degrees and some 20 cm; seed: the plane RANSAC's
    (the frame's key, :func:`artuga.fusion.frame.frame_seed`). Returns (fit, "") or
    (None, reason); the fit's plane is :func:`artuga.fusion.marker_pose.pad_top_plane` of
    its pose, its top_points the returns on the pad top.
    """
    from scipy.optimize import minimize

    centre = apply(T_lidar_pad_guess, np.array([[0, 0, marker.PAD_HEIGHT]]))[0]
    near = np.linalg.norm(xyz - centre, axis=1) < marker.PAD_SIZE * 0.95
    pts, inten = xyz[near], intensity[near]
    high = inten > HIGH_INTENSITY
    if high.sum() < 60:
        return None, f"only {int(high.sum())} retro-reflective LiDAR returns near the pad"
    hp = pts[high]
    hypothesis = ransac_plane(hp, seed, RANSAC_ITERATIONS, RANSAC_THRESHOLD_M)
    if hypothesis is None:
        return None, "no plane in the retro-reflective LiDAR returns"
    inliers = np.abs(hp @ hypothesis[0] + hypothesis[1]) < RANSAC_THRESHOLD_M
    if np.count_nonzero(inliers) < 50:
        return None, "no plane in the retro-reflective LiDAR returns"
    n, h = _fit_plane(hp[inliers])
    # least-squares refit on the retro-reflective returns near that plane: they all lie on the pad top,
    # inside the ring (the pad's sides and the ground 8 cm below would tilt and lower the plane)
    for _ in range(2):
        on = high & (np.abs(pts @ n - h) < 0.045)
        n, h = _fit_plane(pts[on])
    on = np.abs(pts @ n - h) < 0.045
    top, top_i = pts[on], inten[on]
    # move every return along its ray onto the plane (removes the range noise in the plane)
    proj = top * (h / (top @ n))[:, None]
    e1, e2 = _plane_basis(n)
    o = h * n
    q = np.stack([(proj - o) @ e1, (proj - o) @ e2], 1)
    label = np.where(top_i > HIGH_INTENSITY, 1.0, -1.0)
    # start: the guess's in-plane centre and x axis; minAreaRect of the high returns refines centre / angle
    gx = T_lidar_pad_guess[:3, 0]
    theta0 = math.atan2(gx @ e2, gx @ e1)
    rect = cv2.minAreaRect(q[label > 0].astype(np.float32))
    rc = np.array(rect[0], float)
    ra = math.radians(rect[2])
    k = round((theta0 - ra) / (math.pi / 2))  # the 90 degree branch nearest the guess
    p = np.array([rc[0], rc[1], ra + k * math.pi / 2])
    for blur in (0.03, 0.012, 0.006):
        def cost(v: np.ndarray, blur: float = blur) -> float:
            return -float(np.mean(label * (2.0 * _sample_high(_to_pad_xy(q, v), blur) - 1.0)))
        res = minimize(cost, p, method="Powell", options={"xtol": 1e-5, "ftol": 1e-7, "maxfev": 4000})
        p = res.x
    # the pad frame: z up (towards the sensor), x along theta, origin on the ground below the centre
    ex = math.cos(p[2]) * e1 + math.sin(p[2]) * e2
    ey = np.cross(n, ex)
    origin = o + p[0] * e1 + p[1] * e2 - marker.PAD_HEIGHT * n
    T = rigid(np.stack([ex, ey, n], 1), origin)
    inside = np.abs(_to_pad_xy(q, p)).max(1) < marker.PAD_SIZE / 2
    if inside.sum() < 50:
        return None, "too few LiDAR returns on the pad top"
    top_in = top[inside]
    rms = float(np.sqrt(np.mean((top_in @ n - h) ** 2)))
    return LidarFit(T, top_in, rms, int(inside.sum())), ""
