"""Extrinsic calibration of the rig from views of the ArTuga pad (``artuga calibrate extrinsics``).

The target is the ArTuga landing pad (:mod:`artuga.geometry.marker`): a PAD_SIZE square
raised PAD_HEIGHT above the ground, whose top carries the nested ArUco marker
(DICT_5X5_50 ids 0 and 3, printed on white retro-reflective sheeting inside a grey
retro-reflective ring) and five heated elements (four in the ring corners, a fifth
in the middle of the +x edge).

Per view (the capture's frames, :func:`artuga.datasets.capture.list_frames`) the pad pose
is measured in each sensor by the marker detectors:

- visual (:mod:`artuga.fusion.marker_visual`): the ArUco corners (sub-pixel) -> PnP,
  refined on the marker's straight edges;
- thermal (:mod:`artuga.fusion.marker_thermal`): the five heated elements (the fifth,
  midway between two others, fixes the orientation) -> PnP;
- LiDAR (:mod:`artuga.fusion.marker_lidar`): the pad-top plane and the pattern of
  retro-reflective returns on it.

The extrinsics are then solved over all usable views (:mod:`artuga.fusion.extrinsics_solve`),
outlier views rejected; views that failed are measured again from the solved extrinsics
and, if any now succeed, the solve is repeated. Intrinsics come from the capture's
calibration.yaml, whose extrinsics are only the starting guess.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from artuga.core.errors import DataError
from artuga.datasets.capture import CaptureLayout, list_frames
from artuga.fusion.extrinsics_solve import MIN_VIEWS, View, solve_consensus, solve_lidar, solve_thermal
from artuga.fusion.frame import frame_seed
from artuga.fusion.marker_lidar import fit_lidar
from artuga.fusion.marker_pose import pad_top_plane, reprojection_rms
from artuga.fusion.marker_thermal import detect_thermal, read_thermal_kelvin
from artuga.fusion.marker_visual import detect_visual
from artuga.geometry.calibration import Calibration, load_calibration
from artuga.geometry.camera import CameraModel
from artuga.geometry.se3 import apply, invert

MAX_VISUAL_RMS_PX = 1.0  # the visual pad pose is the reference for both extrinsics


@dataclass
class ExtrinsicsResult:
    """The solved calibration (the capture's intrinsics, solved extrinsics), every view, and a summary."""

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
    temp = read_thermal_kelvin(layout.thermal(view.frame))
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
    from artuga.datasets.clouds import read_cloud

    try:
        cloud = read_cloud(layout.lidar(view.frame))
    except DataError as exc:
        view.reasons["lidar"] = str(exc).split(": ", 1)[-1]
        return
    view.lidar, reason = fit_lidar(cloud.xyz, cloud.intensity, invert(T_vl) @ view.visual.T_cam_pad,  # type: ignore[union-attr]
                                   frame_seed(view.frame))
    if view.lidar is None:
        view.reasons["lidar"] = reason
    else:
        view.reasons.pop("lidar", None)


def _measure_visual(view: View, layout: CaptureLayout, cam: CameraModel) -> None:
    """Fill view.visual (or the reason it cannot be measured) from the visual image."""
    img = cv2.imread(str(layout.visual(view.frame)), cv2.IMREAD_COLOR)
    if img is None:
        view.reasons["visual"] = "visual image unreadable"
        return
    view.visual, reason = detect_visual(img, cam)
    if view.visual is not None and view.visual.rms_px > MAX_VISUAL_RMS_PX:
        view.residuals["visual_px"] = view.visual.rms_px
        view.visual, reason = None, f"visual pose fit poor (RMS {view.visual.rms_px:.2f} px)"
    if view.visual is None:
        view.reasons["visual"] = reason


def _residuals(views: list[View], thermal_cam: CameraModel, T_vt: np.ndarray, T_vl: np.ndarray) -> None:
    """Each view's residuals under the solved extrinsics (view.residuals)."""
    for v in views:
        if v.visual is None:
            continue
        Tv = v.visual.T_cam_pad
        v.residuals["visual_px"] = v.visual.rms_px
        if v.thermal is not None:
            v.residuals["thermal_px"] = reprojection_rms(thermal_cam, invert(T_vt) @ Tv, v.thermal.object_points,
                                                         v.thermal.image_points)
        if v.lidar is not None:
            n, h = pad_top_plane(Tv)
            d = apply(T_vl, v.lidar.top_points) @ n - h
            v.residuals["lidar_plane_m"] = float(np.sqrt(np.mean(d ** 2)))
            v.residuals["lidar_centre_m"] = float(np.linalg.norm(
                apply(T_vl @ v.lidar.T_lidar_pad, np.zeros((1, 3))) - Tv[:3, 3]))


def calibrate_extrinsics(capture: str | Path, progress=None) -> ExtrinsicsResult:
    """Solve T_visual_lidar and T_visual_thermal from a capture of the ArTuga pad (docs/formats.md#capture).

    Intrinsics come from the capture's calibration.yaml; its extrinsics are used only as
    the starting guess (to find the pad in the thermal image and in the cloud).
    progress(iterable, total) wraps the frames (a progress bar).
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
    names, _ = list_frames(root)
    if not names:
        raise DataError("no frames in the capture", root)
    thermal_cam = calib0.thermal
    T_vt, T_vl = calib0.T_visual_thermal, calib0.T_visual_lidar
    views: list[View] = []
    for name in (names if progress is None else progress(names, len(names))):
        view = View(name)
        views.append(view)
        _measure_visual(view, layout, calib0.visual)
        if view.visual is not None:
            _measure_thermal(view, layout, thermal_cam, T_vt)
            _measure_lidar(view, layout, T_vl)

    n_th = sum(v.thermal is not None for v in views if v.visual is not None)
    n_li = sum(v.lidar is not None for v in views if v.visual is not None)
    if n_th < MIN_VIEWS or n_li < MIN_VIEWS:
        raise DataError(f"only {n_th} views usable for thermal and {n_li} for LiDAR (need {MIN_VIEWS} each)", root)

    def solve_both() -> tuple[np.ndarray, list[View], np.ndarray, list[View]]:
        T_vt, th = solve_consensus(views, "thermal", lambda vs, T0: solve_thermal(vs, thermal_cam, T0), root)
        T_vl, li = solve_consensus(views, "lidar", lambda vs, T0: solve_lidar(vs), root)
        return T_vt, th, T_vl, li

    T_vt, th_views, T_vl, li_views = solve_both()
    # a second look at the views that failed, from the extrinsics solved on the others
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
        T_vt, th_views, T_vl, li_views = solve_both()

    th_set, li_set = {v.frame for v in th_views}, {v.frame for v in li_views}
    for v in views:
        v.used = {"thermal": v.frame in th_set, "lidar": v.frame in li_set}
    _residuals(views, thermal_cam, T_vt, T_vl)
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
