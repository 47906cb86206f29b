"""Import calibrations from KITTI, ROS camera_info and PJLab SensorsCalibration JSON; export to OpenCV.

KITTI ``calib.txt`` (object / raw devkits)
    ``P2`` (3x4, rectified camera 2), ``R0_rect`` (3x3), ``Tr_velo_to_cam`` (3x4).
    The devkit projects a Velodyne point x as u ~ P2 . R0_rect . Tr_velo_to_cam . x.
    P2 = [K | p] with K upper triangular; writing p = K t (t = K^-1 p, the offset of
    camera 2 from the reference camera, about 6 cm in x) folds P2's translation into
    the extrinsic::

        T_visual_lidar = [[I, t], [0, 1]] . [[R0_rect, 0], [0, 1]] . [[Tr_velo_to_cam], [0, 0, 0, 1]]

    so that K . (T_visual_lidar . x)[:3] = P2 . R0_rect . Tr_velo_to_cam . x exactly:
    projecting with ``visual.K = P2[:, :3]``, no distortion and ``T_visual_lidar``
    reproduces the devkit. The camera z is then the rectified z plus t_z (P2[2, 3],
    about 5 mm on KITTI). KITTI calib files carry no image size: give ``--image-size``.
ROS ``camera_info`` YAML (camera_calibration_parsers)
    ``image_width``, ``image_height``, ``camera_matrix.data`` (9), ``distortion_model``
    (plumb_bob or rational_polynomial) and ``distortion_coefficients.data`` (4, 5, 8,
    12 or 14). The same parsers' ``.ini`` format (``[image]`` width/height, then
    ``camera matrix`` and ``distortion`` rows) is read too. The file holds no
    extrinsic: ``T_visual_lidar`` is the identity unless one is given (``extrinsic``).
PJLab SensorsCalibration JSON
    ``*-intrinsic.json`` (``param.cam_K.data``, ``param.cam_dist.data``,
    ``img_dist_w/h``) and ``*-extrinsic.json`` (``param.sensor_calib.data``, 4x4
    LiDAR -> camera).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from artuga.core.errors import DataError
from artuga.core.io import atomic_path
from artuga.fusion.options import KITTI_CAMERA
from artuga.geometry.calibration import ROTATION_TOL, Calibration, calibration_from_dict, camera_from_dict
from artuga.geometry.camera import CameraModel


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise DataError("file not found", path) from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read ({exc})", path) from exc


def _validated(d: dict[str, Any], path: Path) -> Calibration:
    """Run the calibration.yaml validation on an imported rig (so an import never writes a bad file)."""
    return calibration_from_dict(d, path)


# --------------------------------------------------------------------------- KITTI

def parse_kitti_calib(path: str | Path) -> dict[str, np.ndarray]:
    """Read ``KEY: v1 v2 ...`` lines into flat float arrays (KITTI object and raw formats)."""
    path = Path(path)
    out: dict[str, np.ndarray] = {}
    for lineno, line in enumerate(_read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        key, sep, rest = line.partition(":")
        if not sep:
            raise DataError(f"line {lineno} is not 'KEY: values'", path)
        try:
            out[key.strip()] = np.array([float(v) for v in rest.split()])
        except ValueError:
            if key.strip() in ("calib_time",):
                continue
            raise DataError(f"{key.strip()} has a non-numeric value (line {lineno})", path) from None
    return out


def _kitti_matrix(values: dict[str, np.ndarray], key: str, shape: tuple[int, int], path: Path) -> np.ndarray:
    if key not in values:
        raise DataError(f"{key} is missing", path)
    v = values[key]
    if v.size != shape[0] * shape[1]:
        raise DataError(f"{key} must have {shape[0] * shape[1]} values, got {v.size}", path)
    if not np.all(np.isfinite(v)):
        raise DataError(f"{key} has non-finite values", path)
    return v.reshape(shape)


def kitti_to_transform(P2: np.ndarray, R0: np.ndarray, Tr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fold P2's translation into the extrinsic. P2: (3, 4); R0: (3, 3); Tr: (3, 4) -> K (3, 3), T (4, 4)."""
    K = np.array(P2[:, :3], dtype=np.float64)
    t = np.linalg.solve(K, P2[:, 3])
    A = np.eye(4)
    A[:3, 3] = t
    R = np.eye(4)
    R[:3, :3] = R0
    V = np.eye(4)
    V[:3, :] = Tr
    return K, A @ R @ V


