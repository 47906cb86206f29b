"""Extrinsic calibration of the rig from views of the ArTuga pad (``artuga calibrate extrinsics``).

The target is the ArTuga landing pad (datasets/synth/marker.py): a PAD_SIZE square
raised PAD_HEIGHT above the ground, whose top carries the nested ArUco marker
(DICT_5X5_50 ids 0 and 3, printed on white retro-reflective sheeting inside a grey
retro-reflective ring) and five heated elements (four in the ring corners, a fifth
in the middle of the +x edge). Pad frame: origin at the pad centre on the ground,
x east, y north, z up; the pad top is the plane z = PAD_HEIGHT.

Per view the pad pose is measured in each sensor:

- visual: the ArUco corners (sub-pixel) -> ``cv2.solvePnP`` (IPPE, then Levenberg-Marquardt);
- thermal: the five heated elements (hot blobs, weighted sub-pixel centroids; the
  fifth, midway between two others, fixes the orientation) -> ``cv2.solvePnP``;
- LiDAR: the pad-top plane (open3d RANSAC on the retro-reflective returns, least-squares
  refit), every return moved along its ray onto that plane (this removes the range
  noise in the plane), then the in-plane centre and yaw by matching the pattern of
  retro-reflective returns (intensity > HIGH_INTENSITY) to the pad's reflectivity map
  (minAreaRect start, the 90 degree ambiguity resolved with the visual pose, then
  maximum overlap with the blurred map).

The extrinsics are then solved over all usable views: T_visual_thermal as one PnP of
every view's heaters (expressed in the visual frame through the view's visual pad
pose) against their thermal pixels; T_visual_lidar by a Kabsch fit of pad points in
both frames, refined by a joint least squares of LiDAR point-to-plane distances to
the visual pad planes and the in-plane centres and axes. Views whose per-view
transform disagrees with the consensus are rejected and the solve is repeated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from artuga.core.errors import DataError
from artuga.datasets.capture import CaptureLayout
from artuga.datasets.synth import marker
from artuga.fusion.calibration import Calibration, CameraModel, load_calibration

HIGH_INTENSITY = 120.0  # retro-reflective returns (white field ~160, ring ~240; diffuse <= 100)
MIN_VIEWS = 3
OUTLIER_ROT_DEG = 1.0
OUTLIER_TRANS_M = 0.05
MAX_VISUAL_RMS_PX = 1.0  # the visual pad pose is the reference for both extrinsics
THERMAL_SEARCH_GROW_M = (0.12, 0.5, 1.5)  # heater search: the predicted pad grown by this much, in turn


# ----------------------------------------------------------------------------- target geometry

def aruco_object_points() -> dict[int, np.ndarray]:
    """Per ArUco id, the (4, 3) pad-frame corners in OpenCV order (TL, TR, BR, BL of the marker image).

    Texture rows run north-up, so the marker image's top-left corner is at (-s/2, +s/2).
    """
    cell = marker.BIG_SIZE / (marker.aruco_dictionary().markerSize + 2)
    out = {}
    for mid, side in ((marker.OUTER_ID, marker.BIG_SIZE), (marker.INNER_ID, 0.72 * cell)):
        h = side / 2.0
        out[mid] = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], float) + [0, 0, marker.PAD_HEIGHT]
    return out


def heater_object_points() -> np.ndarray:
    """(5, 3) pad-frame centres of the heated elements (the fifth is the asymmetric one)."""
    c = marker.heater_centres()
    return np.concatenate([c, np.full((5, 1), marker.PAD_HEIGHT)], 1)


def pad_grid_points() -> np.ndarray:
    """(13, 3) pad-top points (corners, edge middles, a ring of 4 and the centre) for 3D-3D fits."""
    h, q = marker.PAD_SIZE / 2, marker.PAD_SIZE / 4
    xy = [(sx * h, sy * h) for sx in (-1, 1) for sy in (-1, 1)] + [(h, 0), (-h, 0), (0, h), (0, -h)]
    xy += [(sx * q, sy * q) for sx in (-1, 1) for sy in (-1, 1)] + [(0, 0)]
    return np.array([[x, y, marker.PAD_HEIGHT] for x, y in xy])


# ----------------------------------------------------------------------------- small SE(3) helpers

def rigid(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, float).ravel()
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a (4, 4) rigid transform."""
    R, t = T[:3, :3], T[:3, 3]
    return rigid(R.T, -R.T @ t)


def apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(N, 3) points mapped by the (4, 4) transform T."""
    return pts @ T[:3, :3].T + T[:3, 3]


def from_rvec(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    return rigid(cv2.Rodrigues(np.asarray(rvec, float).reshape(3))[0], tvec)


def to_rvec(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3].copy()


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle (deg) of the (3, 3) rotation R."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


def transform_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(rotation error deg, translation error m) between two (4, 4) transforms."""
    return rotation_angle_deg(T_est[:3, :3].T @ T_true[:3, :3]), float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))


def kabsch(A: np.ndarray, B: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """(4, 4) rigid T minimizing sum w |T(B) - A|^2; A, B: (N, 3) corresponding points."""
    w = np.ones(len(A)) if w is None else np.asarray(w, float)
    w = w / w.sum()
    ca, cb = w @ A, w @ B
    H = ((B - cb) * w[:, None]).T @ (A - ca)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return rigid(R, ca - R @ cb)


def average_transforms(Ts: list[np.ndarray]) -> np.ndarray:
    """Chordal mean rotation (SVD projection of the summed matrices) and mean translation."""
    M = sum(T[:3, :3] for T in Ts)
    U, _, Vt = np.linalg.svd(M)
    R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    return rigid(R, np.mean([T[:3, 3] for T in Ts], axis=0))


def project(cam: CameraModel, pts: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame points -> (N, 2) pixels with the full distortion model."""
    uv, _ = cv2.projectPoints(np.asarray(pts, float).reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K,
                              np.asarray(cam.dist, float))
    return uv.reshape(-1, 2)


# ----------------------------------------------------------------------------- per-view measurements

@dataclass
class CameraFit:
    """Pad pose in a camera: T_cam_pad (4, 4), the observed pixels (N, 2) of object points (N, 3)."""

    T_cam_pad: np.ndarray
    image_points: np.ndarray
    object_points: np.ndarray
    rms_px: float


@dataclass
class LidarFit:
    """Pad pose in the LiDAR frame and the pad-top returns (M, 3) used for it."""

    T_lidar_pad: np.ndarray
    top_points: np.ndarray
    plane_rms_m: float
    n_points: int


@dataclass
class View:
    frame: str
    visual: CameraFit | None = None
    thermal: CameraFit | None = None
    lidar: LidarFit | None = None
    reasons: dict[str, str] = field(default_factory=dict)
    residuals: dict[str, float] = field(default_factory=dict)
    used: dict[str, bool] = field(default_factory=dict)


def solve_camera_pose(obj: np.ndarray, img: np.ndarray, cam: CameraModel) -> CameraFit | None:
    """Planar PnP (IPPE, both solutions tried) refined by Levenberg-Marquardt; the pad must face the camera."""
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
        rvec, tvec = cv2.solvePnPRefineLM(flat, img, cam.K, dist, rvec.copy(), tvec.copy(),
                                          (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12))
        T = from_rvec(rvec, tvec) @ rigid(np.eye(3), [0.0, 0.0, -z0])
        pad_up = T[:3, 2]
        if float(pad_up @ (-T[:3, 3])) <= 0 or T[2, 3] <= 0:  # pad seen from below, or behind the camera
            continue
        rms = float(np.sqrt(np.mean(np.sum((project(cam, apply(T, obj)) - img) ** 2, 1))))
        if best is None or rms < best.rms_px:
            best = CameraFit(T, img, obj, rms)
    return best


def detect_visual(image: np.ndarray, cam: CameraModel) -> tuple[CameraFit | None, str]:
    """Pad pose from the ArUco corners of ids OUTER_ID and INNER_ID; (fit, reason if None)."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 4
    params.cornerRefinementMinAccuracy = 0.01
    params.cornerRefinementMaxIterations = 60
    detector = cv2.aruco.ArucoDetector(marker.aruco_dictionary(), params)
    corners, ids, _ = detector.detectMarkers(grey)
    table = aruco_object_points()
    obj, img = [], []
    found = set()
    for c, i in zip(corners, [] if ids is None else ids.ravel(), strict=False):
        i = int(i)
        if i in table and i not in found:
            found.add(i)
            obj.append(table[i])
            img.append(c.reshape(4, 2))
    if marker.OUTER_ID not in found and marker.INNER_ID in found:
        # OpenCV drops a candidate nested in another: blank the inner marker and look again
        k = [i for i, t in enumerate(obj) if t is table[marker.INNER_ID]][0]
        quad = img[k]
        c = quad.mean(0)
        blank = grey.copy()
        cv2.fillConvexPoly(blank, np.round(c + 1.6 * (quad - c)).astype(np.int32), 255)
        corners2, ids2, _ = detector.detectMarkers(blank)
        for c2, i2 in zip(corners2, [] if ids2 is None else ids2.ravel(), strict=False):
            if int(i2) == marker.OUTER_ID:
                found.add(marker.OUTER_ID)
                obj.append(table[marker.OUTER_ID])
                img.append(c2.reshape(4, 2))
    if marker.OUTER_ID not in found:
        return None, f"ArUco id {marker.OUTER_ID} not found in the visual image"
    fit = solve_camera_pose(np.concatenate(obj), np.concatenate(img), cam)
    if fit is None:
        return None, "visual PnP failed"
    refined = refine_visual_edges(grey, cam, fit)
    return (refined if refined is not None else fit), ""


# squares on the pad top whose edges the visual refinement measures: half-size (m), and whether the
# region next to the pad's heaters must be skipped
EDGE_SQUARES = ((marker.BIG_SIZE / 2, False), (marker.FIELD_SIZE / 2, True), (marker.FIELD_SIZE / 2 + 0.06, True))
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
    uv = project(cam, apply(T, pts3)).reshape(len(base), len(offs), 2)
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
        found.append(project(cam, apply(T, np.array([[q[0], q[1], marker.PAD_HEIGHT]])))[0])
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
                nrm = cv2.undistortPoints(pts.reshape(-1, 1, 2), cam.K, np.asarray(cam.dist, float)).reshape(-1, 2)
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
        uv = cv2.projectPoints(np.concatenate([np.array(img), np.ones((len(img), 1))], 1).reshape(-1, 1, 3),
                               np.zeros(3), np.zeros(3), cam.K, np.asarray(cam.dist, float))[0].reshape(-1, 2)
        new = solve_camera_pose(obj_a, uv, cam)
        while new is not None and len(obj_a) > 8:  # drop corners that disagree (a shadow, a glint on an edge)
            err = np.linalg.norm(project(cam, apply(new.T_cam_pad, obj_a)) - uv, axis=1)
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


def _pad_mask(cam: CameraModel, T_cam_pad: np.ndarray, grow: float = 0.12) -> np.ndarray:
    """(H, W) uint8 mask of the pad top (grown by ``grow`` m) projected into ``cam``."""
    h = marker.PAD_SIZE / 2 + grow
    s = np.linspace(-h, h, 9)
    edge = np.concatenate([np.stack([s, -np.full(9, h)], 1), np.stack([np.full(9, h), s], 1),
                           np.stack([-s, np.full(9, h)], 1), np.stack([-np.full(9, h), -s], 1)])
    pts = np.concatenate([edge, np.full((len(edge), 1), marker.PAD_HEIGHT)], 1)
    uv = project(cam, apply(T_cam_pad, pts))
    mask = np.zeros((cam.height, cam.width), np.uint8)
    cv2.fillPoly(mask, [np.round(uv).astype(np.int32)], 1)
    return mask


def find_heaters(temp: np.ndarray, mask: np.ndarray, blob_px: float) -> tuple[np.ndarray | None, str]:
    """(5, 2) sub-pixel centres of the five hottest compact blobs inside ``mask``.

    temp: (H, W) float kelvin; blob_px: expected heater width in pixels. The
    detection threshold is lowered from the maximum until five blobs exist; each
    centre is then the (T - local half-height)-weighted centroid around its peak.
    """
    vals = temp[mask > 0]
    if vals.size < 50:
        return None, "pad not in the thermal image"
    hi, lo = float(vals.max()), float(np.median(vals))
    if hi - lo < 2.0:
        return None, "no heated elements in the thermal image (contrast < 2 K)"
    ys, xs = np.nonzero(mask)
    by0, by1, bx0, bx1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1  # work in the pad's bounding box
    sub, m = temp[by0:by1, bx0:bx1], mask[by0:by1, bx0:bx1] > 0
    last = None
    for level in np.linspace(hi - 0.05 * (hi - lo), lo, 60):
        n, lab, stats, _ = cv2.connectedComponentsWithStats(((sub > level) & m).astype(np.uint8), connectivity=8)
        big = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= 2]
        if len(big) > 5 or any(stats[k, cv2.CC_STAT_AREA] > 6 * blob_px ** 2 + 30 for k in big):
            break
        if len(big) == 5:
            last = (lab, big)
    if last is None:
        return None, "could not isolate five heated elements in the thermal image"
    lab, big = last
    seeds = []
    for k in big:
        yk, xk = np.nonzero(lab == k)
        j = int(np.argmax(sub[yk, xk]))
        seeds.append((int(xk[j]) + bx0, int(yk[j]) + by0))
    H, W = temp.shape
    r = int(max(4, math.ceil(1.3 * blob_px)))
    out = []
    for x, y in seeds:
        x0, x1, y0, y1 = max(0, x - r), min(W, x + r + 1), max(0, y - r), min(H, y + r + 1)
        win = temp[y0:y1, x0:x1].astype(np.float64)
        peak = float(temp[y, x])
        bg = float(np.percentile(win, 15))
        thr = bg + 0.5 * (peak - bg)
        n, lab = cv2.connectedComponents((win > thr).astype(np.uint8), connectivity=8)
        comp = lab == lab[y - y0, x - x0]
        wgt = np.where(comp, win - thr, 0.0)
        yy, xx = np.mgrid[y0:y1, x0:x1]
        s = wgt.sum()
        if s <= 0:
            return None, "degenerate heated-element blob"
        out.append((float((wgt * xx).sum() / s), float((wgt * yy).sum() / s)))
    pts = np.array(out)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    if np.min(d + np.eye(5) * 1e9) < 2.0 * blob_px:
        return None, "heated-element blobs too close together"
    return pts, ""


def order_heaters(pts: np.ndarray) -> np.ndarray | None:
    """Reorder (5, 2) blob centres to heater_centres() order, up to the mirror choice of the corners.

    The fifth element is the blob closest to the midpoint of two others; those two are
    corners 0 and 3 ((c, c) and (c, -c)); returns (2, 5, 2): the two orderings
    (corners (0, 3) or (3, 0)), the caller keeps the one with the pad facing the camera.
    """
    best = None
    for f in range(5):
        others = [k for k in range(5) if k != f]
        for a in range(4):
            for b in range(a + 1, 4):
                i, j = others[a], others[b]
                span = np.linalg.norm(pts[i] - pts[j])
                e = np.linalg.norm((pts[i] + pts[j]) / 2 - pts[f]) / max(span, 1e-9)
                if best is None or e < best[0]:
                    best = (e, f, i, j)
    assert best is not None
    e, f, i, j = best
    if e > 0.15:
        return None
    rest = [k for k in range(5) if k not in (f, i, j)]
    out = []
    for c0, c3 in ((i, j), (j, i)):
        # corner 1 (-c, c) is the remaining corner nearer corner 0, corner 2 (-c, -c) nearer corner 3
        r1, r2 = rest if np.linalg.norm(pts[rest[0]] - pts[c0]) < np.linalg.norm(pts[rest[1]] - pts[c0]) \
            else rest[::-1]
        out.append(pts[[c0, r1, r2, c3, f]])
    return np.array(out)


def detect_thermal(temp_k: np.ndarray, cam: CameraModel, T_thermal_pad_guess: np.ndarray) -> tuple[CameraFit | None,
                                                                                                    str]:
    """Pad pose in the thermal camera from the five heaters; the guess (from the visual pose and
    the current thermal extrinsic) only limits the search to the pad's neighbourhood."""
    depth = float(T_thermal_pad_guess[2, 3])
    blob_px = float(cam.K[0, 0]) * marker.HEATER_SIZE / max(depth, 0.1)
    for grow in THERMAL_SEARCH_GROW_M:  # widen the search when the guess is poor
        pts, reason = find_heaters(temp_k, _pad_mask(cam, T_thermal_pad_guess, grow), blob_px)
        if pts is not None:
            break
    if pts is None:
        return None, reason
    orders = order_heaters(pts)
    if orders is None:
        return None, "heated elements do not show the asymmetric layout"
    obj = heater_object_points()
    fits = [f for f in (solve_camera_pose(obj, o, cam) for o in orders) if f is not None]
    if not fits:
        return None, "thermal PnP failed (pad not facing the camera)"
    fit = min(fits, key=lambda f: f.rms_px)
    for _ in range(2):
        pts = heater_centroids_unbiased(temp_k, cam, fit.T_cam_pad, fit.image_points, blob_px)
        if pts is None:
            break
        new = solve_camera_pose(obj, pts, cam)
        if new is None:
            break
        fit = new
    return fit, ""


def _backproject_to_pad(cam: CameraModel, T_cam_pad: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N, 2) pixels -> (N, 2) pad (x, y) where their rays meet the pad-top plane."""
    n = cv2.undistortPoints(uv.reshape(-1, 1, 2).astype(np.float64), cam.K, np.asarray(cam.dist, float))
    rays = np.concatenate([n.reshape(-1, 2), np.ones((len(uv), 1))], 1)
    R, t = T_cam_pad[:3, :3], T_cam_pad[:3, 3]
    d = rays @ R  # ray directions in the pad frame (camera centre at -R^T t)
    c = -R.T @ t
    lam = (marker.PAD_HEIGHT - c[2]) / d[:, 2]
    return c[:2] + lam[:, None] * d[:, :2]


def heater_centroids_unbiased(temp: np.ndarray, cam: CameraModel, T_cam_pad: np.ndarray, seeds: np.ndarray,
                              blob_px: float) -> np.ndarray | None:
    """(5, 2) heater centres with the pad's own temperature pattern removed.

    The sun warms the pad's dark rubber more than the ring's tape, and each heater straddles
    the ring's outer edge, so a plain centroid drifts outwards. Around each heater the
    temperature is fitted as a + b (1 - albedo) + c heat (albedo and heat maps of the pad top,
    looked up through the current pose); the centroid is taken of T - a - b (1 - albedo).
    """
    tex = marker.marker_textures(512)
    H, W = temp.shape
    r = int(max(5, math.ceil(1.6 * blob_px)))
    out = []
    for x, y in seeds:
        xi, yi = int(round(x)), int(round(y))
        x0, x1, y0, y1 = max(0, xi - r), min(W, xi + r + 1), max(0, yi - r), min(H, yi + r + 1)
        if x1 - x0 < 5 or y1 - y0 < 5:
            return None
        yy, xx = np.mgrid[y0:y1, x0:x1]
        uv = np.stack([xx.ravel(), yy.ravel()], 1).astype(np.float64)
        pxy = _backproject_to_pad(cam, T_cam_pad, uv)
        col, row = marker.pad_texel_coords(pxy[:, 0], pxy[:, 1], 512)
        shape = xx.shape
        look = {}
        for key, maps in (("alb", tex.albedo), ("heat", tex.heat)):
            v = cv2.remap(maps[0], col.reshape(1, -1), row.reshape(1, -1), cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE).reshape(shape)
            look[key] = cv2.GaussianBlur(v, (0, 0), 0.9)
        on_pad = (np.abs(pxy).max(1) < marker.PAD_SIZE / 2 - 0.008).reshape(shape)  # off the pad: ground
        win = temp[y0:y1, x0:x1].astype(np.float64)
        A = np.stack([np.ones(win.size), 1.0 - look["alb"].ravel(), look["heat"].ravel()], 1)
        sel = on_pad.ravel()
        if sel.sum() < 12:
            return None
        coef, *_ = np.linalg.lstsq(A[sel], win.ravel()[sel], rcond=None)
        resid = np.where(on_pad, win - (coef[0] + coef[1] * (1.0 - look["alb"])), 0.0)
        if coef[2] <= 0:
            return None
        seen = _blob_centroid(resid, xx, yy)
        model = _blob_centroid(np.where(on_pad, coef[2] * look["heat"], 0.0), xx, yy)
        if seen is None or model is None:
            return None
        out.append(seen - model)
    # the heat map's own asymmetry (heat spreading into the pad, clipped at the pad edge) and the
    # perspective move the centroid off the heater centre: correct by the model's offset
    obj = heater_object_points()
    proj = project(cam, apply(T_cam_pad, obj))
    return np.array(out) + proj


def _blob_centroid(img: np.ndarray, xx: np.ndarray, yy: np.ndarray) -> np.ndarray | None:
    """Weighted centroid (2,) of the connected part above 30 % of the maximum around the peak."""
    peak = float(img.max())
    if peak <= 0:
        return None
    thr = 0.3 * peak
    _, lab = cv2.connectedComponents((img > thr).astype(np.uint8), connectivity=8)
    iy, ix = np.unravel_index(int(np.argmax(img)), img.shape)
    wgt = np.where(lab == lab[iy, ix], img - thr, 0.0)
    s = wgt.sum()
    return np.array([(wgt * xx).sum() / s, (wgt * yy).sum() / s])


# ----------------------------------------------------------------------------- LiDAR

def _plane_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors e1, e2 with e1 x e2 = n."""
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(a, n)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def _fit_plane(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane n . x = h of (N, 3) points; n (3,) unit, pointing to the origin side."""
    c = pts.mean(0)
    n = np.linalg.svd(pts - c, full_matrices=False)[2][2]
    if n @ c > 0:  # the sensor (origin) is on the +n side: n . (0 - c) > 0
        n = -n
    return n, float(n @ c)


def _high_map(blur_m: float) -> tuple[np.ndarray, int]:
    """Blurred (n, n) float32 map of the pad's retro-reflective (high-intensity) area, 0..1."""
    key = round(blur_m, 4)
    if key not in _HIGH_MAPS:
        n = 512
        tex = marker.marker_textures(n).refl[0]
        high = (tex > 1.0).astype(np.float32)
        pad = n // 4  # room outside the pad (zeros)
        big = cv2.copyMakeBorder(high, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0.0)
        sigma = blur_m / (marker.PAD_SIZE / n)
        _HIGH_MAPS[key] = cv2.GaussianBlur(big, (0, 0), sigma)
    return _HIGH_MAPS[key], 512


_HIGH_MAPS: dict[float, np.ndarray] = {}


def _sample_high(xy: np.ndarray, blur_m: float) -> np.ndarray:
    """Blurred high-reflectivity map at (N, 2) pad coordinates (m)."""
    img, n = _high_map(blur_m)
    pad = n // 4
    col, row = marker.pad_texel_coords(xy[:, 0], xy[:, 1], n)
    return cv2.remap(img, (col + pad).reshape(1, -1), (row + pad).reshape(1, -1), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0).ravel()


def _to_pad_xy(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """In-plane coordinates (N, 2) -> pad (x, y) for the in-plane pose p = (cx, cy, theta)."""
    c, s = math.cos(p[2]), math.sin(p[2])
    d = q - p[:2]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], 1)


def fit_lidar(xyz: np.ndarray, intensity: np.ndarray, T_lidar_pad_guess: np.ndarray) -> tuple[LidarFit | None, str]:
    """Pad pose in the LiDAR frame from the returns near the guessed pad (see the module docstring).

    xyz: (N, 3) LiDAR-frame points; intensity: (N,). The guess comes from the visual pose and
    the current LiDAR extrinsic and may be off by a few degrees and some 20 cm.
    """
    import open3d as o3d
    from scipy.optimize import minimize

    centre = apply(T_lidar_pad_guess, np.array([[0, 0, marker.PAD_HEIGHT]]))[0]
    near = np.linalg.norm(xyz - centre, axis=1) < marker.PAD_SIZE * 0.95
    pts, inten = xyz[near], intensity[near]
    high = inten > HIGH_INTENSITY
    if high.sum() < 60:
        return None, f"only {int(high.sum())} retro-reflective LiDAR returns near the pad"
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[high]))
    o3d.utility.random.seed(0)
    model, inliers = pc.segment_plane(distance_threshold=0.04, ransac_n=3, num_iterations=300)
    if len(inliers) < 50:
        return None, "no plane in the retro-reflective LiDAR returns"
    n, h = _fit_plane(pts[high][inliers])
    # least-squares refit on the retro-reflective returns near that plane: they all lie on the pad top,
    # inside the ring (the pad's sides and the ground 8 cm below would tilt and lower the plane)
    for _ in range(2):
        on = high & (np.abs(pts @ n - h) < 0.045)
        n, h = _fit_plane(pts[on])
    on = np.abs(pts @ n - h) < 0.045
    top, top_i = pts[on], inten[on]
    # move every return along its ray onto the plane (removes the range noise in the plane)
    proj = top * (h / (top @ n))[:, None]
    e1, e2 = _plane_basis(n)
    o = h * n
    q = np.stack([(proj - o) @ e1, (proj - o) @ e2], 1)
    label = np.where(top_i > HIGH_INTENSITY, 1.0, -1.0)
    # start: the guess's in-plane centre and x axis; minAreaRect of the high returns refines centre / angle
    gx = T_lidar_pad_guess[:3, 0]
    theta0 = math.atan2(gx @ e2, gx @ e1)
    rect = cv2.minAreaRect(q[label > 0].astype(np.float32))
    rc = np.array(rect[0], float)
    ra = math.radians(rect[2])
    k = round((theta0 - ra) / (math.pi / 2))  # the 90 degree branch nearest the guess
    p = np.array([rc[0], rc[1], ra + k * math.pi / 2])
    for blur in (0.03, 0.012, 0.006):
        def cost(v: np.ndarray, blur: float = blur) -> float:
            return -float(np.mean(label * (2.0 * _sample_high(_to_pad_xy(q, v), blur) - 1.0)))
        res = minimize(cost, p, method="Powell", options={"xtol": 1e-5, "ftol": 1e-7, "maxfev": 4000})
        p = res.x
    # the pad frame: z up (towards the sensor), x along theta, origin on the ground below the centre
    ex = math.cos(p[2]) * e1 + math.sin(p[2]) * e2
    ey = np.cross(n, ex)
    origin = o + p[0] * e1 + p[1] * e2 - marker.PAD_HEIGHT * n
    T = rigid(np.stack([ex, ey, n], 1), origin)
    inside = np.abs(_to_pad_xy(q, p)).max(1) < marker.PAD_SIZE / 2
    if inside.sum() < 50:
        return None, "too few LiDAR returns on the pad top"
    top_in = top[inside]
    rms = float(np.sqrt(np.mean((top_in @ n - h) ** 2)))
    return LidarFit(T, top_in, rms, int(inside.sum())), ""


