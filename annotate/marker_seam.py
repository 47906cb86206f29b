"""The one seam between annotation and the ArTuga marker definition and its detectors.

Today the marker lives in ``artuga.datasets.synth.marker`` and the detectors in
``artuga.fusion.extrinsics`` (issue 11 moves them to ``artuga.geometry``): everything
annotate needs from them comes through this module, so repointing is this file only.
Nothing here defines a marker constant; the names are the owners' own.

Poses are (4, 4) ``T_cam_pad`` (pad frame: origin at the pad centre on the ground, x east,
y north, z up; the pad top is z = PAD_HEIGHT).
"""

from __future__ import annotations

import cv2
import numpy as np
from artuga.datasets.synth import marker
from artuga.datasets.synth.generate import POSITIVE_MIN_FRACTION
from artuga.fusion.calibration import CameraModel
from artuga.fusion.extrinsics import (
    HIGH_INTENSITY,
    CameraFit,
    LidarFit,
    apply,
    aruco_object_points,
    detect_thermal,
    detect_visual,
    fit_lidar,
    heater_object_points,
    invert,
    order_heaters,
    project,
    rigid,
    solve_camera_pose,
)

PAD_SIZE = marker.PAD_SIZE
PAD_HEIGHT = marker.PAD_HEIGHT
HEATER_SIZE = marker.HEATER_SIZE
MARKER_IDS = marker.MARKER_IDS
OUTER_ID, INNER_ID = marker.OUTER_ID, marker.INNER_ID
MIN_VISIBLE_FRACTION = POSITIVE_MIN_FRACTION  # the labelling rule of docs/synth.md#flight-poses-and-labels

__all__ = ["HEATER_SIZE", "HIGH_INTENSITY", "INNER_ID", "MARKER_IDS", "MIN_VISIBLE_FRACTION", "OUTER_ID",
           "PAD_HEIGHT", "PAD_SIZE", "CameraFit", "LidarFit", "apply", "detect_thermal", "fit_lidar",
           "heater_object_points", "high_map", "invert", "order_heaters", "pad_corners", "pad_outline",
           "pad_texel_coords", "project", "rigid", "visual_pose"]


def pad_outline(per_edge: int = 16) -> np.ndarray:
    """(4 * per_edge, 3) points along the edge of the pad top (the whole marker), pad frame."""
    return marker.marker_outline(per_edge=per_edge)


def pad_corners() -> np.ndarray:
    """(4, 3) corners of the pad top, pad frame."""
    return marker.marker_outline(per_edge=1)


def pad_texel_coords(x: np.ndarray, y: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Pad coordinates (m) -> (col, row) texel coordinates of a ``size``-texel pad texture."""
    return marker.pad_texel_coords(x, y, size)


def high_map(size: int = 512) -> np.ndarray:
    """(size, size) float32 map of the pad top's retro-reflective area (1 where LiDAR returns are high)."""
    return (marker.marker_textures(size).refl[0] > 1.0).astype(np.float32)


def _aruco_corners(grey: np.ndarray) -> dict[int, np.ndarray]:
    """(4, 2) corners per marker id of the pad found in ``grey`` (a marker may touch the image border).

    OpenCV drops a candidate nested in another: when only the inner id is found, it is blanked
    and the image searched again (as the calibration detector does).
    """
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.minDistanceToBorder = 0
    detector = cv2.aruco.ArucoDetector(marker.aruco_dictionary(), params)

    def detect(img: np.ndarray) -> dict[int, list[np.ndarray]]:
        corners, ids, _ = detector.detectMarkers(img)
        out: dict[int, list[np.ndarray]] = {}
        for c, i in zip(corners, [] if ids is None else ids.ravel(), strict=False):
            if int(i) in MARKER_IDS:
                out.setdefault(int(i), []).append(c.reshape(4, 2))
        return out

    found = detect(grey)
    if OUTER_ID not in found and len(found.get(INNER_ID, [])) == 1:
        quad = found[INNER_ID][0]
        c = quad.mean(0)
        blank = grey.copy()
        cv2.fillConvexPoly(blank, np.round(c + 1.6 * (quad - c)).astype(np.int32), 255)
        found.update({k: v for k, v in detect(blank).items() if k == OUTER_ID})
    return {k: v[0] for k, v in found.items() if len(v) == 1}  # an id seen twice is not trusted


def visual_pose(image: np.ndarray, cam: CameraModel) -> tuple[CameraFit | None, tuple[int, ...], str]:
    """Pad pose in the visual camera from the marker's ArUco ids: (fit, ids it rests on, reason when None).

    The calibration detector (outer id, edge-refined) first; else the ids found by a search that
    also takes markers touching the image border, and the inner marker alone (four corners: a
    looser pose, enough for a box).
    """
    fit, _ = detect_visual(image, cam)
    if fit is not None:
        return fit, (OUTER_ID,), ""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    corners = _aruco_corners(grey)
    if not corners:
        return None, (), "no ArUco marker of the pad in the visual image"
    table = aruco_object_points()
    ids = tuple(sorted(corners))
    fit = solve_camera_pose(np.concatenate([table[i] for i in ids]), np.concatenate([corners[i] for i in ids]), cam)
    if fit is None:
        return None, (), f"visual PnP on ArUco ids {ids} failed"
    return fit, ids, ""
