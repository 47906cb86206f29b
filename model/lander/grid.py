"""The lander's discretised world and the conversion from a detection to a state.

Frame: the pad frame of the simulator (x east, y north, z up, metres, origin at the pad
centre). The UAV keeps its heading, so its body axes stay aligned with the pad frame:
"forward" is +x, "left" is +y. The state is the UAV relative to the pad,
``(dx, dy, dz)`` in metres, with ``dz`` the altitude above the ground.

The grid (paper §II-B): x, y in [-6, 6] m, z in [0, 8] m at 1 m (0.5 and 0.25 selectable).
Both ends are cells (inclusive): 13 x 13 x 9 cells at 1 m, symmetric about the pad.
``z = 0`` is the ground: reaching it is a touch-down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from artuga.geometry.camera import project_points, undistort_points

XY_LIMIT_M = 6.0
Z_LIMIT_M = 8.0

# actions: one cell along an axis; heading kept, no ascend (paper §II-B)
ACTION_NAMES = ("forward", "backward", "left", "right", "descend")
ACTION_DELTAS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, -1]], dtype=np.int64)
DESCEND = 4

# camera axes in the body (= pad) frame for a level, downward-looking camera whose image
# x points east: OpenCV x right -> +x, y down -> -y, z forward (optical axis) -> -z
R_BODY_CAMERA_NADIR = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Grid:
    """A cubic grid of ``resolution`` metres over x, y in [-xy_limit, xy_limit], z in [0, z_limit]."""

    resolution: float = 1.0
    xy_limit: float = XY_LIMIT_M
    z_limit: float = Z_LIMIT_M

    def __post_init__(self) -> None:
        for name, value in (("xy_limit", self.xy_limit), ("z_limit", self.z_limit)):
            n = value / self.resolution
            if self.resolution <= 0 or abs(n - round(n)) > 1e-9 or n < 1:
                raise ValueError(f"{name} {value} m is not a whole number of {self.resolution} m cells")

    @property
    def n_xy(self) -> int:
        """Cells from the pad to one horizontal end (6 at 1 m)."""
        return int(round(self.xy_limit / self.resolution))

    @property
    def n_z(self) -> int:
        """Cells from the ground to the top (8 at 1 m)."""
        return int(round(self.z_limit / self.resolution))

    @property
    def low(self) -> np.ndarray:
        return np.array([-self.xy_limit, -self.xy_limit, 0.0], dtype=np.float32)

    @property
    def high(self) -> np.ndarray:
        return np.array([self.xy_limit, self.xy_limit, self.z_limit], dtype=np.float32)

    def longest_path(self) -> int:
        """Steps of the longest shortest path: from a top corner to the pad."""
        return 2 * self.n_xy + self.n_z

    def default_max_steps(self) -> int:
        """The episode step limit: 5 x the longest shortest path (100 at 1 m, 400 at 0.25 m)."""
        return 5 * self.longest_path()

    def metres(self, cell: np.ndarray) -> np.ndarray:
        """(..., 3) int cells -> (..., 3) float metres."""
        return np.asarray(cell, dtype=np.float64) * self.resolution

    def snap(self, state_m: np.ndarray) -> np.ndarray:
        """(..., 3) metres -> (..., 3) int cells: nearest cell, clipped into the grid.

        Clipping keeps a UAV seen just outside the volume on its border cell; an altitude
        below one cell snaps to the first cell above the ground, never to the ground
        itself (touch-down is a physical event, not an observation).
        """
        cell = np.rint(np.asarray(state_m, dtype=np.float64) / self.resolution).astype(np.int64)
        cell[..., :2] = np.clip(cell[..., :2], -self.n_xy, self.n_xy)
        cell[..., 2] = np.clip(cell[..., 2], 1, self.n_z)
        return cell

    def inside(self, cell: np.ndarray) -> np.ndarray:
        """(..., 3) cells -> (...) bool: horizontally inside the grid."""
        cell = np.asarray(cell)
        return (np.abs(cell[..., 0]) <= self.n_xy) & (np.abs(cell[..., 1]) <= self.n_xy)

    def to_dict(self) -> dict[str, float]:
        return {"resolution": float(self.resolution), "xy_limit": float(self.xy_limit),
                "z_limit": float(self.z_limit)}


def box_centre(xyxy: np.ndarray) -> np.ndarray:
    """(..., 4) xyxy boxes -> (..., 2) centres ``((xmin + xmax) / 2, (ymin + ymax) / 2)``.

    The paper prints ``(xmax - xmin) / 2`` (half the width): an erratum.
    """
    xyxy = np.asarray(xyxy, dtype=np.float64)
    return np.stack([(xyxy[..., 0] + xyxy[..., 2]) / 2.0, (xyxy[..., 1] + xyxy[..., 3]) / 2.0], -1)


def pixel_to_state(uv: np.ndarray, altitude_m: np.ndarray, K: np.ndarray, dist: np.ndarray | None = None,
                   R_body_camera: np.ndarray = R_BODY_CAMERA_NADIR) -> np.ndarray:
    """Pixel of the pad centre + altitude -> state (dx, dy, dz) of the UAV relative to the pad.

    uv: (N, 2) continuous pixel coordinates (docs/formats.md#conventions: the centre of pixel
    column c is c + 0.5); altitude_m: (N,) above the ground; K: (3, 3); dist: OpenCV
    coefficients or None; R_body_camera: (3, 3) camera axes in the body frame.
    Returns (N, 3) metres. The ray through the pixel (distortion undone) is intersected
    with the ground plane ``altitude_m`` below the camera.
    """
    uv = np.atleast_2d(np.asarray(uv, dtype=np.float64))
    alt = np.broadcast_to(np.asarray(altitude_m, dtype=np.float64), (len(uv),))
    n = undistort_points(uv - 0.5, K, dist)  # continuous coordinates -> OpenCV's pixel-centre convention
    rays = np.concatenate([n, np.ones((len(n), 1))], 1) @ np.asarray(R_body_camera, float).T
    down = -rays[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(down > 1e-9, alt / down, np.nan)
    pad_from_uav = rays * scale[:, None]
    return np.stack([-pad_from_uav[:, 0], -pad_from_uav[:, 1], alt], -1)


def state_to_pixel(state_m: np.ndarray, K: np.ndarray, R_body_camera: np.ndarray = R_BODY_CAMERA_NADIR) -> np.ndarray:
    """The inverse of :func:`pixel_to_state` without distortion: (N, 3) states -> (N, 2) pixels (continuous),
    through the geometry core's projector."""
    s = np.atleast_2d(np.asarray(state_m, dtype=np.float64))
    pad_from_uav = np.stack([-s[:, 0], -s[:, 1], -s[:, 2]], -1)
    cam = pad_from_uav @ np.asarray(R_body_camera, float)  # body -> camera: R^T p
    return project_points(cam, K) + 0.5
