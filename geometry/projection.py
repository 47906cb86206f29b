"""Project a point cloud into a camera: transform, cull, project, keep what lands in the image.

* ``T`` (4, 4) maps a point in the cloud's frame (the LiDAR) into the camera frame.
* A point is *in front* when its camera z exceeds ``min_depth`` (default 1 mm);
  points behind (or on) the image plane are never projected.
* The projection is :func:`artuga.geometry.camera.pixels` (pinhole + OpenCV distortion).
  A point is inside a W x H image when -0.5 <= u < W - 0.5 and -0.5 <= v < H - 0.5
  (pixel centres at integer (u, v)), and falls into column floor(u + 0.5), row floor(v + 0.5).
* Points beyond :func:`artuga.geometry.camera.max_valid_radius`, where the distortion
  polynomial folds back, are dropped (``cv2.projectPoints`` would draw them, mirrored,
  inside the image).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from artuga.geometry.camera import max_valid_radius, pixels

MIN_DEPTH = 1e-3  # metres: points with camera z at or below this are behind the camera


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
    polynomial folds back.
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
    u, v = pixels(x, y, z, K, dist)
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


def pixel_box(uv: np.ndarray, width: int, height: int, min_size: float = 1.0) -> np.ndarray | None:
    """The box of projected points in the one box format (docs/formats.md#conventions), clipped to the image.

    uv: (N, 2) OpenCV pixel coordinates (pixel centres at integers) -> (4,) float xyxy in continuous
    coordinates (uv + 0.5), clipped to [0, width] x [0, height]; None when the clipped box is
    thinner than ``min_size`` pixels. E.g. the marker's box: the pad-top outline
    (``marker.marker_outline()``) through ``T_cam_pad`` and the camera's projector.
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2) + 0.5
    x0, y0 = np.clip(uv.min(0), 0, [width, height])
    x1, y1 = np.clip(uv.max(0), 0, [width, height])
    if x1 - x0 < min_size or y1 - y0 < min_size:
        return None
    return np.array([x0, y0, x1, y1])
