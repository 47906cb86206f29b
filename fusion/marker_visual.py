"""The ArTuga marker in a visual image: ArUco ids and corners, and the pad pose from them.

:func:`detect_aruco` finds the marker's ArUco ids (OUTER_ID, INNER_ID of
:mod:`artuga.geometry.marker`) with sub-pixel corners; :func:`detect_visual` turns them
into the pad pose (``cv2.solvePnP``: IPPE, then Levenberg-Marquardt) and re-measures it
from the straight edges of the marker's squares (:func:`refine_visual_edges`), which
are free of the inward bias of ArUco corner refinement.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from artuga.fusion.marker_pose import CameraFit, solve_camera_pose
from artuga.geometry import marker
from artuga.geometry.camera import CameraModel
from artuga.geometry.se3 import apply


def to_grey(image: np.ndarray) -> np.ndarray:
    """(H, W) or (H, W, 3) BGR uint8 -> (H, W) uint8 grey."""
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def aruco_detector(at_border: bool = False) -> cv2.aruco.ArucoDetector:
    """OpenCV's ArUco detector for the marker's dictionary, with sub-pixel corner refinement.

    at_border: also accept a marker touching the image border (OpenCV keeps 3 px away by default).
    """
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 4
    params.cornerRefinementMinAccuracy = 0.01
    params.cornerRefinementMaxIterations = 60
    if at_border:
        params.minDistanceToBorder = 0
    return cv2.aruco.ArucoDetector(marker.aruco_dictionary(), params)


def detect_aruco(image: np.ndarray, at_border: bool = False) -> dict[int, np.ndarray]:
    """The ArTuga marker's ArUco ids found in a visual image: id -> (4, 2) float32 corners.

    image: (H, W) grey or (H, W, 3) BGR uint8. Corners are OpenCV pixel coordinates
    (pixel centres at integers), in OpenCV's order (TL, TR, BR, BL of the marker image),
    matching :func:`artuga.geometry.marker.aruco_object_points`. Only ids of the marker
    (OUTER_ID, INNER_ID) are returned, each at most once. OpenCV drops a candidate nested
    in another, so when only the inner marker is found it is blanked and the outer one
    looked for again. at_border: accept markers that touch the image border (see :func:`aruco_detector`).
    """
    grey = to_grey(image)
    detector = aruco_detector(at_border)
    corners, ids, _ = detector.detectMarkers(grey)
    found: dict[int, np.ndarray] = {}
    for c, i in zip(corners, [] if ids is None else ids.ravel(), strict=False):
        if int(i) in marker.MARKER_IDS and int(i) not in found:
            found[int(i)] = c.reshape(4, 2)
    if marker.OUTER_ID not in found and marker.INNER_ID in found:
        quad = found[marker.INNER_ID]
        c = quad.mean(0)
        blank = grey.copy()
        cv2.fillConvexPoly(blank, np.round(c + 1.6 * (quad - c)).astype(np.int32), 255)
        corners2, ids2, _ = detector.detectMarkers(blank)
        for c2, i2 in zip(corners2, [] if ids2 is None else ids2.ravel(), strict=False):
            if int(i2) == marker.OUTER_ID:
                found[marker.OUTER_ID] = c2.reshape(4, 2)
    return found


def detect_visual(image: np.ndarray, cam: CameraModel) -> tuple[CameraFit | None, str]:
    """Pad pose in the visual camera from the ArUco corners of OUTER_ID (and INNER_ID), refined on
    the pad's edges. image: (H, W) grey or (H, W, 3) BGR. Returns (fit, "") or (None, reason)."""
    grey = to_grey(image)
    found = detect_aruco(grey)
    if marker.OUTER_ID not in found:
        return None, f"ArUco id {marker.OUTER_ID} not found in the visual image"
    table = marker.aruco_object_points()
    ids = list(found)
    fit = solve_camera_pose(np.concatenate([table[i] for i in ids]), np.concatenate([found[i] for i in ids]), cam)
    if fit is None:
        return None, "visual PnP failed"
    refined = refine_visual_edges(grey, cam, fit)
    return (refined if refined is not None else fit), ""


# squares on the pad top whose edges the visual refinement measures: half-size (m), and whether the
# region next to the pad's heaters must be skipped
EDGE_SQUARES = ((marker.BIG_SIZE / 2, False), (marker.FIELD_SIZE / 2, True),
                (marker.FIELD_SIZE / 2 + marker.RING_WIDTH, True))
EDGE_HALF_WIDTH = 0.025  # m, profile length each side of an edge


