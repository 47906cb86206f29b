"""The three review views of a frame, all in the visual camera's geometry, as one JPEG strip.

    [ visual | thermal registered into the visual view | LiDAR returns over the dimmed visual ]

Each panel is the visual image scaled to PANEL_WIDTH, so one box (continuous visual pixels,
scaled) overlays all three: the review page draws it over the images, and ``annotate auto``
writes the strips once (annotation_views/<frame>.jpg) so that the page is quick to build.
The thermal panel is warped through the homography of one plane (the pad top when the marker
was found, else the LiDAR ground plane, else a plane 5 m ahead): exact on that plane,
distortion ignored, good enough to see the heaters where the box is. Temperatures are
stretched per frame (1st-99th percentile) and shown with the inferno colour map; LiDAR
returns are coloured by intensity (turbo), the retro-reflective ones bright.
"""

from __future__ import annotations

import cv2
import numpy as np
from artuga.geometry import marker
from artuga.geometry.calibration import Calibration
from artuga.geometry.se3 import apply, invert

PANEL_WIDTH = 240
JPEG_QUALITY = 75
FALLBACK_DEPTH_M = 5.0
PANELS = ("visual", "thermal", "lidar")


def panel_size(calib: Calibration) -> tuple[int, int]:
    """(width, height) of one panel for this rig's visual camera."""
    W, H = calib.visual.width, calib.visual.height
    return PANEL_WIDTH, max(1, int(round(H * PANEL_WIDTH / W)))


def _plane(calib: Calibration, xyz: np.ndarray, pose: np.ndarray | None, frame: str) -> tuple[np.ndarray, float]:
    """(n, d) of the plane n . X = d (visual camera frame, d > 0) the thermal panel is registered on."""
    if pose is not None:
        n = pose[:3, 2]
        d = float(n @ apply(pose, np.array([[0.0, 0.0, marker.PAD_HEIGHT]]))[0])
        if d < 0:
            n, d = -n, -d
        return n, d
    from artuga.fusion.frame import frame_seed
    from artuga.fusion.register import fit_plane

    pts = apply(calib.T_visual_lidar, xyz) if len(xyz) else np.zeros((0, 3))
    plane = fit_plane(pts[pts[:, 2] > 0.05], frame_seed(frame))
    if plane is not None:  # fit_plane: n . p + d = 0 with d > 0 -> (-n) . p = d
        return -plane[0], float(plane[1])
    return np.array([0.0, 0.0, 1.0]), FALLBACK_DEPTH_M


def thermal_panel(temp: np.ndarray, calib: Calibration, plane: tuple[np.ndarray, float],
                  size: tuple[int, int]) -> np.ndarray:
    """(h, w, 3) uint8 thermal image seen from the visual camera through the homography of ``plane``."""
    assert calib.thermal is not None and calib.T_visual_thermal is not None
    lo, hi = np.percentile(temp, [1, 99])
    norm = np.clip((temp - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
    colour = cv2.applyColorMap(norm, cv2.COLORMAP_INFERNO)
    T_tv = invert(calib.T_visual_thermal)
    n, d = plane
    Hn = T_tv[:3, :3] + np.outer(T_tv[:3, 3], n) / d  # visual normalised coords -> thermal, on the plane
    s = size[0] / calib.visual.width
    to_full = np.diag([1 / s, 1 / s, 1.0])
    H = calib.thermal.K @ Hn @ np.linalg.inv(calib.visual.K) @ to_full
    return cv2.warpPerspective(colour, H, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=(40, 40, 40))


def lidar_panel(base: np.ndarray, xyz: np.ndarray, intensity: np.ndarray, calib: Calibration) -> np.ndarray:
    """(h, w, 3) uint8: the LiDAR returns projected into the visual camera, over the dimmed ``base``."""
    from artuga.geometry.projection import project_cloud

    h, w = base.shape[:2]
    out = (base.astype(np.float32) * 0.35).astype(np.uint8)
    if not len(xyz):
        return out
    K = calib.visual.K.copy()
    K[:2] *= w / calib.visual.width
    proj = project_cloud(xyz, calib.T_visual_lidar, K, calib.visual.dist, w, h)
    if not len(proj):
        return out
    code = np.clip(intensity[proj.index], 0, 255).astype(np.uint8)
    colours = cv2.applyColorMap(code.reshape(-1, 1), cv2.COLORMAP_TURBO).reshape(-1, 3)
    order = np.argsort(-proj.depth)  # far first, near drawn over them
    cols = np.clip(np.round(proj.uv[order, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.round(proj.uv[order, 1]).astype(int), 0, h - 1)
    out[rows, cols] = colours[order]
    return out


def render_strip(visual: np.ndarray, temp: np.ndarray | None, xyz: np.ndarray, intensity: np.ndarray,
                 calib: Calibration, pose: np.ndarray | None, frame: str) -> bytes:
    """JPEG bytes of the three panels side by side (each panel_size(calib))."""
    size = panel_size(calib)
    vis = visual if visual.ndim == 3 else cv2.cvtColor(visual, cv2.COLOR_GRAY2BGR)
    vis = cv2.resize(vis[..., :3], size, interpolation=cv2.INTER_AREA)
    if temp is not None and calib.thermal is not None:
        therm = thermal_panel(temp, calib, _plane(calib, xyz, pose, frame), size)
    else:
        therm = np.full_like(vis, 40)
    strip = np.concatenate([vis, therm, lidar_panel(vis, xyz, intensity, calib)], axis=1)
    ok, buf = cv2.imencode(".jpg", strip, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    assert ok
    return buf.tobytes()
