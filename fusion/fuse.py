"""Early fusion (docs/formats.md#dataset): one 3-channel image per frame, (visual, thermal, LiDAR) in the visual camera.

Per frame of a raw capture (docs/formats.md#capture):

visual
    The visual PNG as grey (BGR -> Y with OpenCV's weights; 16-bit scaled to 8).
thermal
    Registered into the visual camera. Every visual pixel's ray is intersected
    with the scene to get a 3D point, which goes to the thermal camera through
    ``T_visual_thermal`` and is projected with the thermal intrinsics and
    distortion; the thermal image is sampled there (bilinear, ``cv2.remap``).
    The scene depth comes from the frame's LiDAR cloud:
    ``plane`` (default): a ground plane fitted to the cloud (RANSAC, 0.15 m, then
    least squares) in the visual camera frame: right for a downward-looking rig
    over flat ground, and defined for every pixel; ``lidar``: the nearest LiDAR
    return per pixel (z-buffer, then nearest-return dilation by
    ``thermal_densify`` pixels) where there is one, the plane elsewhere.
    Without a usable plane (fewer than 30 points, or under 20 % inliers) the
    plane is z = altitude_m in the visual camera (a nadir camera; frames.csv),
    and with no altitude either, points at infinity (rotation only).
    Temperatures (16-bit PNG in centi-kelvin) are mapped linearly from
    ``thermal_range_k`` (default 273.15-333.15 K, 0-60 degC, the same for every
    frame) onto 0-255; ``auto`` stretches each frame's 1st-99th percentile. An
    8-bit thermal PNG is taken as already normalised. Pixels the thermal camera
    does not see are 0.
LiDAR
    ``project`` rendered straight into the output raster (K scaled and shifted
    with the resize, so sparse returns are not averaged away): intensity by
    default (intensity_max 255), nearest return per pixel, ``lidar_densify``
    pixels of nearest-return dilation (default 1); 0 = no return.

The three channels are stacked in the documented channel order (array channel 0 visual, 1
thermal, 2 LiDAR; ``cv2.imwrite`` stores channel 0 in the PNG's blue slot, so
``cv2.imread`` gives the same array back) and fitted to ``size`` x ``size``:
``letterbox`` (default: scale to fit, centre, pad with 0; the whole field of
view stays), ``crop`` (scale to fill, centre crop; boxes clipped, a box cut
away entirely makes the label negative) or ``stretch`` (aspect ratio not
kept). Boxes go through the same map: x' = x * sx + ox, y' = y * sy + oy
(continuous coordinates).
"""

from __future__ import annotations

import json
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError
from artuga.fusion import projection as pj
from artuga.fusion.calibration import Calibration, CameraModel

PLANE_THRESHOLD_M = 0.15
PLANE_MIN_POINTS = 30
PLANE_MIN_INLIERS = 0.2
FAR_DEPTH_M = 1e4
REGISTRATION_STEP = 8  # visual pixels between exactly solved points of the plane registration


@dataclass(frozen=True)
class FuseConfig:
    size: int = 160
    fit: str = "letterbox"
    thermal_range_k: tuple[float, float] | None = (273.15, 333.15)  # None: per-frame 1-99 % stretch
    thermal_depth: str = "plane"
    thermal_densify: int = 3
    lidar_render: str = "intensity"
    lidar_intensity_max: float = 255.0
    lidar_max_range: float = 80.0
    lidar_densify: int = 1

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["thermal_range_k"] = None if self.thermal_range_k is None else list(self.thermal_range_k)
        return d


