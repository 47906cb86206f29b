"""Find the ArTuga marker in one frame's three sensors and carry every finding into the visual camera.

- visual: the marker's ArUco ids (:func:`visual_pose`: the calibration detector
  ``artuga.fusion.marker_visual.detect_visual``, else ``detect_aruco(at_border=True)``), a pose by PnP;
- LiDAR: the retro-reflective pattern and the pad plane (``lidar_search``), started from the
  visual pose when there is one and from every pad-sized patch of high returns (the plane
  RANSAC seeded with the frame's key, ``artuga.fusion.frame.frame_seed``, as fuse seeds its own);
- thermal: the five heaters in their asymmetric layout (``artuga.fusion.marker_thermal.detect_thermal``),
  searched around each pose the other two sensors found, else over the whole image (``thermal_search``).

The marker is ``artuga.geometry.marker``, the one definition the simulator and the extrinsic
calibration use.

Each pose becomes a :class:`~artuga.annotate.evidence.Finding` in the visual camera frame
through calibration.yaml (``T_visual_lidar``, ``T_visual_thermal``). Reading the files is
here too, so that a missing or unreadable sensor file is one DataError naming it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from artuga.annotate import lidar_search
from artuga.annotate.evidence import Finding
from artuga.core.errors import DataError
from artuga.datasets.capture import CaptureLayout
from artuga.fusion.frame import frame_seed
from artuga.fusion.marker_pose import CameraFit, solve_camera_pose
from artuga.fusion.marker_thermal import detect_thermal
from artuga.fusion.marker_visual import detect_aruco, detect_visual
from artuga.geometry import marker
from artuga.geometry.calibration import Calibration
from artuga.geometry.camera import CameraModel
from artuga.geometry.se3 import apply, invert

MAX_RMS_PX = 2.5  # a camera pose whose reprojection error exceeds this is not used
SAME_POSE_M = 0.05


@dataclass
class FrameData:
    """One frame's sensor data: visual (H, W[, 3]) uint8, thermal (h, w) float kelvin (None without a
    thermal camera), LiDAR points (N, 3) and intensity (N,)."""

    frame: str
    visual: np.ndarray
    thermal: np.ndarray | None
    xyz: np.ndarray
    intensity: np.ndarray


@dataclass
class Search:
    """What each sensor found (``notes``: one line per sensor) and the findings themselves."""

    findings: list[Finding] = field(default_factory=list)
    notes: dict[str, str] = field(default_factory=dict)


def missing_error(path: Path, what: str, where: str) -> DataError:
    """The one message for a sensor file a frame lacks."""
    return DataError(f"{where}{what} is missing (every frame needs its visual, thermal and LiDAR files)", path)


def _image(path: Path, what: str, where: str) -> np.ndarray:
    if not path.is_file():
        raise missing_error(path, what, where)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise DataError(f"{where}{what} cannot be decoded", path)
    return img


def read_frame(layout: CaptureLayout, frame: str, calib: Calibration, where: str = "") -> FrameData:
    """Read a frame's three files; ``where`` (e.g. 'frames.csv row 7: ') prefixes the error message."""
    from artuga.datasets.clouds import read_cloud

    vpath = layout.visual(frame)
    visual = _image(vpath, "visual image", where)
    if visual.dtype == np.uint16:
        visual = (visual >> 8).astype(np.uint8)
    if visual.shape[:2] != (calib.visual.height, calib.visual.width):
        raise DataError(f"{where}visual image is {visual.shape[1]}x{visual.shape[0]}, calibration.yaml says "
                        f"{calib.visual.width}x{calib.visual.height}", vpath)
    thermal = None
    if calib.thermal is not None:
        img = _image(layout.thermal(frame), "thermal image", where)
        img = img[..., 0] if img.ndim == 3 else img
        thermal = img.astype(np.float64) / 100.0 if img.dtype == np.uint16 else img.astype(np.float64)
    lpath = layout.lidar(frame)
    if not lpath.is_file():
        raise missing_error(lpath, "LiDAR cloud", where)
    try:
        cloud = read_cloud(lpath)
    except DataError as exc:
        raise DataError(f"{where}{str(exc).split(': ', 1)[-1]}", lpath) from exc
    intensity = cloud.intensity if cloud.intensity is not None else np.zeros(len(cloud.xyz))
    return FrameData(frame, visual, thermal, np.asarray(cloud.xyz, np.float64), np.asarray(intensity, np.float64))


def _quality(rms_px: float) -> float:
    """A camera pose's quality from its reprojection RMS: 1 up to 0.5 px, 0 at MAX_RMS_PX."""
    return float(np.clip(1.0 - (rms_px - 0.5) / (MAX_RMS_PX - 0.5), 0.0, 1.0))


