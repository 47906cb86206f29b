"""calibration.yaml validation, KITTI / ROS / PJLab import, OpenCV export, `artuga calibrate`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from artuga.core.errors import DataError
from artuga.fusion.calib_import import (
    calibration_from_kitti,
    calibration_from_pjlab,
    calibration_from_ros,
    kitti_to_transform,
    parse_kitti_calib,
    read_transform,
)
from artuga.geometry.calibration import Calibration, calibration_from_dict, load_calibration
from artuga.geometry.camera import CameraModel


def rig_dict() -> dict:
    return {
        "visual": {"width": 640, "height": 480, "K": [[500, 0, 320], [0, 500, 240], [0, 0, 1]],
                   "dist": [0.1, -0.05, 0.001, 0.002, 0.0]},
        "thermal": {"width": 320, "height": 256, "K": [[300, 0, 160], [0, 300, 128], [0, 0, 1]],
                    "dist": [0, 0, 0, 0]},
        "T_visual_lidar": np.eye(4).tolist(),
        "T_visual_thermal": [[1, 0, 0, 0.05], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
    }


def test_roundtrip(tmp_path: Path) -> None:
    calib = calibration_from_dict(rig_dict())
    path = tmp_path / "calibration.yaml"
    calib.save(path)
    again = load_calibration(path)
    np.testing.assert_array_equal(again.visual.K, calib.visual.K)
    np.testing.assert_array_equal(again.thermal.dist, calib.thermal.dist)
    np.testing.assert_array_equal(again.T_visual_thermal, calib.T_visual_thermal)


def _rotz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def test_rotation_tolerance_is_1e4_as_spec() -> None:
    # docs/formats.md#calibration overrides the 1e-6: real files round to ~6 digits (PJLab is off by 9e-7)
    d = rig_dict()
    T = _rotz(0.3)
    T[0, 0] += 2e-5
    d["T_visual_lidar"] = T.tolist()
    calibration_from_dict(d)
    T[0, 0] += 1e-3
    d["T_visual_lidar"] = T.tolist()
    with pytest.raises(DataError, match="T_visual_lidar"):
        calibration_from_dict(d)


@pytest.mark.parametrize("key,value,match", [
    ("visual.K", [[500, 0, 320], [0, 500, 240]], "visual.K must have shape"),
    ("visual.K", [[-5, 0, 320], [0, 500, 240], [0, 0, 1]], "visual.K: focal"),
    ("visual.dist", [0.1, 0.2, 0.3], "visual.dist must have 4, 5, 8, 12 or 14"),
    ("visual.width", 0, "visual.width/height"),
    ("T_visual_lidar", np.diag([1, 1, -1, 1.0]).tolist(), "T_visual_lidar: rotation"),
    ("T_visual_lidar", [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "T_visual_lidar must have shape"),
    ("T_visual_thermal", (2 * np.eye(4)).tolist(), "T_visual_thermal: rotation"),
    ("T_visual_lidar", [[1, 0, 0, float("nan")], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "non-finite"),
])
def test_invalid_calibration_names_the_key(key: str, value, match: str) -> None:
    d = rig_dict()
    parts = key.split(".")
    target = d
    for p in parts[:-1]:
        target = target[p]
    target[parts[-1]] = value
    with pytest.raises(DataError, match=match):
        calibration_from_dict(d)


def test_kitti_fold_reproduces_devkit_projection(test_data: Path) -> None:
    path = test_data / "kitti/calib/000000.txt"
    values = parse_kitti_calib(path)
    P2 = values["P2"].reshape(3, 4)
    R0 = values["R0_rect"].reshape(3, 3)
    Tr = values["Tr_velo_to_cam"].reshape(3, 4)
    K, T = kitti_to_transform(P2, R0, Tr)
    rng = np.random.default_rng(0)
    x = np.c_[rng.uniform(5, 60, 100), rng.uniform(-20, 20, 100), rng.uniform(-2, 2, 100), np.ones(100)]
    R0h = np.eye(4)
    R0h[:3, :3] = R0
    Trh = np.vstack([Tr, [0, 0, 0, 1]])
    devkit = (P2 @ R0h @ Trh @ x.T).T
    ours = (K @ (T @ x.T)[:3]).T
    np.testing.assert_allclose(ours[:, :2] / ours[:, 2:], devkit[:, :2] / devkit[:, 2:], atol=1e-9)
    calib = calibration_from_kitti(path, 1224, 370)
    np.testing.assert_array_equal(calib.visual.K, P2[:, :3])
    assert calib.visual.width == 1224


def test_ros_camera_info(test_data: Path) -> None:
    calib = calibration_from_ros(test_data / "ros/camera_info/test_calibration.yaml")
    assert (calib.visual.width, calib.visual.height) == (640, 480)
    np.testing.assert_allclose(calib.visual.K, [[1168.68, 0, 295.015], [0, 1169.01, 252.247], [0, 0, 1]])
    np.testing.assert_allclose(calib.visual.dist, [-1.04482, 1.59252, -0.0196308, 0.0287906, 0])
    np.testing.assert_array_equal(calib.T_visual_lidar, np.eye(4))


@pytest.mark.parametrize("name,ncoef", [("calib5.ini", 5), ("calib8.ini", 8)])
def test_ros_ini(test_data: Path, name: str, ncoef: int) -> None:
    calib = calibration_from_ros(test_data / "ros/camera_info" / name)
    assert (calib.visual.width, calib.visual.height) == (640, 480)
    np.testing.assert_allclose(calib.visual.K, [[369.344588, 0, 320.739078], [0, 367.154330, 203.592450], [0, 0, 1]])
    assert calib.visual.dist.size == ncoef and calib.visual.dist[0] == pytest.approx(0.189544)


def test_ros_ini_missing_matrix(tmp_path: Path) -> None:
    bad = tmp_path / "bad.ini"
    bad.write_text("[image]\nwidth\n640\nheight\n480\n[cam]\ndistortion\n0 0 0 0 0\n")
    with pytest.raises(DataError, match="'camera matrix' is missing"):
        calibration_from_ros(bad)


def test_pjlab_json_with_image_size_override(test_data: Path) -> None:
    d = test_data / "lidar_camera/pjlab/manual_calib"
    calib = calibration_from_pjlab(d / "center_camera-intrinsic.json",
                                   d / "top_center_lidar-to-center_camera-extrinsic.json", (1920, 1200))
    assert (calib.visual.width, calib.visual.height) == (1920, 1200)  # the JSON says 1080; the image is 1200
    assert calib.visual.dist.size == 4
    assert calib.T_visual_lidar[0, 1] == pytest.approx(-0.999895)


def test_read_transform_formats(tmp_path: Path) -> None:
    T = _rotz(0.2)
    T[:3, 3] = [1, 2, 3]
    (tmp_path / "a.json").write_text(json.dumps(T.tolist()))
    (tmp_path / "b.yaml").write_text(yaml.safe_dump({"T": T[:3].tolist()}))
    (tmp_path / "c.txt").write_text(" ".join(str(v) for v in T.ravel()))
    for name in ("a.json", "b.yaml", "c.txt"):
        np.testing.assert_allclose(read_transform(tmp_path / name), T)
    (tmp_path / "bad.txt").write_text("1 2 3")
    with pytest.raises(DataError, match="bad.txt"):
        read_transform(tmp_path / "bad.txt")


# ----------------------------------------------------------------------------------------------- CLI


def test_cli_import_kitti_and_export_opencv(cli, test_data: Path, tmp_path: Path) -> None:
    import cv2

    out = tmp_path / "kitti.yaml"
    code, _, err = cli("calibrate", "import", "--kitti", test_data / "kitti/calib/000001.txt",
                       "--image-size", "1242x375", "--out", out)
    assert code == 0, err
    calib = load_calibration(out)
    assert calib.visual.width == 1242
    yml = tmp_path / "cv.yml"
    code, _, err = cli("calibrate", "export", "--calibration", out, "--opencv", yml)
    assert code == 0, err
    fs = cv2.FileStorage(str(yml), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(fs.getNode("camera_matrix").mat(), calib.visual.K)
    np.testing.assert_allclose(fs.getNode("T_visual_lidar").mat(), calib.T_visual_lidar)
    assert int(fs.getNode("image_width").real()) == 1242
    fs.release()


def test_cli_import_ros_and_pjlab(cli, test_data: Path, tmp_path: Path) -> None:
    code, out, err = cli("calibrate", "import", "--ros", test_data / "ros/camera_info/test_calibration.yaml",
                         "--out", tmp_path / "ros.yaml", "--json")
    assert code == 0, err
    assert json.loads(out)["width"] == 640
    assert "identity" in err
    d = test_data / "lidar_camera/pjlab/manual_calib"
    code, _, err = cli("calibrate", "import", "--pjlab", d / "center_camera-intrinsic.json", "--extrinsic",
                       d / "top_center_lidar-to-center_camera-extrinsic.json", "--image-size", "1920x1200",
                       "--out", tmp_path / "pj.yaml")
    assert code == 0, err
    assert load_calibration(tmp_path / "pj.yaml").visual.height == 1200


def _kitti_text(test_data: Path) -> str:
    return (test_data / "kitti/calib/000000.txt").read_text()


@pytest.mark.parametrize("edit,key", [
    (lambda t: "\n".join(ln for ln in t.splitlines() if not ln.startswith("P2:")), "P2 is missing"),
    (lambda t: t.replace("R0_rect: 9.999128000000e-01", "R0_rect: 1.5"), "R0_rect: rotation"),
    (lambda t: t.replace("Tr_velo_to_cam: 6.927964000000e-03", "Tr_velo_to_cam: 6.9e-03 7.0"),
     "Tr_velo_to_cam must have 12 values"),
    (lambda t: t.replace("R0_rect: 9.999128000000e-01", "R0_rect: abc"), "R0_rect has a non-numeric"),
])
def test_cli_import_bad_kitti_exits_1_naming_key_and_writes_nothing(cli, test_data: Path, tmp_path: Path,
                                                                   edit, key: str) -> None:
    src = tmp_path / "calib.txt"
    src.write_text(edit(_kitti_text(test_data)))
    out = tmp_path / "out" / "calibration.yaml"
    code, stdout, err = cli("calibrate", "import", "--kitti", src, "--image-size", "1224x370", "--out", out)
    assert code == 1
    assert key in err and str(src) in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists() and not (out.parent.exists() and any(out.parent.iterdir()))


def test_cli_import_usage_errors(cli, test_data: Path, tmp_path: Path) -> None:
    code, _, err = cli("calibrate", "import", "--kitti", test_data / "kitti/calib/000000.txt",
                       "--out", tmp_path / "x.yaml")
    assert code == 2 and "--image-size" in err
    code, _, _ = cli("calibrate", "import", "--out", tmp_path / "x.yaml")
    assert code == 2
    code, _, _ = cli("calibrate", "import", "--kitti", test_data / "kitti/calib/000000.txt", "--image-size",
                     "12x", "--out", tmp_path / "x.yaml")
    assert code == 2
    assert not (tmp_path / "x.yaml").exists()


def test_cli_export_bad_calibration(cli, tmp_path: Path) -> None:
    d = rig_dict()
    d["T_visual_thermal"] = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]
    src = tmp_path / "calibration.yaml"
    src.write_text(yaml.safe_dump(d))
    out = tmp_path / "cv.yml"
    code, _, err = cli("calibrate", "export", "--calibration", src, "--opencv", out)
    assert code == 1 and "T_visual_thermal" in err and not out.exists()


def test_calibration_object_api() -> None:
    cam = CameraModel(10, 10, np.eye(3))
    calib = Calibration(cam, None, np.eye(4), None)
    assert "thermal" not in calib.to_dict()
    assert yaml.safe_load(calib.to_yaml())["visual"]["width"] == 10


# ------------------------------------------------------------------------------------- intrinsics


def test_cli_intrinsics_chessboard_recovers_opencv_reference(cli, test_data: Path, tmp_path: Path) -> None:
    expected = json.loads((test_data / "chessboard/EXPECTED.json").read_text())
    K_ref = np.array(expected["camera_matrix"])
    out = tmp_path / "camera.yaml"
    code, stdout, err = cli("calibrate", "intrinsics", "--images", str(test_data / "chessboard/left*.jpg"),
                            "--board", "9x6", "--square", "0.025", "--out", out, "--json")
    assert code == 0, err
    result = json.loads(stdout)
    assert result["rms_px"] < 0.5
    K = np.array(result["K"])
    for (i, j) in ((0, 0), (1, 1), (0, 2), (1, 2)):
        assert abs(K[i, j] - K_ref[i, j]) / K_ref[i, j] < 0.01, (i, j, K[i, j], K_ref[i, j])
    assert abs(result["dist"][0] - expected["distortion_k1k2p1p2k3"][0]) < 0.01
    assert len(result["views"]) == 13 and not result["dropped"]
    assert all(v["error_px"] < 2 for v in result["views"])
    saved = yaml.safe_load(out.read_text())
    assert saved["width"] == 640 and saved["height"] == 480
    from artuga.fusion.intrinsics import load_camera

    np.testing.assert_allclose(load_camera(out).K, K)


def test_cli_intrinsics_drops_unusable_views(cli, test_data: Path, tmp_path: Path) -> None:
    import shutil

    import cv2

    views = tmp_path / "views"
    views.mkdir()
    for p in sorted((test_data / "chessboard").glob("left0[1-5].jpg")):
        shutil.copy(p, views / p.name)
    (views / "left99_broken.jpg").write_bytes(b"not a jpeg")
    cv2.imwrite(str(views / "left98_blank.jpg"), np.full((480, 640), 128, np.uint8))
    cv2.imwrite(str(views / "left97_small.jpg"), np.full((240, 320), 128, np.uint8))
    code, stdout, err = cli("calibrate", "intrinsics", "--images", str(views / "*.jpg"), "--board", "9x6",
                            "--square", "0.025", "--out", tmp_path / "cam.yaml", "--json")
    assert code == 0, err
    result = json.loads(stdout)
    reasons = {d["image"]: d["reason"] for d in result["dropped"]}
    assert "cannot be read" in reasons["left99_broken.jpg"]
    assert "not found" in reasons["left98_blank.jpg"]
    assert "differs" in reasons["left97_small.jpg"]
    assert "left99_broken.jpg" in err
    assert len(result["views"]) == 5


def test_cli_intrinsics_too_few_views(cli, tmp_path: Path) -> None:
    import cv2

    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((100, 100), np.uint8))
    out = tmp_path / "cam.yaml"
    code, _, err = cli("calibrate", "intrinsics", "--images", str(tmp_path / "*.png"), "--square", "0.02",
                       "--out", out)
    assert code == 1 and "usable views" in err and not out.exists()
    code, _, err = cli("calibrate", "intrinsics", "--images", str(tmp_path / "*.nothing"), "--square", "0.02",
                       "--out", out)
    assert code == 1 and "no file matches" in err


def test_cli_intrinsics_charuco_on_rendered_views(cli, tmp_path: Path) -> None:
    """ChArUco views rendered with a known pinhole camera (warpPerspective of the board image)."""
    import cv2

    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    board = cv2.aruco.CharucoBoard((7, 5), 0.04, 0.03, dictionary)
    scale = 5000.0  # board image pixels per metre
    board_img = board.generateImage((int(7 * 0.04 * scale), int(5 * 0.04 * scale)), marginSize=0)
    K = np.array([[800.0, 0, 319.5], [0, 800, 239.5], [0, 0, 1]])
    to_metres = np.array([[1 / scale, 0, 0.5 / scale], [0, 1 / scale, 0.5 / scale], [0, 0, 1]])
    rng = np.random.default_rng(0)
    for i in range(8):
        R = cv2.Rodrigues(np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-0.2, 0.2)]))[0]
        t = np.array([0, 0, rng.uniform(0.38, 0.5)]) - R @ np.array([0.14, 0.10, 0])
        H = K @ np.c_[R[:, 0], R[:, 1], t] @ to_metres
        view = cv2.warpPerspective(board_img, H, (640, 480), flags=cv2.INTER_AREA, borderValue=200)
        cv2.imwrite(str(tmp_path / f"view{i}.png"), view)
    cv2.imwrite(str(tmp_path / "view9_blank.png"), np.full((480, 640), 200, np.uint8))
    code, stdout, err = cli("calibrate", "intrinsics", "--images", str(tmp_path / "view*.png"), "--board", "7x5",
                            "--square", "0.04", "--charuco", "0.03", "--out", tmp_path / "cam.yaml", "--json")
    assert code == 0, err
    result = json.loads(stdout)
    assert len(result["views"]) == 8 and result["dropped"][0]["image"] == "view9_blank.png"
    assert result["board"]["type"] == "charuco" and result["rms_px"] < 0.5
    Kc = np.array(result["K"])
    assert abs(Kc[0, 0] / 800 - 1) < 0.01 and abs(Kc[1, 1] / 800 - 1) < 0.01
    assert abs(Kc[0, 2] - 319.5) < 10 and abs(Kc[1, 2] - 239.5) < 10