@dataclass(frozen=True)
class Fit:
    """Map from visual pixels (continuous coordinates) to the output raster: X = x * sx + ox.

    new_w, new_h: the resized visual image; ox, oy: where its top-left corner lands (may be < 0: crop).
    """

    size: int
    sx: float
    sy: float
    ox: int
    oy: int
    new_w: int
    new_h: int

    @property
    def content(self) -> tuple[int, int, int, int]:
        """Output pixels covered by the image: x0, y0, x1, y1 (clipped to the raster)."""
        return (max(0, self.ox), max(0, self.oy), min(self.size, self.ox + self.new_w),
                min(self.size, self.oy + self.new_h))

    def boxes(self, xyxy: np.ndarray) -> np.ndarray:
        """(N, 4) visual-pixel boxes -> output boxes, clipped to the content. -> (N, 4)"""
        b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4).copy()
        b[:, [0, 2]] = b[:, [0, 2]] * self.sx + self.ox
        b[:, [1, 3]] = b[:, [1, 3]] * self.sy + self.oy
        x0, y0, x1, y1 = self.content
        b[:, [0, 2]] = np.clip(b[:, [0, 2]], x0, x1)
        b[:, [1, 3]] = np.clip(b[:, [1, 3]], y0, y1)
        return b

    def camera(self, K: np.ndarray) -> np.ndarray:
        """Intrinsics of the output raster (pixel centres at integers, as K). -> (3, 3)"""
        K2 = np.array(K, dtype=np.float64)
        K2[0, 0] *= self.sx
        K2[0, 1] *= self.sx
        K2[0, 2] = self.sx * (K[0, 2] + 0.5) + self.ox - 0.5
        K2[1, 1] *= self.sy
        K2[1, 2] = self.sy * (K[1, 2] + 0.5) + self.oy - 0.5
        return K2

    def apply(self, channel: np.ndarray) -> np.ndarray:
        """Resize (INTER_AREA) and place one (H, W) channel on the size x size raster (0 outside)."""
        import cv2

        small = cv2.resize(channel, (self.new_w, self.new_h), interpolation=cv2.INTER_AREA)
        out = np.zeros((self.size, self.size), dtype=small.dtype)
        x0, y0, x1, y1 = self.content
        out[y0:y1, x0:x1] = small[y0 - self.oy: y1 - self.oy, x0 - self.ox: x1 - self.ox]
        return out