def _edge_points(lin: np.ndarray, cam: CameraModel, T: np.ndarray, half: float, skip_heaters: bool,
                 side: int) -> np.ndarray:
    """Sub-pixel image points (M, 2) on one edge of the pad-top square of half-size ``half``.

    side 0..3: +x, +y, -x, -y. Each point is the 50 % crossing (in linear intensity) of a
    profile across the edge, sampled along the projected pad-plane normal of the edge.
    """
    ang = side * math.pi / 2
    out_dir = np.array([math.cos(ang), math.sin(ang)])
    along = np.array([-out_dir[1], out_dir[0]])
    s = np.linspace(-0.85 * half, 0.85 * half, 28)
    base = half * out_dir[None] + s[:, None] * along[None]
    if skip_heaters:
        hc = marker.heater_centres()
        far = np.min(np.linalg.norm(base[:, None] - hc[None], axis=2), axis=1) > 0.075
        base = base[far]
    if len(base) == 0:
        return np.zeros((0, 2))
    offs = np.linspace(-EDGE_HALF_WIDTH, EDGE_HALF_WIDTH, 41)
    pts2 = base[:, None, :] + offs[None, :, None] * out_dir[None, None]
    pts3 = np.concatenate([pts2.reshape(-1, 2), np.full((pts2.shape[0] * pts2.shape[1], 1), marker.PAD_HEIGHT)], 1)
    uv = cam.project(apply(T, pts3)).reshape(len(base), len(offs), 2)
    prof = cv2.remap(lin, uv[..., 0].astype(np.float32), uv[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)
    found = []
    for k in range(len(base)):
        p = prof[k].astype(np.float64)
        if (p < 0).any():
            continue
        a, b = p[:6].mean(), p[-6:].mean()
        if abs(b - a) < 0.04 * max(a, b, 1e-6) or abs(b - a) < 0.01:
            continue
        mid = 0.5 * (a + b)
        sgn = np.sign(b - a)
        above = sgn * (p - mid) > 0
        idx = np.flatnonzero(above[1:] != above[:-1])
        if len(idx) != 1:
            continue
        i = int(idx[0])
        f = (mid - p[i]) / (p[i + 1] - p[i])
        t = offs[i] + f * (offs[i + 1] - offs[i])
        q = base[k] + t * out_dir
        found.append(cam.project(apply(T, np.array([[q[0], q[1], marker.PAD_HEIGHT]])))[0])
    return np.array(found).reshape(-1, 2)


def refine_visual_edges(grey: np.ndarray, cam: CameraModel, fit: CameraFit, iterations: int = 2) -> CameraFit | None:
    """Re-measure the pad pose from straight edges instead of the ArUco corners.

    For each square of EDGE_SQUARES (the marker's black border, the white field, the ring), edge
    points are found at sub-pixel precision (50 % crossings in linear intensity, the display gamma
    undone), undistorted, fitted with lines; adjacent lines meet in the corners used by the PnP.
    ArUco corner refinement (cornerSubPix on an L-corner) is biased inwards by up to a pixel.
    """
    lin = (grey.astype(np.float32) / 235.0) ** 2
    T = fit.T_cam_pad
    best = None
    for _ in range(iterations):
        obj, img = [], []
        for half, skip in EDGE_SQUARES:
            lines = []
            for side in range(4):
                pts = _edge_points(lin, cam, T, half, skip, side)
                if len(pts) < 6:
                    break
                nrm = cam.undistort(pts)
                c = nrm.mean(0)
                _, _, vt = np.linalg.svd(nrm - c)
                resid = (nrm - c) @ vt[1]
                keep = np.abs(resid) < 3 * max(np.std(resid), 1e-5)
                c = nrm[keep].mean(0)
                _, _, vt = np.linalg.svd(nrm[keep] - c)
                lines.append((c, vt[0], vt[1]))
            if len(lines) < 4:
                continue
            for side in range(4):  # corner between side and side+1: (+x,+y), (-x,+y), (-x,-y), (+x,-y)
                (c1, _, n1), (c2, _, n2) = lines[side], lines[(side + 1) % 4]
                A = np.stack([n1, n2])
                corner_n = np.linalg.solve(A, np.array([n1 @ c1, n2 @ c2]))
                sx = 1 if side in (0, 3) else -1
                sy = 1 if side in (0, 1) else -1
                obj.append([sx * half, sy * half, marker.PAD_HEIGHT])
                img.append(corner_n)
        if len(obj) < 8:
            return best
        obj_a = np.array(obj)
        uv = cam.project(np.concatenate([np.array(img), np.ones((len(img), 1))], 1))
        new = solve_camera_pose(obj_a, uv, cam)
        while new is not None and len(obj_a) > 8:  # drop corners that disagree (a shadow, a glint on an edge)
            err = np.linalg.norm(cam.project(apply(new.T_cam_pad, obj_a)) - uv, axis=1)
            worst = int(np.argmax(err))
            if err[worst] <= max(0.4, 4.0 * float(np.median(err))):
                break
            keep = np.arange(len(obj_a)) != worst
            obj_a, uv = obj_a[keep], uv[keep]
            new = solve_camera_pose(obj_a, uv, cam)
        if new is None:
            return best
        best, T = new, new.T_cam_pad
    return best
