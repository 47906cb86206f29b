"""The rig and its file, calibration.yaml (docs/formats.md#calibration): cameras and the extrinsics.

Camera frames follow OpenCV (x right, y down, z forward). ``T_visual_lidar``
maps a point in the LiDAR frame into the visual camera frame;
``T_visual_thermal`` maps a point in the thermal camera frame into the visual
camera frame. All matrices are 4x4 row-major lists in the YAML file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from artuga.core.errors import DataError
from artuga.core.io import write_text_atomic
from artuga.geometry.camera import DIST_LENGTHS, CameraModel
from artuga.geometry.se3 import invert

ROTATION_TOL = 1e-4  # docs/formats.md#calibration: real files round to ~6 digits


@dataclass(frozen=True)
class Calibration:
    """The rig: visual and thermal cameras, LiDAR->visual and thermal->visual transforms (4x4)."""

    visual: CameraModel
    thermal: CameraModel | None
    T_visual_lidar: np.ndarray
    T_visual_thermal: np.ndarray | None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"visual": self.visual.to_dict()}
        if self.thermal is not None:
            out["thermal"] = self.thermal.to_dict()
        out["T_visual_lidar"] = _matrix_list(self.T_visual_lidar)
        if self.T_visual_thermal is not None:
            out["T_visual_thermal"] = _matrix_list(self.T_visual_thermal)
        return out

    def lidar_to_camera(self, camera: str = "visual") -> tuple[CameraModel, np.ndarray]:
        """(CameraModel, T (4, 4) camera <- LiDAR) of the visual or thermal camera.

        thermal: T_thermal_lidar = inv(T_visual_thermal) . T_visual_lidar. Raises ValueError
        for another name, or for thermal when the rig has no thermal camera.
        """
        if camera == "visual":
            return self.visual, np.asarray(self.T_visual_lidar, dtype=np.float64)
        if camera == "thermal":
            if self.thermal is None or self.T_visual_thermal is None:
                raise ValueError("the calibration describes no thermal camera")
            return self.thermal, invert(np.asarray(self.T_visual_thermal, dtype=np.float64)) @ self.T_visual_lidar
        raise ValueError(f"camera must be visual or thermal, got {camera!r}")

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None, width=120)

    def save(self, path: str | Path) -> None:
        """Write the YAML file atomically."""
        write_text_atomic(path, self.to_yaml())


def _matrix_list(m: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.asarray(m, dtype=float)]


def _matrix(value: Any, shape: tuple[int, ...], key: str, path: Path | None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{key} is not numeric", path) from exc
    if arr.shape != shape:
        raise DataError(f"{key} must have shape {list(shape)}, got {list(arr.shape)}", path)
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{key} has non-finite values", path)
    return arr


def validate_transform(T: np.ndarray, key: str, path: Path | None = None, tol: float = ROTATION_TOL) -> None:
    """Raise DataError naming ``key`` unless T is a 4x4 rigid transform.

    T: (4, 4). The rotation block must satisfy |R R^T - I| <= tol and
    |det R - 1| <= tol; the last row must be [0, 0, 0, 1].
    """
    R = T[:3, :3]
    if np.abs(R @ R.T - np.eye(3)).max() > tol or abs(np.linalg.det(R) - 1.0) > tol:
        raise DataError(f"{key}: rotation block is not a rotation (R R^T != I or det R != 1)", path)
    if np.abs(T[3] - np.array([0.0, 0.0, 0.0, 1.0])).max() > tol:
        raise DataError(f"{key}: last row must be [0, 0, 0, 1]", path)


def camera_from_dict(d: Any, key: str, path: Path | None = None) -> CameraModel:
    if not isinstance(d, dict):
        raise DataError(f"{key} must be a mapping with width, height, K, dist", path)
    for sub in ("width", "height", "K"):
        if sub not in d:
            raise DataError(f"{key}.{sub} is missing", path)
    try:
        width, height = int(d["width"]), int(d["height"])
    except (TypeError, ValueError) as exc:
        raise DataError(f"{key}.width/height must be integers", path) from exc
    if width <= 0 or height <= 0:
        raise DataError(f"{key}.width/height must be positive", path)
    K = _matrix(d["K"], (3, 3), f"{key}.K", path)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise DataError(f"{key}.K: focal lengths must be positive", path)
    if abs(K[2, 2] - 1.0) > 1e-9 or np.abs(K[2, :2]).max() > 1e-9 or abs(K[1, 0]) > 1e-9:
        raise DataError(f"{key}.K must be [[fx,s,cx],[0,fy,cy],[0,0,1]]", path)
    dist_raw = d.get("dist", [0.0] * 5)
    dist = np.asarray(dist_raw if dist_raw is not None else [0.0] * 5, dtype=float).ravel()
    if dist.size not in DIST_LENGTHS:
        raise DataError(f"{key}.dist must have 4, 5, 8, 12 or 14 coefficients, got {dist.size}", path)
    if not np.all(np.isfinite(dist)):
        raise DataError(f"{key}.dist has non-finite values", path)
    return CameraModel(width, height, K, dist)


def calibration_from_dict(d: Any, path: Path | None = None) -> Calibration:
    """Build and validate a Calibration from the parsed YAML mapping."""
    if not isinstance(d, dict):
        raise DataError("not a calibration mapping", path)
    if "visual" not in d:
        raise DataError("visual is missing", path)
    visual = camera_from_dict(d["visual"], "visual", path)
    thermal = camera_from_dict(d["thermal"], "thermal", path) if d.get("thermal") is not None else None
    if "T_visual_lidar" not in d:
        raise DataError("T_visual_lidar is missing", path)
    T_vl = _matrix(d["T_visual_lidar"], (4, 4), "T_visual_lidar", path)
    validate_transform(T_vl, "T_visual_lidar", path)
    T_vt = None
    if d.get("T_visual_thermal") is not None:
        T_vt = _matrix(d["T_visual_thermal"], (4, 4), "T_visual_thermal", path)
        validate_transform(T_vt, "T_visual_thermal", path)
    if thermal is not None and T_vt is None:
        raise DataError("T_visual_thermal is missing (a thermal camera is described)", path)
    return Calibration(visual, thermal, T_vl, T_vt)


def load_calibration(path: str | Path) -> Calibration:
    """Read and validate calibration.yaml; raise DataError naming the file and key."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise DataError("file not found", path) from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read ({exc})", path) from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise DataError(f"not valid YAML ({str(exc).splitlines()[0]})", path) from exc
    return calibration_from_dict(data, path)