def make_fit(width: int, height: int, size: int, mode: str) -> Fit:
    if mode == "stretch":
        return Fit(size, size / width, size / height, 0, 0, size, size)
    if mode not in ("letterbox", "crop"):
        raise ValueError(f"fit must be letterbox, crop or stretch, got {mode!r}")
    s = min(size / width, size / height) if mode == "letterbox" else max(size / width, size / height)
    nw, nh = max(1, round(width * s)), max(1, round(height * s))
    return Fit(size, nw / width, nh / height, (size - nw) // 2, (size - nh) // 2, nw, nh)


# ------------------------------------------------------------------------------------------ geometry

_RAYS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def pixel_rays(cam: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted normalized coordinates (x/z, y/z) of every pixel centre, each (H*W,) float64 (cached)."""
    import cv2

    key = (cam.width, cam.height, np.asarray(cam.K).tobytes(), np.asarray(cam.dist, float).tobytes())
    if key not in _RAYS:
        u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
        pts = np.stack([u.ravel(), v.ravel()], 1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
        n = cv2.undistortPoints(pts, cam.K, cam.dist, None, None, None, crit).reshape(-1, 2)
        if len(_RAYS) >= 2:
            _RAYS.clear()
        _RAYS[key] = (np.ascontiguousarray(n[:, 0]), np.ascontiguousarray(n[:, 1]))
    return _RAYS[key]


_GRIDS: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[int, int]]] = {}


def coarse_rays(cam: CameraModel, step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                       tuple[int, int]]:
    """Rays of a coarse grid spanning the image corner to corner, and the maps that upsample it.

    Returns xn, yn ((hs*ws,) normalized coordinates of grid points at u = j*(W-1)/(ws-1),
    v = i*(H-1)/(hs-1)), gx, gy ((H, W) float32 grid coordinates of every pixel, for
    ``cv2.remap`` with bilinear interpolation: exact at the grid points and the borders)
    and the grid shape (hs, ws).
    """
    import cv2

    key = (cam.width, cam.height, np.asarray(cam.K).tobytes(), np.asarray(cam.dist, float).tobytes(), step)
    if key not in _GRIDS:
        W, H = cam.width, cam.height
        ws, hs = -(-(W - 1) // step) + 1, -(-(H - 1) // step) + 1
        u, v = np.meshgrid(np.linspace(0, W - 1, ws), np.linspace(0, H - 1, hs))
        pts = np.stack([u.ravel(), v.ravel()], 1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
        n = cv2.undistortPoints(pts, cam.K, cam.dist, None, None, None, crit).reshape(-1, 2)
        gx = np.broadcast_to((np.arange(W) * ((ws - 1) / max(W - 1, 1))).astype(np.float32), (H, W))
        gy = np.broadcast_to((np.arange(H) * ((hs - 1) / max(H - 1, 1))).astype(np.float32)[:, None], (H, W))
        if len(_GRIDS) >= 2:
            _GRIDS.clear()
        _GRIDS[key] = (np.ascontiguousarray(n[:, 0]), np.ascontiguousarray(n[:, 1]), np.ascontiguousarray(gx),
                       np.ascontiguousarray(gy), (hs, ws))
    return _GRIDS[key]


def fit_plane(points: np.ndarray, seed: int, iterations: int = 64,
              threshold: float = PLANE_THRESHOLD_M) -> tuple[np.ndarray, float] | None:
    """RANSAC plane n . p + d = 0 (|n| = 1) through (N, 3) points, refined by least squares on the inliers.

    Returns (n (3,), d) with the camera origin on the positive side (d > 0), or None.
    """
    n_pts = points.shape[0]
    if n_pts < PLANE_MIN_POINTS:
        return None
    rng = np.random.default_rng(seed)
    sample = points if n_pts <= 2000 else points[rng.choice(n_pts, 2000, replace=False)]
    tri = sample[rng.integers(0, sample.shape[0], (iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-9
    if not ok.any():
        return None
    normals = normals[ok] / norms[ok, None]
    ds = -np.einsum("ij,ij->i", normals, tri[ok, 0])
    dist = np.abs(sample @ normals.T + ds)  # (S, iterations)
    counts = (dist < threshold).sum(axis=0)
    best = int(np.argmax(counts))
    n, d = normals[best], ds[best]
    inliers = points[np.abs(points @ n + d) < threshold]
    if inliers.shape[0] < max(PLANE_MIN_POINTS, PLANE_MIN_INLIERS * n_pts):
        return None
    centre = inliers.mean(axis=0)
    _, _, vt = np.linalg.svd(inliers - centre, full_matrices=False)
    n = vt[2]
    d = -float(n @ centre)
    if d < 0:
        n, d = -n, -d
    return n, d


def plane_depth(xn: np.ndarray, yn: np.ndarray, n: np.ndarray, d: float) -> np.ndarray:
    """Camera z where each ray (xn, yn, 1) meets the plane n . p + d = 0; FAR_DEPTH_M where it does not."""
    denom = n[0] * xn + n[1] * yn + n[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = -d / denom
    z[~(z > 0.05) | ~np.isfinite(z)] = FAR_DEPTH_M
    return z


def thermal_maps(calib: Calibration, z: np.ndarray, xn: np.ndarray,
                 yn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each visual pixel's scene point lands in the thermal image. z, xn, yn: (H*W,) -> map_x, map_y."""
    assert calib.thermal is not None and calib.T_visual_thermal is not None
    T_tv = np.linalg.inv(np.asarray(calib.T_visual_thermal, dtype=np.float64))
    R, t = T_tv[:3, :3], T_tv[:3, 3]
    X, Y = xn * z, yn * z
    xt = R[0, 0] * X + R[0, 1] * Y + R[0, 2] * z + t[0]
    yt = R[1, 0] * X + R[1, 1] * Y + R[1, 2] * z + t[1]
    zt = R[2, 0] * X + R[2, 1] * Y + R[2, 2] * z + t[2]
    behind = zt <= pj.MIN_DEPTH
    zt[behind] = 1.0
    cam = calib.thermal
    u, v = pj._pixels(xt, yt, zt, np.asarray(cam.K, dtype=np.float64), cam.dist)
    u[behind] = -1e6
    v[behind] = -1e6
    return u.astype(np.float32), v.astype(np.float32)


# ------------------------------------------------------------------------------------------ per frame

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
    from artuga.datasets.capture import CaptureLayout
    from artuga.fusion.clouds import read_cloud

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
    proj = pj.project_cloud(cloud.xyz, calib.T_visual_lidar, K_out, vis_cam.dist, config.size, config.size)
    lidar = pj.render(proj, config.lidar_render, cloud.intensity, bits=8, max_range=config.lidar_max_range,
                      intensity_max=config.lidar_intensity_max, densify=config.lidar_densify)
    x0, y0, x1, y1 = fit.content
    mask = np.zeros_like(lidar)
    mask[y0:y1, x0:x1] = 1
    lidar *= mask

    # thermal registered through the scene depth
    cam_pts = pj.transform_points(calib.T_visual_lidar, cloud.xyz) if len(cloud) else np.zeros((0, 3))
    cam_pts = cam_pts[cam_pts[:, 2] > pj.MIN_DEPTH]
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
        full = pj.project_cloud(cloud.xyz, calib.T_visual_lidar, vis_cam.K, vis_cam.dist, vis_cam.width,
                                vis_cam.height)
        pix, win = pj.zbuffer(full.uv, full.depth, vis_cam.width, vis_cam.height)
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


# ------------------------------------------------------------------------------------------ whole capture

def config_fingerprint(config: FuseConfig, capture: Path) -> dict[str, Any]:
    return {"capture": str(Path(capture).resolve()), **config.to_dict()}


def valid_output_image(path: Path, size: int) -> bool:
    """True when ``path`` decodes as a size x size 3-channel 8-bit PNG (a finished frame)."""
    import cv2

    if not path.is_file():
        return False
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    return img is not None and img.dtype == np.uint8 and img.shape == (size, size, 3)


def read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


CONFIG_NAME = "fuse_config.json"
REPORT_NAME = "fuse_report.json"
SKIPPED_NAME = "skipped.csv"

_WORKER: dict[str, Any] = {}


def _init_worker(calib: Calibration, root: str, out: str, config: FuseConfig) -> None:
    import cv2

    cv2.setNumThreads(1)
    _WORKER.update(calib=calib, root=Path(root), out=Path(out), config=config)


def _work(job: tuple[str, float | None]) -> FrameResult:
    """Fuse one frame in a worker; never raises for a bad modality (returns status skipped)."""
    import cv2
    from artuga.core.io import write_bytes_atomic

    frame, altitude = job
    calib: Calibration = _WORKER["calib"]
    config: FuseConfig = _WORKER["config"]
    target = _WORKER["out"] / "images" / f"{frame}.png"
    if valid_output_image(target, config.size):
        return FrameResult(frame, "done")
    try:
        fused, result = fuse_frame(calib, _WORKER["root"], frame, altitude, config)
    except DataError as exc:
        return FrameResult(frame, "skipped", reason=str(exc))
    ok, buf = cv2.imencode(".png", fused)
    if not ok:
        return FrameResult(frame, "skipped", reason=f"{target}: cannot encode PNG")
    write_bytes_atomic(target, buf.tobytes())
    return result


def list_frames(root: Path) -> tuple[list[str], dict[str, float]]:
    """Frame stems (frames.csv order, else visual/*.png sorted) and their altitude_m where known."""
    import pandas as pd
    from artuga.datasets.capture import CaptureLayout

    layout = CaptureLayout(root)
    if layout.frames.is_file():
        try:
            df = pd.read_csv(layout.frames, dtype={"frame": str})
        except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise DataError(f"cannot parse CSV ({str(exc).splitlines()[0]})", layout.frames) from exc
        if "frame" not in df.columns:
            raise DataError("missing column frame", layout.frames)
        if df["frame"].isna().any():
            i = int(np.flatnonzero(df["frame"].isna().to_numpy())[0])
            raise DataError(f"row {i + 2}: frame is empty", layout.frames)
        if df["frame"].duplicated().any():
            i = int(np.flatnonzero(df["frame"].duplicated().to_numpy())[0])
            raise DataError(f"row {i + 2}: frame {df['frame'].iloc[i]!r} is listed twice", layout.frames)
        for i, name in enumerate(df["frame"]):
            if "/" in name or "\\" in name or name in (".", ".."):
                raise DataError(f"row {i + 2}: frame {name!r} is not a file stem", layout.frames)
        alt: dict[str, float] = {}
        if "altitude_m" in df.columns:
            values = pd.to_numeric(df["altitude_m"], errors="coerce")
            alt = {f: float(a) for f, a in zip(df["frame"], values, strict=True) if np.isfinite(a)}
        return list(df["frame"]), alt
    visual = root / "visual"
    if not visual.is_dir():
        raise DataError("neither frames.csv nor visual/ found (not a capture folder, docs/formats.md#capture)", root)
    return sorted(p.stem for p in visual.glob("*.png")), {}


def read_ground_truth(root: Path) -> dict[str, tuple[np.ndarray, int]] | None:
    """frame -> (box (4,), objectness) from ground_truth.csv, or None without the file."""
    import pandas as pd
    from artuga.datasets.capture import CaptureLayout

    path = CaptureLayout(root).ground_truth
    if not path.is_file():
        return None
    try:
        df = pd.read_csv(path, dtype={"frame": str})
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot parse CSV ({str(exc).splitlines()[0]})", path) from exc
    need = ["frame", "xmin", "ymin", "xmax", "ymax", "objectness"]
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise DataError(f"missing columns {missing}", path)
    out: dict[str, tuple[np.ndarray, int]] = {}
    for i, row in enumerate(df.itertuples(index=False)):
        try:
            obj = int(float(row.objectness))
            box = np.array([row.xmin, row.ymin, row.xmax, row.ymax], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DataError(f"row {i + 2}: objectness/box is not a number", path) from exc
        if obj not in (0, 1):
            raise DataError(f"row {i + 2}: objectness must be 0 or 1", path)
        if obj == 1 and (not np.all(np.isfinite(box)) or box[2] < box[0] or box[3] < box[1]):
            raise DataError(f"row {i + 2}: a positive needs a finite box with xmin <= xmax, ymin <= ymax", path)
        out[str(row.frame)] = (box, obj)
    return out


def fuse_capture(capture: str | Path, out: str | Path, config: FuseConfig, workers: int = 1,
                 strict: bool = False, overwrite: bool = False, progress=None, warn=None) -> dict[str, Any]:
    """Fuse every frame of ``capture`` into the dataset folder ``out`` (resumable); return a summary.

    progress(iterable, total) wraps the result stream (a progress bar); warn(msg) reports one line.
    """
    import multiprocessing
    import shutil
    import time
    from concurrent.futures import ProcessPoolExecutor

    import pandas as pd
    from artuga.core.errors import OutputError
    from artuga.core.io import write_text_atomic
    from artuga.datasets.capture import CaptureLayout
    from artuga.datasets.fused import LABEL_COLUMNS, DatasetInfo, write_dataset_info, write_labels
    from artuga.fusion.calibration import load_calibration

    t0 = time.perf_counter()
    root = Path(capture)
    out = Path(out)
    warn = warn or (lambda _m: None)
    if not root.is_dir():
        raise DataError("capture folder not found", root)
    layout = CaptureLayout(root)
    calib = load_calibration(layout.calibration)
    if calib.thermal is None:
        raise DataError("thermal camera is missing (fuse registers thermal into the visual camera)",
                        layout.calibration)
    frames, altitude = list_frames(root)
    if not frames:
        raise DataError("no frames to fuse", root)
    truth = read_ground_truth(root)

    fingerprint = config_fingerprint(config, root)
    r_out, r_root = out.resolve(), root.resolve()
    if r_out == r_root or r_out in r_root.parents or r_root in r_out.parents:
        raise OutputError("the output folder must not contain, or be inside, the capture", out)
    if out.exists() and not out.is_dir():
        raise OutputError("exists and is not a folder", out)
    if out.is_dir() and any(out.iterdir()):
        previous = read_json(out / CONFIG_NAME)
        if previous is None:
            # never delete a folder we did not write, even with --overwrite
            raise OutputError("folder is not empty and is not an artuga fuse output (choose another --out)", out)
        if previous != fingerprint:
            if not overwrite:
                raise OutputError("folder was fused from another capture or with other options (use --overwrite "
                                  "to replace it)", out)
            shutil.rmtree(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / CONFIG_NAME, json.dumps(fingerprint, indent=2) + "\n")
    for stale in (out / "images").glob(".*.partial*"):
        stale.unlink(missing_ok=True)  # left by an interrupted run: never trusted

    jobs = [(f, altitude.get(f)) for f in frames]
    results: list[FrameResult] = []
    stream: Any
    if workers <= 1:
        _init_worker(calib, str(root), str(out), config)
        stream = map(_work, jobs)
        pool = None
    else:
        ctx = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                                   initargs=(calib, str(root), str(out), config))
        stream = pool.map(_work, jobs, chunksize=4)
    try:
        for result in (progress(stream, len(jobs)) if progress else stream):
            results.append(result)
            for w in result.warnings:
                warn(f"frame {result.frame}: {w}")
            if result.status == "skipped":
                if strict:
                    raise DataError(f"frame {result.frame}: {result.reason} (--strict)")
                warn(f"frame {result.frame} skipped: {result.reason}")
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

    fit = make_fit(calib.visual.width, calib.visual.height, config.size, config.fit)
    rows = []
    unlabeled = 0
    emptied = 0
    for r in results:
        if r.status == "skipped":
            continue
        rel = f"images/{r.frame}.png"
        if truth is None or r.frame not in truth:
            unlabeled += truth is not None
            rows.append({"image": rel, "xmin": np.nan, "ymin": np.nan, "xmax": np.nan, "ymax": np.nan,
                         "objectness": 0})
            continue
        box, obj = truth[r.frame]
        if obj == 1:
            b = fit.boxes(box[None])[0]
            if (b[2] - b[0]) * (b[3] - b[1]) <= 0:
                obj = 0
                emptied += 1
        if obj == 1:
            rows.append({"image": rel, "xmin": b[0], "ymin": b[1], "xmax": b[2], "ymax": b[3], "objectness": 1})
        else:
            rows.append({"image": rel, "xmin": np.nan, "ymin": np.nan, "xmax": np.nan, "ymax": np.nan,
                         "objectness": 0})
    if truth is None:
        warn(f"{layout.ground_truth} not found: every image is labelled negative (objectness 0) until "
             "annotated (artuga annotate)")
    if unlabeled:
        warn(f"{unlabeled} frames have no row in {layout.ground_truth}: labelled negative")
    if emptied:
        warn(f"{emptied} boxes fall outside the {config.fit} raster: labelled negative")
    skipped = [r for r in results if r.status == "skipped"]
    write_text_atomic(out / SKIPPED_NAME, "frame,reason\n" + "".join(
        f"{r.frame},\"{r.reason.replace(chr(34), chr(39))}\"\n" for r in skipped))
    labels = pd.DataFrame(rows, columns=LABEL_COLUMNS)
    previous_labels = out / "labels.csv"
    if previous_labels.is_file():  # a resumed run keeps the split `artuga split` assigned
        try:
            old = pd.read_csv(previous_labels, dtype={"image": str, "split": str})
        except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError):
            old = None
        if old is not None and "split" in old.columns and "image" in old.columns:
            split = dict(zip(old["image"], old["split"], strict=True))
            labels["split"] = [split.get(i, "train") if isinstance(split.get(i), str) else "train"
                               for i in labels["image"]]
    write_labels(out / "labels.csv", labels)
    counts = {"images": len(rows), "positives": int(sum(r["objectness"] for r in rows)),
              "negatives": int(sum(1 - r["objectness"] for r in rows)), "skipped": len(skipped)}
    planes = {k: sum(1 for r in results if r.plane == k) for k in ("lidar", "altitude", "infinity")}
    info = DatasetInfo(out.name, (config.size, config.size), ["visual", "thermal", "lidar"], {
        "source": str(root.resolve()), "counts": counts, "lidar_encoding": config.lidar_render,
        "fuse": {**config.to_dict(), "thermal_units": "kelvin" if config.thermal_range_k else "auto",
                 "labels": "ground_truth.csv" if truth is not None else "none"}})
    write_dataset_info(out, info)
    seconds = time.perf_counter() - t0
    fused_now = sum(1 for r in results if r.status == "fused")
    report = {"capture": str(root), "out": str(out), "frames": len(frames), "fused": fused_now,
              "resumed": sum(1 for r in results if r.status == "done"), "skipped": len(skipped),
              "skipped_frames": [{"frame": r.frame, "reason": r.reason} for r in skipped],
              "thermal_plane": planes, "counts": counts, "workers": workers, "seconds": round(seconds, 3),
              "fps": round(fused_now / seconds, 3) if seconds > 0 else None}
    write_text_atomic(out / REPORT_NAME, json.dumps(report, indent=2) + "\n")
    return report
