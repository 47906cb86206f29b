"""The ArTuga marker in a thermal image: the five heated elements, and the pad pose from them.

:func:`find_heaters` finds the five hottest compact blobs inside a mask of the pad;
:func:`order_heaters` puts them in :func:`artuga.geometry.marker.heater_centres` order
(the fifth element, midway between two corners, fixes the orientation up to a mirror
that the pose check resolves); :func:`detect_thermal` solves the pad pose
(``cv2.solvePnP``) and re-measures the heater centres with the pad's own temperature
pattern removed (:func:`heater_centroids_unbiased`). Temperatures are kelvin
(a 16-bit capture PNG / 100, docs/formats.md#capture).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from artuga.fusion.marker_pose import CameraFit, solve_camera_pose
from artuga.geometry import marker
from artuga.geometry.camera import CameraModel
from artuga.geometry.se3 import apply

THERMAL_SEARCH_GROW_M = (0.12, 0.5, 1.5)  # heater search: the predicted pad grown by this much, in turn


def read_thermal_kelvin(path) -> np.ndarray | None:
    """(H, W) float64 kelvin of a capture's thermal PNG (16-bit centi-kelvin; 8-bit taken as is), or None."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 2:
        return None
    return img.astype(np.float64) / 100.0 if img.dtype == np.uint16 else img.astype(np.float64)


def pad_mask(cam: CameraModel, T_cam_pad: np.ndarray, grow: float = 0.12) -> np.ndarray:
    """(H, W) uint8 mask of the pad top (grown by ``grow`` m) projected into ``cam``."""
    h = marker.PAD_SIZE / 2 + grow
    s = np.linspace(-h, h, 9)
    edge = np.concatenate([np.stack([s, -np.full(9, h)], 1), np.stack([np.full(9, h), s], 1),
                           np.stack([-s, np.full(9, h)], 1), np.stack([-np.full(9, h), -s], 1)])
    pts = np.concatenate([edge, np.full((len(edge), 1), marker.PAD_HEIGHT)], 1)
    uv = cam.project(apply(T_cam_pad, pts))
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


def detect_thermal(temp_k: np.ndarray, cam: CameraModel,
                   T_thermal_pad_guess: np.ndarray) -> tuple[CameraFit | None, str]:
    """Pad pose in the thermal camera from the five heaters. Returns (fit, "") or (None, reason).

    temp_k: (H, W) kelvin; T_thermal_pad_guess: (4, 4) a rough pad pose (e.g. the visual pose
    through the current thermal extrinsic): it sets the expected blob size and limits the
    search to the pad's neighbourhood, widened by THERMAL_SEARCH_GROW_M in turn.
    The fit's object points are :func:`artuga.geometry.marker.heater_object_points`.
    """
    depth = float(T_thermal_pad_guess[2, 3])
    blob_px = float(cam.K[0, 0]) * marker.HEATER_SIZE / max(depth, 0.1)
    for grow in THERMAL_SEARCH_GROW_M:  # widen the search when the guess is poor
        pts, reason = find_heaters(temp_k, pad_mask(cam, T_thermal_pad_guess, grow), blob_px)
        if pts is not None:
            break
    if pts is None:
        return None, reason
    orders = order_heaters(pts)
    if orders is None:
        return None, "heated elements do not show the asymmetric layout"
    obj = marker.heater_object_points()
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
    rays = np.concatenate([cam.undistort(uv), np.ones((len(uv), 1))], 1)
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
    obj = marker.heater_object_points()
    proj = cam.project(apply(T_cam_pad, obj))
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