# ----------------------------------------------------------------------------- solving the extrinsics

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

    grid = pad_grid_points()
    A = np.concatenate([apply(v.visual.T_cam_pad, grid) for v in views])  # type: ignore[union-attr]
    B = np.concatenate([apply(v.lidar.T_lidar_pad, grid) for v in views])  # type: ignore[union-attr]
    T0 = kabsch(A, B) if T_vl0 is None else T_vl0
    planes = []
    for v in views:
        Tv = v.visual.T_cam_pad  # type: ignore[union-attr]
        n = Tv[:3, 2]
        planes.append((n, float(n @ apply(Tv, np.array([[0, 0, marker.PAD_HEIGHT]]))[0])))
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


@dataclass
class ExtrinsicsResult:
    calibration: Calibration
    views: list[View]
    summary: dict[str, Any]

    def view_rows(self) -> list[dict[str, Any]]:
        rows = []
        for v in self.views:
            row: dict[str, Any] = {"frame": v.frame}
            row.update({k: round(val, 5) for k, val in v.residuals.items()})
            row["used"] = dict(v.used)
            if v.reasons:
                row["dropped"] = dict(v.reasons)
            rows.append(row)
        return rows


def _measure_thermal(view: View, layout: CaptureLayout, cam: CameraModel, T_vt: np.ndarray) -> None:
    """Fill view.thermal (or the reason it cannot be measured) from the thermal image."""
    temp = _read_thermal(layout.thermal(view.frame))
    if temp is None:
        view.reasons["thermal"] = "thermal image missing or unreadable"
        return
    view.thermal, reason = detect_thermal(temp, cam, invert(T_vt) @ view.visual.T_cam_pad)  # type: ignore[union-attr]
    if view.thermal is None:
        view.reasons["thermal"] = reason
    else:
        view.reasons.pop("thermal", None)