def calibration_from_kitti(path: str | Path, width: int, height: int, camera: str = KITTI_CAMERA) -> Calibration:
    """Calibration (visual = the rectified camera of ``camera``) from a KITTI calib.txt."""
    path = Path(path)
    values = parse_kitti_calib(path)
    P = _kitti_matrix(values, camera, (3, 4), path)
    R0_key = "R0_rect" if "R0_rect" in values else "R_rect" if "R_rect" in values else "R0_rect"
    R0 = _kitti_matrix(values, R0_key, (3, 3), path)
    tr_key = "Tr_velo_to_cam" if "Tr_velo_to_cam" in values else "Tr_velo_cam" if "Tr_velo_cam" in values \
        else "Tr_velo_to_cam"
    Tr = _kitti_matrix(values, tr_key, (3, 4), path)
    lower = abs(P[1, 0]) + abs(P[2, 0]) + abs(P[2, 1])
    if P[0, 0] <= 0 or P[1, 1] <= 0 or abs(P[2, 2] - 1) > 1e-9 or lower > 1e-9:
        raise DataError(f"{camera} must be [[fx,0,cx,a],[0,fy,cy,b],[0,0,1,c]]", path)
    for key, M in ((R0_key, R0), (tr_key, Tr[:, :3])):
        if np.abs(M @ M.T - np.eye(3)).max() > ROTATION_TOL or abs(np.linalg.det(M) - 1) > ROTATION_TOL:
            raise DataError(f"{key}: rotation block is not a rotation (R R^T != I or det R != 1)", path)
    K, T = kitti_to_transform(P, R0, Tr)
    d = {"visual": {"width": width, "height": height, "K": K.tolist(), "dist": [0.0] * 5},
         "T_visual_lidar": T.tolist()}
    return _validated(d, path)


# --------------------------------------------------------------------------- ROS camera_info

def _ros_block(data: dict[str, Any], key: str, path: Path) -> np.ndarray:
    block = data.get(key)
    if block is None:
        raise DataError(f"{key} is missing", path)
    values = block.get("data") if isinstance(block, dict) else block
    try:
        arr = np.asarray(values, dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        raise DataError(f"{key}.data is not numeric", path) from exc
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{key}.data has non-finite values", path)
    return arr


def parse_ros_ini(text: str, path: Path) -> dict[str, np.ndarray]:
    """camera_calibration_parsers INI: ``[image]`` width/height, ``[name]`` camera matrix, distortion, ...

    A line of words names a key, the lines of numbers after it are its values; ``#`` and
    ``;`` start comments.
    """
    out: dict[str, list[float]] = {}
    key: str | None = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line[0] in "#;" or (line.startswith("[") and line.endswith("]")):
            continue
        try:
            values = [float(v) for v in line.split()]
        except ValueError:
            key = line.lower()
            out[key] = []
            continue
        if key is None:
            raise DataError(f"line {lineno}: numbers before any key", path)
        out[key].extend(values)
    return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}


def _camera_from_ros_ini(path: Path, size: tuple[int, int] | None) -> CameraModel:
    values = parse_ros_ini(_read_text(path), path)
    for key in ("camera matrix",):
        if key not in values:
            raise DataError(f"'{key}' is missing", path)
    K = values["camera matrix"]
    if K.size != 9:
        raise DataError(f"'camera matrix' must have 9 values, got {K.size}", path)
    dist = values.get("distortion", np.zeros(5))
    if size is None:
        for key in ("width", "height"):
            if values.get(key) is None or values[key].size != 1:
                raise DataError(f"'{key}' is missing (or give --image-size)", path)
        size = (int(values["width"][0]), int(values["height"][0]))
    return camera_from_dict({"width": size[0], "height": size[1], "K": K.reshape(3, 3).tolist(),
                             "dist": dist.tolist()}, "camera", path)


def camera_from_ros(path: str | Path, size: tuple[int, int] | None = None) -> CameraModel:
    """The camera of a ROS camera_info YAML (or camera_calibration_parsers .ini) file.

    ``size`` (W, H) overrides image_width/height.
    """
    path = Path(path)
    if path.suffix.lower() == ".ini":
        return _camera_from_ros_ini(path, size)
    try:
        data = yaml.safe_load(_read_text(path))
    except yaml.YAMLError as exc:
        raise DataError(f"not valid YAML ({str(exc).splitlines()[0]})", path) from exc
    if not isinstance(data, dict):
        raise DataError("not a camera_info mapping", path)
    K = _ros_block(data, "camera_matrix", path)
    if K.size != 9:
        raise DataError(f"camera_matrix must have 9 values, got {K.size}", path)
    model = str(data.get("distortion_model", "plumb_bob"))
    if model not in ("plumb_bob", "rational_polynomial", ""):
        raise DataError(f"distortion_model {model!r} is not supported (plumb_bob, rational_polynomial)", path)
    dist = _ros_block(data, "distortion_coefficients", path) if "distortion_coefficients" in data \
        else np.zeros(5)
    if size is None:
        for key in ("image_width", "image_height"):
            if key not in data:
                raise DataError(f"{key} is missing (or give --image-size)", path)
        size = (data["image_width"], data["image_height"])
    return camera_from_dict({"width": size[0], "height": size[1], "K": K.reshape(3, 3).tolist(),
                             "dist": dist.tolist()}, "camera", path)


def calibration_from_ros(path: str | Path, size: tuple[int, int] | None = None,
                         T_visual_lidar: np.ndarray | None = None) -> Calibration:
    path = Path(path)
    cam = camera_from_ros(path, size)
    T = np.eye(4) if T_visual_lidar is None else np.asarray(T_visual_lidar, dtype=float)
    return _validated({"visual": cam.to_dict(), "T_visual_lidar": T.tolist()}, path)


