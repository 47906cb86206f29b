"""The simulated sensor rig: a downward-looking visual camera, a radiometric thermal
camera and a 64-beam spinning LiDAR, with small known offsets between them.

Defaults follow the paper's earlier work (Neves et al. 2023): a 45 degree visual
camera, a FLIR Boson-like 640x512 thermal camera with a 50 degree lens and an
Ouster OS1-64-like LiDAR (64 beams over 45 degrees x 1024 columns). The LiDAR is
mounted with its spin axis horizontal (along the camera x axis), so that its scan
circle passes under the drone and its 45 degree fan spans the camera's view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from artuga.geometry.calibration import Calibration
from artuga.geometry.camera import CameraModel
from artuga.geometry.se3 import mat3, rigid, rotation_xyz


def pinhole(width: int, height: int, hfov_deg: float, dist: list[float],
            principal_offset: tuple[float, float] = (0.0, 0.0)) -> CameraModel:
    """A camera with square pixels and the given horizontal field of view."""
    f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    cx = (width - 1) / 2.0 + principal_offset[0] * width / 720.0
    cy = (height - 1) / 2.0 + principal_offset[1] * width / 720.0
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    return CameraModel(width, height, K, np.asarray(dist, dtype=float))


# LiDAR axes expressed in the visual camera frame: lidar x (column 0 direction) looks
# along the camera's optical axis (down), lidar z (spin axis) is the camera's x axis.
R_CAMERA_FROM_LIDAR_MOUNT = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class LidarModel:
    """A spinning multi-beam LiDAR: beams evenly spread over ``vfov_deg``, ``columns`` per turn."""

    beams: int = 64
    columns: int = 1024
    vfov_deg: float = 45.0
    range_noise_m: float = 0.02
    dropout: float = 0.01
    max_range_m: float = 40.0
    min_range_m: float = 0.3

    def directions(self) -> np.ndarray:
        """(beams * columns, 3) unit ray directions in the LiDAR frame, beam-major."""
        elev = np.radians(np.linspace(-self.vfov_deg / 2, self.vfov_deg / 2, self.beams))
        azim = 2.0 * np.pi * np.arange(self.columns) / self.columns
        ce, se = np.cos(elev)[:, None], np.sin(elev)[:, None]
        d = np.stack([ce * np.cos(azim)[None], ce * np.sin(azim)[None], np.broadcast_to(se, (self.beams,
                                                                                             self.columns))], -1)
        return d.reshape(-1, 3)


@dataclass(frozen=True)
class Rig:
    """All sensors and their extrinsics, as written to calibration.yaml."""

    visual: CameraModel
    thermal: CameraModel
    T_visual_thermal: np.ndarray
    T_visual_lidar: np.ndarray
    lidar: LidarModel
    thermal_netd_k: float = 0.05  # noise-equivalent temperature difference (50 mK)

    def calibration(self) -> Calibration:
        return Calibration(self.visual, self.thermal, self.T_visual_lidar, self.T_visual_thermal)


def default_rig(visual_size: tuple[int, int] = (720, 540)) -> Rig:
    """The default rig; ``visual_size`` (W, H) keeps the 45 degree horizontal FOV."""
    w, h = visual_size
    visual = pinhole(w, h, 45.0, [-0.082, 0.031, 0.0006, -0.0004, 0.0], principal_offset=(3.2, -2.4))
    thermal = pinhole(640, 512, 50.0, [-0.121, 0.052, -0.0008, 0.0005, 0.0], principal_offset=(-4.0, 2.5))
    T_vt = rigid(rotation_xyz(0.6, -0.45, 0.8), [0.062, 0.012, -0.006])
    T_vl = rigid(mat3(rotation_xyz(-0.5, 0.7, 0.35), R_CAMERA_FROM_LIDAR_MOUNT), [-0.085, 0.018, 0.032])
    return Rig(visual, thermal, T_vt, T_vl, LidarModel())
