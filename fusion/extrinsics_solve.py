"""Solving the rig's extrinsics from per-view pad poses (``artuga calibrate extrinsics``).

T_visual_thermal is one PnP of every view's heaters (expressed in the visual frame through
the view's visual pad pose) against their thermal pixels; T_visual_lidar a Kabsch fit of
pad points in both frames, refined by a joint least squares of LiDAR point-to-plane
distances to the visual pad planes and the in-plane centres and axes. Views whose own
transform disagrees with the consensus are rejected and the solve is repeated
(:func:`solve_consensus`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from artuga.core.errors import DataError
from artuga.fusion.marker_pose import CameraFit, LidarFit, pad_top_plane
from artuga.geometry import marker
from artuga.geometry.camera import CameraModel
from artuga.geometry.se3 import apply, average_transforms, from_rvec, invert, kabsch, to_rvec, transform_error

MIN_VIEWS = 3
OUTLIER_ROT_DEG = 1.0
OUTLIER_TRANS_M = 0.05
OUTLIER = "outlier (its own transform disagrees with the consensus)"


@dataclass
class View:
    """One frame's measurements: the pad pose in each sensor (None when not measured, with the reason),
    the residuals under the solved extrinsics and whether the view was used per sensor."""

    frame: str
    visual: CameraFit | None = None
    thermal: CameraFit | None = None
    lidar: LidarFit | None = None
    reasons: dict[str, str] = field(default_factory=dict)
    residuals: dict[str, float] = field(default_factory=dict)
    used: dict[str, bool] = field(default_factory=dict)


def solve_thermal(views: list[View], thermal: CameraModel, T_vt0: np.ndarray) -> np.ndarray:
    """T_visual_thermal from every view's heaters: one PnP of the heater centres expressed in the visual
    frame (through each view's visual pad pose) against their thermal pixels."""
    obj = np.concatenate([apply(v.visual.T_cam_pad, v.thermal.object_points) for v in views])  # type: ignore[union-attr]
    img = np.concatenate([v.thermal.image_points for v in views])  # type: ignore[union-attr]
    rvec, tvec = to_rvec(invert(T_vt0))
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, thermal.K, np.asarray(thermal.dist, float), rvec.reshape(3, 1),
                                      tvec.reshape(3, 1),
                                      (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14))
    return invert(from_rvec(rvec, tvec))


def solve_lidar(views: list[View], T_vl0: np.ndarray | None = None) -> np.ndarray:
    """T_visual_lidar: Kabsch over pad points in both frames, refined by a joint least squares of
    LiDAR point-to-plane distances (to the visual pad-top planes) and in-plane pad points."""
    from scipy.optimize import least_squares

    grid = marker.pad_grid_points()
    A = np.concatenate([apply(v.visual.T_cam_pad, grid) for v in views])  # type: ignore[union-attr]
    B = np.concatenate([apply(v.lidar.T_lidar_pad, grid) for v in views])  # type: ignore[union-attr]
    T0 = kabsch(A, B) if T_vl0 is None else T_vl0
    planes = [pad_top_plane(v.visual.T_cam_pad) for v in views]  # type: ignore[union-attr]
    pts = [v.lidar.top_points[:: max(1, len(v.lidar.top_points) // 400)] for v in views]  # type: ignore[union-attr]
    sigma_plane, sigma_inplane = 0.02, 0.01
    # in-plane residuals: the pad grid in both frames, projected on the visual pad plane
    def residuals(x: np.ndarray) -> np.ndarray:
        T = from_rvec(x[:3], x[3:]) @ T0
        out = []
        for (n, h), p, v in zip(planes, pts, views, strict=True):
            out.append((apply(T, p) @ n - h) / sigma_plane / math.sqrt(len(p)))
            d = apply(T, apply(v.lidar.T_lidar_pad, grid)) - apply(v.visual.T_cam_pad, grid)  # type: ignore[union-attr]
            d -= np.outer(d @ n, n)
            out.append(d.ravel() / sigma_inplane / math.sqrt(len(grid)))
        return np.concatenate(out)

    res = least_squares(residuals, np.zeros(6), method="lm", xtol=1e-12, ftol=1e-12)
    return from_rvec(res.x[:3], res.x[3:]) @ T0


def _reject(views: list[View], per_view: list[np.ndarray], T: np.ndarray) -> list[bool]:
    """Keep views whose own transform is within OUTLIER_ROT_DEG / OUTLIER_TRANS_M (or 4 median
    deviations, if larger) of the consensus T."""
    errs = np.array([transform_error(Ti, T) for Ti in per_view])
    med = np.median(errs, axis=0)
    rot_lim = max(OUTLIER_ROT_DEG, 4 * med[0])
    tr_lim = max(OUTLIER_TRANS_M, 4 * med[1])
    return [bool(e[0] <= rot_lim and e[1] <= tr_lim) for e in errs]


def solve_consensus(views: list[View], sensor: str, solve, root: Path) -> tuple[np.ndarray, list[View]]:
    """Solve one extrinsic over the views measured for ``sensor``, drop the views whose own transform
    disagrees with the consensus, solve again; returns (T_visual_sensor, views used)."""
    used = [v for v in views if v.visual is not None and getattr(v, sensor) is not None]
    for v in used:
        if v.reasons.get(sensor) == OUTLIER:
            del v.reasons[sensor]
    if len(used) < MIN_VIEWS:
        raise DataError(f"only {len(used)} views usable for {sensor} (need {MIN_VIEWS})", root)

    def own(v: View) -> np.ndarray:
        pose = v.thermal.T_cam_pad if sensor == "thermal" else v.lidar.T_lidar_pad  # type: ignore[union-attr]
        return v.visual.T_cam_pad @ invert(pose)  # type: ignore[union-attr]

    per_view = [own(v) for v in used]
    T = solve(used, average_transforms(per_view))
    keep = _reject(used, per_view, T)
    for v, k in zip(used, keep, strict=True):
        if not k:
            v.reasons[sensor] = OUTLIER
    used = [v for v, k in zip(used, keep, strict=True) if k]
    if len(used) < MIN_VIEWS:
        raise DataError(f"only {len(used)} consistent {sensor} views (need {MIN_VIEWS})", root)
    return solve(used, T), used
