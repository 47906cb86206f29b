"""The ArTuga pad's pose as a sensor measures it: the results the three marker detectors return.

A detector (:mod:`~artuga.fusion.marker_visual`, :mod:`~artuga.fusion.marker_thermal`,
:mod:`~artuga.fusion.marker_lidar`) returns ``(fit, reason)``: a :class:`CameraFit` or
:class:`LidarFit`, or None with a one-line reason. Poses are ``T_sensor_pad`` (4, 4): the
pad frame of :mod:`artuga.geometry.marker` (origin at the pad centre on the ground, z up)
into the sensor frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from artuga.geometry import marker
from artuga.geometry.camera import CameraModel
from artuga.geometry.se3 import apply, from_rvec, rigid

PNP_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)


@dataclass
class CameraFit:
    """Pad pose in a camera: T_cam_pad (4, 4), the observed pixels (N, 2) of object points (N, 3)
    in the pad frame, and the RMS reprojection error (px) of the fit."""

    T_cam_pad: np.ndarray
    image_points: np.ndarray
    object_points: np.ndarray
    rms_px: float


@dataclass
class LidarFit:
    """Pad pose in the LiDAR frame T_lidar_pad (4, 4), the pad-top returns (M, 3) used for it, their
    RMS distance to the fitted plane (m) and their number."""

    T_lidar_pad: np.ndarray
    top_points: np.ndarray
    plane_rms_m: float
    n_points: int


def pad_top_plane(T_sensor_pad: np.ndarray) -> tuple[np.ndarray, float]:
    """The pad-top plane n . p = h in the sensor frame: n (3,) the pad's up axis, h (m)."""
    n = T_sensor_pad[:3, 2]
    return n, float(n @ apply(T_sensor_pad, np.array([[0, 0, marker.PAD_HEIGHT]]))[0])


def reprojection_rms(cam: CameraModel, T_cam_pad: np.ndarray, obj: np.ndarray, img: np.ndarray) -> float:
    """RMS (px) between the pixels (N, 2) and the object points (N, 3, pad frame) projected through T_cam_pad."""
    return float(np.sqrt(np.mean(np.sum((cam.project(apply(T_cam_pad, obj)) - img) ** 2, 1))))


def solve_camera_pose(obj: np.ndarray, img: np.ndarray, cam: CameraModel) -> CameraFit | None:
    """Planar PnP (IPPE, both solutions tried) refined by Levenberg-Marquardt; the pad must face the camera.

    obj: (N, 3) pad-frame points on one plane z = const (N >= 4); img: (N, 2) their pixels.
    Returns the solution with the smaller reprojection error, or None.
    """
    obj = np.asarray(obj, np.float64).reshape(-1, 3)
    img = np.asarray(img, np.float64).reshape(-1, 2)
    dist = np.asarray(cam.dist, float)
    best: CameraFit | None = None
    z0 = float(obj[0, 2])  # IPPE wants the plane z = 0: solve for the pad-top frame, shift back
    flat = obj - [0.0, 0.0, z0]
    ok, rvecs, tvecs, _ = cv2.solvePnPGeneric(flat, img, cam.K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    for rvec, tvec in zip(rvecs, tvecs, strict=True):
        rvec, tvec = cv2.solvePnPRefineLM(flat, img, cam.K, dist, rvec.copy(), tvec.copy(), PNP_CRITERIA)
        T = from_rvec(rvec, tvec) @ rigid(np.eye(3), [0.0, 0.0, -z0])
        pad_up = T[:3, 2]
        if float(pad_up @ (-T[:3, 3])) <= 0 or T[2, 3] <= 0:  # pad seen from below, or behind the camera
            continue
        rms = reprojection_rms(cam, T, obj, img)
        if best is None or rms < best.rms_px:
            best = CameraFit(T, img, obj, rms)
    return best