# --------------------------------------------------------------------------- PJLab JSON and 4x4 files

def _json(path: Path) -> Any:
    try:
        return json.loads(_read_text(path))
    except json.JSONDecodeError as exc:
        raise DataError(f"not valid JSON ({exc.msg} at line {exc.lineno})", path) from exc


def _pjlab_param(data: Any, path: Path) -> dict[str, Any]:
    if isinstance(data, dict) and len(data) == 1 and isinstance(next(iter(data.values())), dict):
        data = next(iter(data.values()))
    if not isinstance(data, dict) or not isinstance(data.get("param"), dict):
        raise DataError("param is missing (not a SensorsCalibration JSON)", path)
    return data["param"]


def _pjlab_data(param: dict[str, Any], key: str, path: Path) -> np.ndarray:
    block = param.get(key)
    if not isinstance(block, dict) or "data" not in block:
        raise DataError(f"param.{key}.data is missing", path)
    try:
        return np.asarray(block["data"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DataError(f"param.{key}.data is not numeric", path) from exc


def camera_from_pjlab(path: str | Path, size: tuple[int, int] | None = None) -> CameraModel:
    """Camera from a PJLab ``*-intrinsic.json``; ``size`` overrides img_dist_w/h (which can be wrong)."""
    path = Path(path)
    param = _pjlab_param(_json(path), path)
    K = _pjlab_data(param, "cam_K", path)
    dist = _pjlab_data(param, "cam_dist", path).ravel() if "cam_dist" in param else np.zeros(5)
    if size is None:
        if "img_dist_w" not in param or "img_dist_h" not in param:
            raise DataError("param.img_dist_w/img_dist_h is missing (or give --image-size)", path)
        size = (param["img_dist_w"], param["img_dist_h"])
    return camera_from_dict({"width": size[0], "height": size[1], "K": K.tolist(), "dist": dist.tolist()},
                            "camera", path)


def read_transform(path: str | Path) -> np.ndarray:
    """A 4x4 (or 3x4) matrix from a PJLab extrinsic JSON, a JSON/YAML list (or {T: ...}), or 12/16 numbers
    in a text file. -> (4, 4)"""
    path = Path(path)
    text = _read_text(path)
    value: Any
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            value = text
    if isinstance(value, dict):
        try:
            param = _pjlab_param(value, path)
            value = _pjlab_data(param, "sensor_calib", path)
        except DataError:
            matrices = [v for v in value.values() if isinstance(v, list)]
            if len(matrices) != 1:
                raise DataError("expected one 4x4 matrix (a list of rows)", path) from None
            value = matrices[0]
    if isinstance(value, str):
        try:
            value = [float(v) for v in value.replace(",", " ").split()]
        except ValueError as exc:
            raise DataError("expected 12 or 16 numbers", path) from exc
    try:
        arr = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        raise DataError("matrix is not numeric", path) from exc
    if arr.size not in (12, 16):
        raise DataError(f"expected a 3x4 or 4x4 matrix, got {arr.size} values", path)
    T = np.eye(4)
    T[: arr.size // 4] = arr.reshape(-1, 4)
    return T


def calibration_from_pjlab(intrinsic: str | Path, extrinsic: str | Path,
                           size: tuple[int, int] | None = None) -> Calibration:
    cam = camera_from_pjlab(intrinsic, size)
    T = read_transform(extrinsic)
    return _validated({"visual": cam.to_dict(), "T_visual_lidar": T.tolist()}, Path(extrinsic))


# --------------------------------------------------------------------------- OpenCV FileStorage

def export_opencv(calib: Calibration, out: str | Path) -> None:
    """Write the rig as an OpenCV FileStorage file (.yml/.yaml/.xml/.json), atomically.

    Keys: image_width, image_height, camera_matrix, distortion_coefficients (the
    visual camera, as OpenCV's calibration samples name them), thermal_image_width,
    thermal_image_height, thermal_camera_matrix, thermal_distortion_coefficients,
    T_visual_lidar, T_visual_thermal (4x4 CV_64F).
    """
    import cv2

    out = Path(out)
    with atomic_path(out) as tmp:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        if not fs.isOpened():
            raise DataError("OpenCV cannot write here", out)

        def camera(prefix: str, cam: CameraModel) -> None:
            fs.write(f"{prefix}image_width", int(cam.width))
            fs.write(f"{prefix}image_height", int(cam.height))
            fs.write(f"{prefix}camera_matrix", np.asarray(cam.K, dtype=np.float64))
            dist = np.asarray(cam.dist, dtype=np.float64).reshape(1, -1)
            fs.write(f"{prefix}distortion_coefficients", dist)

        camera("", calib.visual)
        if calib.thermal is not None:
            camera("thermal_", calib.thermal)
        fs.write("T_visual_lidar", np.asarray(calib.T_visual_lidar, dtype=np.float64))
        if calib.T_visual_thermal is not None:
            fs.write("T_visual_thermal", np.asarray(calib.T_visual_thermal, dtype=np.float64))
        fs.release()