def _measure_lidar(view: View, layout: CaptureLayout, T_vl: np.ndarray) -> None:
    """Fill view.lidar (or the reason it cannot be measured) from the cloud."""
    from artuga.fusion.clouds import read_cloud

    try:
        cloud = read_cloud(layout.lidar(view.frame))
    except DataError as exc:
        view.reasons["lidar"] = str(exc).split(": ", 1)[-1]
        return
    view.lidar, reason = fit_lidar(cloud.xyz, cloud.intensity, invert(T_vl) @ view.visual.T_cam_pad)  # type: ignore[union-attr]
    if view.lidar is None:
        view.reasons["lidar"] = reason
    else:
        view.reasons.pop("lidar", None)


def _solve_consensus(views: list[View], sensor: str, solve, root: Path) -> tuple[np.ndarray, list[View]]:
    """Solve one extrinsic over the views measured for ``sensor``, drop the views whose own transform
    disagrees with the consensus, solve again; returns (T_visual_sensor, views used)."""
    outlier = "outlier (its own transform disagrees with the consensus)"
    used = [v for v in views if v.visual is not None and getattr(v, sensor) is not None]
    for v in used:
        if v.reasons.get(sensor) == outlier:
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
            v.reasons[sensor] = outlier
    used = [v for v, k in zip(used, keep, strict=True) if k]
    if len(used) < MIN_VIEWS:
        raise DataError(f"only {len(used)} consistent {sensor} views (need {MIN_VIEWS})", root)
    return solve(used, T), used


