"""Early fusion of one frame (docs/formats.md#dataset): visual, thermal and LiDAR in the visual camera.

visual
    The visual PNG as grey (BGR -> Y with OpenCV's weights; 16-bit scaled to 8).
thermal
    Registered into the visual camera (:mod:`artuga.fusion.register`) through the scene
    depth from the frame's LiDAR cloud: ``plane`` (default): a ground plane fitted to the
    cloud in the visual camera frame: right for a downward-looking rig over flat ground,
    and defined for every pixel; ``lidar``: the nearest LiDAR return per pixel (z-buffer,
    then nearest-return dilation by ``thermal_densify`` pixels) where there is one, the
    plane elsewhere. Without a usable plane (fewer than 30 points, or under 20 % inliers)
    the plane is z = altitude_m in the visual camera (a nadir camera; frames.csv), and
    with no altitude either, points at infinity (rotation only). Temperatures (16-bit PNG
    in centi-kelvin) are mapped linearly from ``thermal_range_k`` (default 273.15-333.15 K,
    0-60 degC, the same for every frame) onto 0-255; ``auto`` stretches each frame's
    1st-99th percentile. An 8-bit thermal PNG is taken as already normalised. Pixels the
    thermal camera does not see are 0.
LiDAR
    Projected (:func:`artuga.geometry.projection.project_cloud`) and rendered
    (:mod:`artuga.fusion.lidar_render`) straight into the output raster (K scaled and
    shifted with the resize, so sparse returns are not averaged away): intensity by
    default (intensity_max 255), nearest return per pixel, ``lidar_densify`` pixels of
    nearest-return dilation (default 1); 0 = no return.

The three channels are stacked in the documented channel order (array channel 0 visual,
1 thermal, 2 LiDAR; ``cv2.imwrite`` stores channel 0 in the PNG's blue slot, so
``cv2.imread`` gives the same array back) and fitted to ``size`` x ``size``
(:mod:`artuga.fusion.fit`).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from artuga.core.errors import DataError
from artuga.datasets.capture import CaptureLayout
from artuga.datasets.clouds import read_cloud
from artuga.fusion import lidar_render
from artuga.fusion.fit import make_fit
from artuga.fusion.options import FuseConfig
from artuga.fusion.register import (
    FAR_DEPTH_M,
    REGISTRATION_STEP,
    coarse_rays,
    fit_plane,
    pixel_rays,
    plane_depth,
    thermal_maps,
)
from artuga.geometry.calibration import Calibration
from artuga.geometry.projection import MIN_DEPTH, project_cloud
from artuga.geometry.se3 import apply


def frame_seed(frame: str) -> int:
    return zlib.crc32(frame.encode("utf-8"))


def read_visual(path: Path) -> np.ndarray:
    """(H, W) uint8 grey, or DataError naming the file."""
    import cv2

    if not path.is_file():
        raise DataError("visual image is missing", path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise DataError("visual image cannot be decoded (truncated or not an image)", path)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise DataError(f"visual image is {img.dtype}, expected 8-bit", path)
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2GRAY) if img.shape[2] >= 3 else img[..., 0]
    return img


def read_thermal(path: Path, range_k: tuple[float, float] | None) -> np.ndarray:
    """(H, W) float32 in [0, 1] (temperature normalised), or DataError naming the file."""
    import cv2

    if not path.is_file():
        raise DataError("thermal image is missing", path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise DataError("thermal image cannot be decoded (truncated or not an image)", path)
    if img.ndim == 3:
        img = img[..., 0]
    if img.dtype == np.uint8:
        return img.astype(np.float32) / 255.0
    if img.dtype != np.uint16:
        raise DataError(f"thermal image is {img.dtype}, expected 16-bit centi-kelvin or 8-bit", path)
    kelvin = img.astype(np.float32) / 100.0
    if range_k is None:
        lo, hi = np.percentile(kelvin, [1, 99])
        hi = max(hi, lo + 0.5)
    else:
        lo, hi = range_k
    return np.clip((kelvin - lo) / (hi - lo), 0.0, 1.0)


@dataclass
class FrameResult:
    frame: str
    status: str  # fused | done (already there) | skipped
    reason: str = ""
    warnings: tuple[str, ...] = ()
    plane: str = ""  # lidar | altitude | infinity


def fuse_frame(calib: Calibration, layout_root: Path, frame: str, altitude: float | None,
               config: FuseConfig) -> tuple[np.ndarray, FrameResult]:
    """Fuse one frame -> ((size, size, 3) uint8, result). Raises DataError when a modality is unusable."""
    import cv2

    layout = CaptureLayout(layout_root)
    vis_cam = calib.visual
    warnings: list[str] = []
    visual = read_visual(layout.visual(frame))
    if visual.shape != (vis_cam.height, vis_cam.width):
        raise DataError(f"visual image is {visual.shape[1]}x{visual.shape[0]}, calibration says "
                        f"{vis_cam.width}x{vis_cam.height}", layout.visual(frame))
    thermal = read_thermal(layout.thermal(frame), config.thermal_range_k)
    assert calib.thermal is not None
    if thermal.shape != (calib.thermal.height, calib.thermal.width):
        raise DataError(f"thermal image is {thermal.shape[1]}x{thermal.shape[0]}, calibration says "
                        f"{calib.thermal.width}x{calib.thermal.height}", layout.thermal(frame))
    cloud_path = layout.lidar(frame)
    cloud = read_cloud(cloud_path)
    if len(cloud) == 0:
        warnings.append(f"{cloud_path}: empty cloud, LiDAR channel left blank")

    fit = make_fit(vis_cam.width, vis_cam.height, config.size, config.fit)
    # LiDAR channel, rendered straight into the output raster
    K_out = fit.camera(vis_cam.K)
    proj = project_cloud(cloud.xyz, calib.T_visual_lidar, K_out, vis_cam.dist, config.size, config.size)
    lidar = lidar_render.render(proj, config.lidar_render, cloud.intensity, bits=8, max_range=config.lidar_max_range,
                      intensity_max=config.lidar_intensity_max, densify=config.lidar_densify)
    x0, y0, x1, y1 = fit.content
    mask = np.zeros_like(lidar)
    mask[y0:y1, x0:x1] = 1
    lidar *= mask

    # thermal registered through the scene depth
    cam_pts = apply(calib.T_visual_lidar, cloud.xyz) if len(cloud) else np.zeros((0, 3))
    cam_pts = cam_pts[cam_pts[:, 2] > MIN_DEPTH]
    plane = fit_plane(cam_pts, frame_seed(frame))
    if plane is not None:
        normal, offset, plane_kind = plane[0], plane[1], "lidar"
    elif altitude is not None and np.isfinite(altitude) and altitude > 0:
        normal, offset, plane_kind = np.array([0.0, 0.0, -1.0]), float(altitude), "altitude"
    else:
        normal, offset, plane_kind = np.zeros(3), 0.0, "infinity"

    def depth_of(xn: np.ndarray, yn: np.ndarray) -> np.ndarray:
        if plane_kind == "infinity":
            return np.full(xn.shape, FAR_DEPTH_M)
        return plane_depth(xn, yn, normal, offset)

    per_pixel = config.thermal_depth == "lidar" and len(cloud) > 0
    if not per_pixel:
        # a plane maps visual pixels to thermal pixels smoothly: solve it on a grid every
        # REGISTRATION_STEP pixels and interpolate bilinearly (see docs/fusion.md for the error)
        xs, ys, gx, gy, (hs, ws) = coarse_rays(vis_cam, REGISTRATION_STEP)
        mx, my = thermal_maps(calib, depth_of(xs, ys), xs, ys)
        map_x = cv2.remap(mx.reshape(hs, ws), gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        map_y = cv2.remap(my.reshape(hs, ws), gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    else:
        xn, yn = pixel_rays(vis_cam)
        z = depth_of(xn, yn)
        full = project_cloud(cloud.xyz, calib.T_visual_lidar, vis_cam.K, vis_cam.dist, vis_cam.width,
                                vis_cam.height)
        pix, win = lidar_render.zbuffer(full.uv, full.depth, vis_cam.width, vis_cam.height)
        depth_img = np.full(vis_cam.width * vis_cam.height, np.inf, dtype=np.float32)
        depth_img[pix] = full.depth[win]
        if config.thermal_densify > 0:
            k = 2 * config.thermal_densify + 1
            depth_img = cv2.erode(depth_img.reshape(vis_cam.height, vis_cam.width), np.ones((k, k), np.uint8),
                                  borderType=cv2.BORDER_CONSTANT, borderValue=float("inf")).ravel()
        has = np.isfinite(depth_img)
        z = np.where(has, depth_img.astype(np.float64), z)
        map_x, map_y = thermal_maps(calib, z, xn, yn)
        map_x = map_x.reshape(vis_cam.height, vis_cam.width)
        map_y = map_y.reshape(vis_cam.height, vis_cam.width)
    registered = cv2.remap(thermal, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                           borderValue=0.0)
    thermal8 = np.clip(np.rint(fit.apply(registered) * 255.0), 0, 255).astype(np.uint8)
    visual8 = fit.apply(visual)
    fused = np.dstack([visual8, thermal8, lidar])
    return fused, FrameResult(frame, "fused", warnings=tuple(warnings), plane=plane_kind)
