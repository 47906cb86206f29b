"""Rigid transforms in SE(3) as 4x4 homogeneous matrices (docs/formats.md#conventions).

``T_a_b`` maps a point expressed in frame ``b`` to frame ``a``: ``p_a = T_a_b @ p_b``; so
``T_a_c = compose(T_a_b, T_b_c)`` and ``invert(T_a_b) = T_b_a``. Rotation vectors are
OpenCV's (axis * angle, radians; ``cv2.Rodrigues``).
"""

from __future__ import annotations

import math

import numpy as np


def mat3(a: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``a @ M`` for rows a (N, 3) or (3,) and M (3, 3) -> same shape as a, in a's dtype; M (3,) -> (N,).

    Summed in a fixed order with plain multiplies and adds, so the bytes are the same on every
    CPU: ``@`` goes to BLAS, whose kernels (chosen per CPU: Zen, SkylakeX, Haswell...) fuse and
    order the products differently and moved the synthetic clouds by float32 ulps between machines.
    Column by column on contiguous coordinates: 2.5x BLAS's time, 6x faster than broadcasting.
    """
    M = np.asarray(M, a.dtype)
    if a.ndim == 1:
        return mat3(a[None], M)[0]
    x, y, z = np.ascontiguousarray(a.T)
    if M.ndim == 1:
        return x * M[0] + y * M[1] + z * M[2]
    out = np.empty(a.shape, a.dtype)
    for j in range(3):
        out[:, j] = x * M[0, j] + y * M[1, j] + z * M[2, j]
    return out


def rigid(R: np.ndarray, t: np.ndarray | list[float]) -> np.ndarray:
    """(4, 4) transform from a (3, 3) rotation and a (3,) translation."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float).ravel()
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a (4, 4) rigid transform (R^T, -R^T t), exact for a rotation block."""
    R, t = T[:3, :3], T[:3, 3]
    return rigid(R.T, -R.T @ t)


def compose(*Ts: np.ndarray) -> np.ndarray:
    """Product T_1 @ T_2 @ ... of (4, 4) transforms: ``compose(T_a_b, T_b_c) = T_a_c``."""
    out = np.eye(4)
    for T in Ts:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points mapped by the transform. T: (4, 4); pts: (N, 3) -> (N, 3) float64."""
    T = np.asarray(T, dtype=np.float64)
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    return pts @ T[:3, :3].T + T[:3, 3]


def from_rvec(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """(4, 4) transform from an OpenCV rotation vector (3,) and translation (3,)."""
    import cv2

    return rigid(cv2.Rodrigues(np.asarray(rvec, float).reshape(3))[0], tvec)


def to_rvec(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rvec (3,), tvec (3,)) of a (4, 4) transform, as cv2.solvePnP takes and returns them."""
    import cv2

    return cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3].copy()


def rotation_xyz(rx_deg: float, ry_deg: float, rz_deg: float) -> np.ndarray:
    """(3, 3) rotation Rz @ Ry @ Rx from angles in degrees."""
    rx, ry, rz = (math.radians(v) for v in (rx_deg, ry_deg, rz_deg))
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return mat3(mat3(Rz, Ry), Rx)


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle (deg) of the (3, 3) rotation R."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


def transform_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(rotation error deg, translation error m) between two (4, 4) transforms."""
    return rotation_angle_deg(T_est[:3, :3].T @ T_true[:3, :3]), float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))


def kabsch(A: np.ndarray, B: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """(4, 4) rigid T minimizing sum w |T(B) - A|^2; A, B: (N, 3) corresponding points, w: (N,)."""
    w = np.ones(len(A)) if w is None else np.asarray(w, float)
    w = w / w.sum()
    ca, cb = w @ A, w @ B
    H = ((B - cb) * w[:, None]).T @ (A - ca)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return rigid(R, ca - R @ cb)


def average_transforms(Ts: list[np.ndarray]) -> np.ndarray:
    """Chordal mean rotation (SVD projection of the summed (3, 3) blocks) and mean translation."""
    M = sum(T[:3, :3] for T in Ts)
    U, _, Vt = np.linalg.svd(M)
    R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    return rigid(R, np.mean([T[:3, 3] for T in Ts], axis=0))
