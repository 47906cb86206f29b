"""Find the pad's five heaters in a thermal image without a prior pose.

Used when neither the visual nor the LiDAR found the pad (so there is no pose to search
around). Heaters are small hot squares (HEATER_SIZE) whose image size depends on the
distance: for each of a few distances, a white top-hat (temperature minus its morphological
opening with a kernel a little larger than a heater) keeps the compact hot spots and drops
hot areas larger than a heater (sun-heated plates, engines, people). The strongest spots
are then tried five at a time in the marker's asymmetric layout (``order_heaters``)
and posed by PnP; a set is the pad only when the pose reprojects its five heaters within
MAX_RMS_PX and puts the pad at the distance the spots' size implies. The pose is then refined
by the guided detector of ``artuga.fusion.marker_thermal`` (``detect_thermal``).

Shapes: ``temp`` (H, W) float kelvin.
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np
from artuga.fusion.marker_pose import CameraFit, solve_camera_pose
from artuga.fusion.marker_thermal import detect_thermal, order_heaters
from artuga.geometry import marker
from artuga.geometry.camera import CameraModel

DEPTHS_M = (0.8, 1.6, 3.2, 6.4, 12.8)  # distances at which hot spots are looked for
MIN_CONTRAST_K = 2.0
SPOT_PX = 6.0  # heater width the search works at
MAX_SPOTS = 12
MAX_RMS_PX = 0.8
SIZE_RATIO = 2.0  # the spots' size and the pose's distance may disagree by this factor


def hot_spots(temp: np.ndarray, cam: CameraModel) -> np.ndarray:
    """(M, 3) compact hot spots, strongest first: x, y (weighted centroid, pixels) and the heater width
    (px) of the distance they were found at.

    Per distance the image is shrunk so that a heater is about SPOT_PX wide; the white top-hat
    (image minus its opening by a disc a little wider than a heater) is searched for local
    maxima at least MIN_CONTRAST_K above their surroundings.
    """
    img = np.asarray(temp, np.float32)
    fx = float(cam.K[0, 0])
    spots: list[tuple[float, float, float, float]] = []
    for depth in DEPTHS_M:
        s = fx * marker.HEATER_SIZE / depth
        if s < 2.0 or s > min(img.shape) / 4:
            continue
        f = max(1.0, s / SPOT_PX)
        small = img if f == 1.0 else cv2.resize(img, None, fx=1 / f, fy=1 / f, interpolation=cv2.INTER_AREA)
        sp = s / f
        k = int(2 * round(1.3 * sp) + 1)
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        top = small - cv2.morphologyEx(small, cv2.MORPH_OPEN, disc)
        peak = (top >= cv2.dilate(top, np.ones((3, 3), np.uint8))) & (top > MIN_CONTRAST_K)
        r = max(1, int(round(0.6 * sp)))
        for y, x in zip(*np.nonzero(peak), strict=True):
            y0, y1, x0, x1 = max(0, y - r), y + r + 1, max(0, x - r), x + r + 1
            win = np.clip(top[y0:y1, x0:x1] - 0.5 * top[y, x], 0, None)
            yy, xx = np.mgrid[y0:y0 + win.shape[0], x0:x0 + win.shape[1]]
            w = float(win.sum())
            cx, cy = (float((win * xx).sum() / w), float((win * yy).sum() / w)) if w > 0 else (float(x), float(y))
            # back to full-resolution pixel coordinates (pixel centres at integers)
            spots.append(((cx + 0.5) * f - 0.5, (cy + 0.5) * f - 0.5, s, float(top[y, x])))
    arr = np.array(sorted(spots, key=lambda t: -t[3]), float).reshape(-1, 4)
    kept: list[int] = []
    for i in range(len(arr)):  # one spot per heater: the strongest of the scales that see it
        if len(kept) == MAX_SPOTS:
            break
        k = arr[kept]
        apart = np.hypot(k[:, 0] - arr[i, 0], k[:, 1] - arr[i, 1]) > 0.6 * np.maximum(k[:, 2], arr[i, 2])
        if apart.all():
            kept.append(i)
    return arr[kept, :3]


def layout_candidates(pts: np.ndarray) -> list[tuple[int, int, int, int, int]]:
    """Index 5-tuples of (M, 2) spots that may be the heaters: two corners with a fifth spot at their
    midpoint (the asymmetric heater in the middle of the +x edge), and a spot near each place the
    other two corners would be if the four corners made a square (either side of that edge).
    The exact check is the PnP that follows."""
    out = []
    n = len(pts)
    for i, j in itertools.combinations(range(n), 2):
        d = pts[i] - pts[j]
        span = float(np.hypot(*d))
        if span < 4.0:
            continue
        mid_err = np.linalg.norm(pts - (pts[i] + pts[j]) / 2, axis=1)
        for f in np.flatnonzero(mid_err < 0.15 * span):
            if f in (i, j):
                continue
            perp = np.array([-d[1], d[0]])
            for sign in (1.0, -1.0):
                pick = []
                for base in (pts[i], pts[j]):
                    dist = np.linalg.norm(pts - (base + sign * perp), axis=1)
                    dist[[i, j, f]] = np.inf
                    k = int(np.argmin(dist))
                    if dist[k] < 0.3 * span:
                        pick.append(k)
                if len(pick) == 2 and pick[0] != pick[1]:
                    out.append((i, j, int(f), pick[0], pick[1]))
    return out


def search_heaters(temp: np.ndarray, cam: CameraModel) -> tuple[CameraFit | None, str]:
    """The pad pose in the thermal camera from a five-heater layout anywhere in the image; (fit, reason)."""
    spots = hot_spots(temp, cam)
    if len(spots) < 5:
        return None, f"{len(spots)} compact hot spots in the thermal image (the pad has 5 heaters)"
    obj = marker.heater_object_points()
    fx = float(cam.K[0, 0])
    best: CameraFit | None = None
    for combo in set(layout_candidates(spots[:, :2])):
        orders = order_heaters(spots[list(combo), :2])
        if orders is None:
            continue
        size = float(np.median(spots[list(combo), 2]))
        for order in orders:
            fit = solve_camera_pose(obj, order, cam)
            if fit is None or fit.rms_px > MAX_RMS_PX:
                continue
            implied = fx * marker.HEATER_SIZE / max(float(fit.T_cam_pad[2, 3]), 1e-3)
            if not 1 / SIZE_RATIO <= implied / size <= SIZE_RATIO:
                continue
            if best is None or fit.rms_px < best.rms_px:
                best = fit
    if best is None:
        return None, "no five hot spots in the heaters' layout"
    refined, _ = detect_thermal(temp, cam, best.T_cam_pad)
    return (refined if refined is not None else best), ""