def visual_pose(image: np.ndarray, cam: CameraModel) -> tuple[CameraFit | None, tuple[int, ...], str]:
    """Pad pose in the visual camera from the marker's ArUco ids: (fit, the ids it rests on, reason when None).

    The calibration detector (outer id, pose refined on the pattern's edges) first; else every id
    of the marker found, markers touching the image border included, down to the small inner
    marker alone (four corners: a looser pose, enough for a box).
    """
    fit, _ = detect_visual(image, cam)
    if fit is not None:
        return fit, (marker.OUTER_ID,), ""
    corners = detect_aruco(image, at_border=True)
    if not corners:
        return None, (), "no ArUco marker of the pad in the visual image"
    table = marker.aruco_object_points()
    ids = tuple(sorted(corners))
    fit = solve_camera_pose(np.concatenate([table[i] for i in ids]), np.concatenate([corners[i] for i in ids]), cam)
    if fit is None:
        return None, (), f"visual PnP on ArUco ids {ids} failed"
    return fit, ids, ""


def _visual(data: FrameData, calib: Calibration, out: Search) -> None:
    fit, ids, reason = visual_pose(data.visual, calib.visual)
    if fit is None:
        out.notes["visual"] = f"not found: {reason}"
        return
    if fit.rms_px > MAX_RMS_PX:
        out.notes["visual"] = f"not used: ArUco pose fits poorly (RMS {fit.rms_px:.2f} px)"
        return
    kind = "visual" if marker.OUTER_ID in ids else "visual_inner"
    detail = f"ArUco id{'s' if len(ids) > 1 else ''} {'+'.join(map(str, ids))}, RMS {fit.rms_px:.2f} px"
    out.findings.append(Finding(kind, fit.T_cam_pad, _quality(fit.rms_px), detail))
    out.notes["visual"] = detail


def _lidar(data: FrameData, calib: Calibration, out: Search) -> None:
    T_lv = invert(calib.T_visual_lidar)
    guesses = tuple(T_lv @ f.T_visual_pad for f in out.findings)
    found = lidar_search.search(data.xyz, data.intensity, frame_seed(data.frame), guesses)
    good = [f for f in found if f.score >= lidar_search.MIN_SCORE]
    if not good:
        best = f" (best pattern agreement {found[0].score:.2f}, needs {lidar_search.MIN_SCORE:.2f})" if found else ""
        out.notes["lidar"] = f"not found: no pad pattern in the retro-reflective returns{best}"
        return
    notes = []
    for f in good[:3]:
        q = float(np.clip((f.score - 0.84) / 0.08, 0.0, 1.0))  # a pad scores 0.92-0.98
        detail = f"pattern {f.score:.2f} on {f.n_points} returns"
        out.findings.append(Finding("lidar", calib.T_visual_lidar @ f.T_lidar_pad, q, detail))
        notes.append(detail)
    out.notes["lidar"] = "; ".join(notes)


def heaters_in_view(T_thermal_pad: np.ndarray, cam) -> bool:
    """True when all five heaters of a pad at this pose project into the thermal image, give or take one
    heater's width (a heater cut by the border still shows)."""
    pts = apply(T_thermal_pad, marker.heater_object_points())
    if (pts[:, 2] <= 0.05).any():
        return False
    uv = cam.project(pts)
    m = float(cam.K[0, 0]) * marker.HEATER_SIZE / float(pts[:, 2].min())
    return bool(((uv >= -m) & (uv <= [cam.width - 1 + m, cam.height - 1 + m])).all())


def _thermal(data: FrameData, calib: Calibration, out: Search) -> None:
    if data.thermal is None or calib.thermal is None or calib.T_visual_thermal is None:
        out.notes["thermal"] = "no thermal camera in calibration.yaml"
        return
    T_tv = invert(calib.T_visual_thermal)
    guesses: list[np.ndarray] = []
    for f in out.findings:
        if not any(np.linalg.norm(f.T_visual_pad[:3, 3] - g[:3, 3]) < SAME_POSE_M for g in guesses):
            guesses.append(f.T_visual_pad)
    fits, reason = [], "no pose from the other sensors to search around"
    if guesses:
        for T in guesses:
            if not heaters_in_view(T_tv @ T, calib.thermal):
                reason = "the heaters are not all in the thermal image"
                continue
            fit, reason = detect_thermal(data.thermal, calib.thermal, T_tv @ T)
            if fit is not None and not any(np.linalg.norm(fit.T_cam_pad[:3, 3] - g.T_cam_pad[:3, 3]) < SAME_POSE_M
                                           for g in fits):
                fits.append(fit)
    else:
        from artuga.annotate.thermal_search import search_heaters

        fit, reason = search_heaters(data.thermal, calib.thermal)
        fits = [fit] if fit is not None else []
    notes = []
    for fit in fits:
        if fit.rms_px > MAX_RMS_PX:
            notes.append(f"not used: heater pose fits poorly (RMS {fit.rms_px:.2f} px)")
            continue
        detail = f"5 heaters, RMS {fit.rms_px:.2f} px"
        out.findings.append(Finding("thermal", calib.T_visual_thermal @ fit.T_cam_pad, _quality(fit.rms_px),
                                    detail))
        notes.append(detail)
    out.notes["thermal"] = "; ".join(notes) if notes else f"not found: {reason}"


def find_marker(data: FrameData, calib: Calibration) -> Search:
    """Every finding of the pad in the frame's sensors, as poses in the visual camera frame."""
    out = Search()
    _visual(data, calib, out)
    _lidar(data, calib, out)
    _thermal(data, calib, out)
    return out