def _frames(root: Path) -> list[str]:
    vis = root / "visual"
    if not vis.is_dir():
        raise DataError("no visual/ folder", root)
    return sorted(p.stem for p in vis.glob("*.png"))


def _read_thermal(path: Path) -> np.ndarray | None:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 2:
        return None
    return img.astype(np.float64) / 100.0 if img.dtype == np.uint16 else img.astype(np.float64)


def calibrate_extrinsics(capture: str | Path, progress=None) -> ExtrinsicsResult:
    """Solve T_visual_lidar and T_visual_thermal from a capture of the ArTuga pad (docs/formats.md#capture layout).

    Intrinsics come from the capture's calibration.yaml; its extrinsics are used only as
    the starting guess (to find the pad in the thermal image and in the cloud).
    Raises DataError when the capture has no calibration.yaml or too few usable views.
    """
    root = Path(capture)
    if not root.is_dir():
        raise DataError("capture folder not found", root)
    layout = CaptureLayout(root)
    if not layout.calibration.exists():
        raise DataError("calibration.yaml not found (the intrinsics come from it)", root)
    calib0 = load_calibration(layout.calibration)
    if calib0.thermal is None or calib0.T_visual_thermal is None:
        raise DataError("calibration.yaml describes no thermal camera", layout.calibration)
    names = _frames(root)
    if not names:
        raise DataError("no frames in visual/", root)
    thermal_cam = calib0.thermal
    T_vt, T_vl = calib0.T_visual_thermal, calib0.T_visual_lidar
    views: list[View] = []
    it = names if progress is None else progress(names, len(names))
    for name in it:
        view = View(name)
        views.append(view)
        img = cv2.imread(str(layout.visual(name)), cv2.IMREAD_COLOR)
        if img is None:
            view.reasons["visual"] = "visual image unreadable"
            continue
        view.visual, reason = detect_visual(img, calib0.visual)
        if view.visual is not None and view.visual.rms_px > MAX_VISUAL_RMS_PX:
            view.residuals["visual_px"] = view.visual.rms_px
            view.visual, reason = None, f"visual pose fit poor (RMS {view.visual.rms_px:.2f} px)"
        if view.visual is None:
            view.reasons["visual"] = reason
            continue
        _measure_thermal(view, layout, thermal_cam, T_vt)
        _measure_lidar(view, layout, T_vl)

    # a second look at the views that failed, from the extrinsics solved on the others
    n_th = sum(v.thermal is not None for v in views if v.visual is not None)
    n_li = sum(v.lidar is not None for v in views if v.visual is not None)
    if n_th < MIN_VIEWS or n_li < MIN_VIEWS:
        raise DataError(f"only {n_th} views usable for thermal and {n_li} for LiDAR (need {MIN_VIEWS} each)", root)
    T_vt, th_views = _solve_consensus(views, "thermal", lambda vs, T0: solve_thermal(vs, thermal_cam, T0), root)
    T_vl, li_views = _solve_consensus(views, "lidar", lambda vs, T0: solve_lidar(vs), root)
    retry = [v for v in views if v.visual is not None and (v.thermal is None or v.lidar is None)
             and not any("missing" in r or "unreadable" in r or "not found" in r for r in v.reasons.values())]
    changed = False
    for v in retry:
        if v.thermal is None:
            _measure_thermal(v, layout, thermal_cam, T_vt)
            changed |= v.thermal is not None
        if v.lidar is None:
            _measure_lidar(v, layout, T_vl)
            changed |= v.lidar is not None
    if changed:
        T_vt, th_views = _solve_consensus(views, "thermal", lambda vs, T0: solve_thermal(vs, thermal_cam, T0), root)
        T_vl, li_views = _solve_consensus(views, "lidar", lambda vs, T0: solve_lidar(vs), root)

    # residuals per view under the solved extrinsics
    th_set, li_set = {v.frame for v in th_views}, {v.frame for v in li_views}
    for v in views:
        v.used = {"thermal": v.frame in th_set, "lidar": v.frame in li_set}
        if v.visual is not None:
            v.residuals["visual_px"] = v.visual.rms_px
        if v.visual is not None and v.thermal is not None:
            pts = apply(invert(T_vt) @ v.visual.T_cam_pad, v.thermal.object_points)
            err = project(thermal_cam, pts) - v.thermal.image_points
            v.residuals["thermal_px"] = float(np.sqrt(np.mean(np.sum(err ** 2, 1))))
        if v.visual is not None and v.lidar is not None:
            Tv = v.visual.T_cam_pad
            n = Tv[:3, 2]
            h = float(n @ apply(Tv, np.array([[0, 0, marker.PAD_HEIGHT]]))[0])
            d = apply(T_vl, v.lidar.top_points) @ n - h
            v.residuals["lidar_plane_m"] = float(np.sqrt(np.mean(d ** 2)))
            v.residuals["lidar_centre_m"] = float(np.linalg.norm(
                apply(T_vl @ v.lidar.T_lidar_pad, np.zeros((1, 3))) - Tv[:3, 3]))
    calib = Calibration(calib0.visual, thermal_cam, T_vl, T_vt)
    summary = {"capture": str(root), "frames": len(views), "views_thermal": len(th_views),
               "views_lidar": len(li_views),
               "thermal_rms_px": _rms([v.residuals.get("thermal_px") for v in views if v.frame in th_set]),
               "visual_rms_px": _rms([v.residuals.get("visual_px") for v in views if v.visual is not None]),
               "lidar_plane_rms_m": _rms([v.residuals.get("lidar_plane_m") for v in views if v.frame in li_set])}
    return ExtrinsicsResult(calib, views, summary)


def _rms(values: list[float | None]) -> float:
    vals = [v for v in values if v is not None]
    return float(np.sqrt(np.mean(np.square(vals)))) if vals else float("nan")
