"""The camera model and the one projector: pinhole intrinsics with OpenCV's distortion.

Conventions
-----------
* Camera frames follow OpenCV (x right, y down, z forward).
* Distortion is OpenCV's full model (the one ``cv2.projectPoints`` implements): 4, 5, 8,
  12 or 14 coefficients ``k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tauX tauY]]]]``.
  Unlike ``cv2.projectPoints``, a non-zero skew ``K[0, 1]`` is applied.
* Pixel raster: OpenCV's convention, the one ``K`` is calibrated in: the centre of pixel
  (row r, column c) is at (u, v) = (c, r). (The continuous box coordinates of
  docs/formats.md#conventions put the centre of pixel c at c + 0.5: add 0.5 to convert.)

:func:`project_points` (and :meth:`CameraModel.project`) is the projector every part of
artuga uses; :func:`undistort_points` its inverse (``cv2.undistortPoints``, iterated to
1e-10). Culling points behind the camera and outside the image is in
:mod:`artuga.geometry.projection`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

DIST_LENGTHS = (4, 5, 8, 12, 14)
# cv2.undistortPoints iterations: 40 or a change below 1e-10 (OpenCV's default stops after 5)
UNDISTORT_CRITERIA = (3, 40, 1e-10)  # cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS


def full_dist(dist: np.ndarray | None) -> np.ndarray:
    """Pad OpenCV coefficients (4, 5, 8, 12 or 14) to the 14 of the full model. -> (14,)"""
    out = np.zeros(14)
    if dist is not None:
        d = np.asarray(dist, dtype=np.float64).ravel()
        if d.size not in (0, *DIST_LENGTHS):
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


def pixels(x: np.ndarray, y: np.ndarray, z: np.ndarray, K: np.ndarray,
           dist: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The projector on camera-frame components (z > 0): x, y, z (N,) -> pixel coordinates u, v (N,)."""
    inv_z = 1.0 / z
    xd, yd = distort_normalized(x * inv_z, y * inv_z, dist)
    u = xd * K[0, 0]
    if K[0, 1]:
        u += K[0, 1] * yd
    u += K[0, 2]
    v = yd * K[1, 1]
    v += K[1, 2]
    return u, v


def project_points(cam_xyz: np.ndarray, K: np.ndarray, dist: np.ndarray | None = None) -> np.ndarray:
    """Pinhole + OpenCV distortion of camera-frame points (no culling). cam_xyz: (N, 3) -> uv (N, 2).

    Points must have z != 0; cull with :func:`artuga.geometry.projection.in_front` first.
    """
    c = np.ascontiguousarray(np.asarray(cam_xyz, dtype=np.float64).reshape(-1, 3).T)
    u, v = pixels(c[0], c[1], c[2], np.asarray(K, dtype=np.float64), dist)
    return np.stack([u, v], axis=1)


def undistort_points(uv: np.ndarray, K: np.ndarray, dist: np.ndarray | None) -> np.ndarray:
    """Inverse of the projector: pixels (N, 2) -> normalized coordinates (x/z, y/z) (N, 2) float64.

    ``cv2.undistortPoints`` (skew ignored, as OpenCV does), iterated to UNDISTORT_CRITERIA.
    """
    import cv2

    pts = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
    d = np.zeros(5) if dist is None else np.asarray(dist, dtype=np.float64)
    return cv2.undistortPoints(pts, np.asarray(K, dtype=np.float64), d, None, None, None,
                               UNDISTORT_CRITERIA).reshape(-1, 2)


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera with OpenCV distortion and its image size.

    K: (3, 3) intrinsics [[fx, s, cx], [0, fy, cy], [0, 0, 1]]; dist: (n,) OpenCV
    coefficients, n in {4, 5, 8, 12, 14}; width, height: the image in pixels.
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))

    def to_dict(self) -> dict[str, Any]:
        return {
            "width": int(self.width),
            "height": int(self.height),
            "K": [[float(v) for v in row] for row in np.asarray(self.K, dtype=float)],
            "dist": [float(v) for v in np.asarray(self.dist, dtype=float).ravel()],
        }

    def project(self, cam_xyz: np.ndarray) -> np.ndarray:
        """Camera-frame points (N, 3), z > 0 -> pixels (N, 2), full distortion (:func:`project_points`)."""
        return project_points(cam_xyz, self.K, self.dist)

    def undistort(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) -> undistorted normalized coordinates (N, 2) (:func:`undistort_points`)."""
        return undistort_points(uv, self.K, self.dist)

    def pixel_grid_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Undistorted normalized coordinates (x/z, y/z) of every pixel centre, row-major, each (H*W,)."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        n = self.undistort(np.stack([u.ravel(), v.ravel()], 1))
        return np.ascontiguousarray(n[:, 0]), np.ascontiguousarray(n[:, 1])

    def pinhole_ray(self, u: float, v: float) -> np.ndarray:
        """(3,) direction (x/z, y/z, 1) through pixel (u, v), distortion and skew ignored (a quick estimate)."""
        K = self.K
        return np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])

    def pinhole_project(self, cam_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """u (N,), v (N,) of camera-frame points (N, 3) without distortion or skew (a quick bound)."""
        K = self.K
        return K[0, 0] * cam_xyz[:, 0] / cam_xyz[:, 2] + K[0, 2], K[1, 1] * cam_xyz[:, 1] / cam_xyz[:, 2] + K[1, 2]
