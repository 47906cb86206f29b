"""Camera intrinsics from chessboard (or ChArUco) views, with sub-pixel corners.

Each image is read as grey; the chessboard's inner corners are found with
``cv2.findChessboardCorners`` (adaptive threshold, image normalisation, fast
check) and refined with ``cv2.cornerSubPix`` (11x11 window, 30 iterations or
1e-4 px). A ChArUco board is detected with ``cv2.aruco.CharucoDetector``.
Views that cannot be used are dropped with a reason: unreadable image, a size
different from the first readable view, board not found, too few ChArUco
corners. ``cv2.calibrateCamera`` then solves K and the distortion (k1 k2 p1 p2
k3 by default); the per-view error is the RMS reprojection error of that view's
corners, the overall RMS the one OpenCV returns (over all corners).

camera.yaml (the camera part of calibration.yaml, docs/formats.md#calibration, plus a report)::

    width: 640
    height: 480
    K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
    dist: [k1, k2, p1, p2, k3]
    rms_px: 0.409
    board: {type: chessboard, inner_corners: [9, 6], square_m: 0.025}
    views: [{image: left01.jpg, error_px: 0.31}, ...]
    dropped: [{image: left10.jpg, reason: chessboard not found}]

Its ``width, height, K, dist`` block can be pasted as ``visual:`` or
``thermal:`` of a calibration.yaml; :func:`load_camera` reads it back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from artuga.core.errors import DataError
from artuga.core.io import write_text_atomic
from artuga.fusion.options import IntrinsicsConfig
from artuga.geometry.calibration import camera_from_dict
from artuga.geometry.camera import CameraModel, project_points
from artuga.geometry.se3 import apply, from_rvec

SUBPIX_WINDOW = (11, 11)
SUBPIX_CRITERIA = (3, 30, 1e-4)  # cv2.TERM_CRITERIA_EPS | MAX_ITER, 30 iterations, 1e-4 px


@dataclass
class IntrinsicsResult:
    """Solved camera, overall RMS (px), per-view errors and the dropped views with their reasons."""

    camera: CameraModel
    rms_px: float
    views: list[dict[str, Any]] = field(default_factory=list)
    dropped: list[dict[str, str]] = field(default_factory=list)
    board: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        out = self.camera.to_dict()
        out["rms_px"] = float(self.rms_px)
        out["board"] = self.board
        out["views"] = self.views
        out["dropped"] = self.dropped
        return out

    def save(self, path: str | Path) -> None:
        head = ("# camera.yaml: width/height/K/dist are the camera block of calibration.yaml "
                "(docs/formats.md#calibration)\n")
        body = yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None, width=120)
        write_text_atomic(path, head + body)


def board_points(cols: int, rows: int, square: float) -> np.ndarray:
    """Inner-corner coordinates of a chessboard in its own plane (z = 0). -> (cols*rows, 3) float32"""
    grid = np.zeros((rows * cols, 3), np.float32)
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    return grid


def find_chessboard(gray: np.ndarray, cols: int, rows: int) -> np.ndarray | None:
    """Sub-pixel inner corners of a cols x rows chessboard, or None. -> (cols*rows, 1, 2) float32"""
    import cv2

    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    found, corners = cv2.findChessboardCorners(gray, (cols, rows), flags=flags)
    if not found:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, SUBPIX_CRITERIA[1], SUBPIX_CRITERIA[2])
    return cv2.cornerSubPix(gray, corners, SUBPIX_WINDOW, (-1, -1), criteria)


def calibrate_intrinsics(images: list[Path], cols: int, rows: int, square: float,
                         fix_aspect: bool = IntrinsicsConfig.fix_aspect, charuco: dict[str, Any] | None = None,
                         model: str = IntrinsicsConfig.model) -> IntrinsicsResult:
    """Calibrate one camera from board views.

    images: paths; cols x rows: inner corners (chessboard) or squares (ChArUco);
    square: square side (m); charuco: {"marker": m, "dictionary": "DICT_4X4_50"} for ChArUco;
    model: k5 (k1 k2 p1 p2 k3), k4 (k3 fixed at 0) or rational (8 coefficients).
    """
    import cv2

    if not images:
        raise DataError("no images match")
    object_points: list[np.ndarray] = []
    image_points: list[np.ndarray] = []
    names: list[str] = []
    dropped: list[dict[str, str]] = []
    size: tuple[int, int] | None = None
    detector = None
    board = None
    if charuco is not None:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, charuco["dictionary"]))
        board = cv2.aruco.CharucoBoard((cols, rows), square, charuco["marker"], dictionary)
        detector = cv2.aruco.CharucoDetector(board)
    grid = board_points(cols, rows, square)
    for path in images:
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            dropped.append({"image": path.name, "reason": "cannot be read as an image"})
            continue
        if size is None:
            size = (gray.shape[1], gray.shape[0])
        elif (gray.shape[1], gray.shape[0]) != size:
            reason = f"size {gray.shape[1]}x{gray.shape[0]} differs from {size[0]}x{size[1]}"
            dropped.append({"image": path.name, "reason": reason})
            continue
        if detector is not None and board is not None:
            ch_corners, ch_ids, _, _ = detector.detectBoard(gray)
            if ch_ids is None or len(ch_ids) < 6:
                n = 0 if ch_ids is None else len(ch_ids)
                dropped.append({"image": path.name, "reason": f"only {n} ChArUco corners found (need 6)"})
                continue
            obj, img = board.matchImagePoints(ch_corners, ch_ids)
            object_points.append(obj.astype(np.float32))
            image_points.append(img.astype(np.float32))
        else:
            corners = find_chessboard(gray, cols, rows)
            if corners is None:
                dropped.append({"image": path.name, "reason": f"{cols}x{rows} chessboard not found"})
                continue
            object_points.append(grid)
            image_points.append(corners)
        names.append(path.name)
    if size is None:
        raise DataError("none of the images can be read", images[0].parent)
    if len(names) < 3:
        raise DataError(f"only {len(names)} usable views (need 3): "
                        + "; ".join(f"{d['image']}: {d['reason']}" for d in dropped), images[0].parent)
    flags = 0
    K0 = None
    if fix_aspect:
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
        K0 = np.eye(3)
    if model == "k4":
        flags |= cv2.CALIB_FIX_K3
    elif model == "rational":
        flags |= cv2.CALIB_RATIONAL_MODEL
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(object_points, image_points, size, K0, None, flags=flags)
    views = []
    for name, obj, img, rv, tv in zip(names, object_points, image_points, rvecs, tvecs, strict=True):
        proj = project_points(apply(from_rvec(rv, tv), obj), K, dist)
        err = float(np.sqrt(np.mean(np.sum((proj - img.reshape(-1, 2)) ** 2, axis=1))))
        views.append({"image": name, "error_px": round(err, 5), "corners": int(len(obj))})
    dist = np.asarray(dist, dtype=float).ravel()
    if model != "rational":
        dist = dist[:5]
    camera = CameraModel(size[0], size[1], np.asarray(K, dtype=float), dist)
    board_info: dict[str, Any] = {"type": "charuco" if charuco else "chessboard",
                                  "inner_corners" if charuco is None else "squares": [cols, rows],
                                  "square_m": float(square)}
    if charuco:
        board_info.update({"marker_m": float(charuco["marker"]), "dictionary": charuco["dictionary"]})
    return IntrinsicsResult(camera, float(rms), views, dropped, board_info)


def load_camera(path: str | Path) -> CameraModel:
    """Read a camera.yaml written by ``artuga calibrate intrinsics`` (or any width/height/K/dist mapping)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise DataError("file not found", path) from exc
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise DataError(f"cannot read ({str(exc).splitlines()[0]})", path) from exc
    return camera_from_dict(data, "camera", path)
