"""Projection against the KITTI devkit and cv2.projectPoints; z-buffer, rendering and `artuga project`."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from artuga.datasets.clouds import read_cloud
from artuga.datasets.pcd import write_pcd
from artuga.fusion import lidar_render
from artuga.fusion.calib_import import calibration_from_kitti
from artuga.geometry import camera as gcam
from artuga.geometry import projection as gproj
from artuga.geometry.calibration import load_calibration
from artuga.geometry.se3 import apply
from hypothesis import given, settings
from hypothesis import strategies as st


def _rotation(rvec: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]


@pytest.mark.parametrize("frame", ["000000", "000001"])
def test_kitti_matches_devkit_reference(test_data: Path, frame: str) -> None:
    kitti = test_data / "kitti"
    h, w = cv2.imread(str(kitti / f"image_2/{frame}.png")).shape[:2]
    calib = calibration_from_kitti(kitti / f"calib/{frame}.txt", w, h)
    cloud = read_cloud(kitti / f"velodyne/{frame}.bin")
    # project with a one-pixel margin, then apply the reference's own field-of-view rule
    # (0 <= u < W, 0 <= v < H, x_velo > 2 m; ours keeps -0.5 <= u < W - 0.5, pixel centres at integers)
    proj = gproj.project_cloud(cloud.xyz, calib.T_visual_lidar, calib.visual.K, calib.visual.dist, w + 1, h + 1)
    ref = np.loadtxt(kitti / f"reference_projection_{frame}_kuixu.csv", delimiter=",", comments="#")
    u, v = proj.uv[:, 0], proj.uv[:, 1]
    sel = (cloud.xyz[proj.index, 0] > 2.0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    np.testing.assert_array_equal(proj.index[sel], ref[:, 0].astype(np.int64))  # same point set
    assert np.abs(proj.uv[sel] - ref[:, 1:3]).max() < 1e-3
    # ref depth is the rectified z; ours is the camera-2 z = rectified z + t_z (P2[2,3], folded in)
    t_z = float(np.loadtxt(kitti / f"calib/{frame}.txt", max_rows=3, usecols=range(1, 13), dtype=str)[2][11])
    np.testing.assert_allclose(proj.depth[sel], ref[:, 3] + t_z, atol=1e-5)
    # the image itself keeps exactly the points whose pixel centre rule puts them inside
    inside = gproj.project_cloud(cloud.xyz, calib.T_visual_lidar, calib.visual.K, None, w, h)
    keep = (u >= -0.5) & (u < w - 0.5) & (v >= -0.5) & (v < h - 0.5)
    np.testing.assert_array_equal(inside.index, proj.index[keep])


def _random_rig(rng: np.random.Generator, ncoef: int) -> tuple[np.ndarray, np.ndarray]:
    K = np.array([[rng.uniform(300, 1500), 0, rng.uniform(300, 700)],
                  [0, rng.uniform(300, 1500), rng.uniform(200, 500)], [0, 0, 1]])
    dist = np.zeros(ncoef)
    scale = np.array([0.2, 0.05, 0.002, 0.002, 0.01, 0.1, 0.02, 0.005, 0.002, 0.001, 0.002, 0.001, 0.02, 0.02])
    dist[:] = rng.normal(0, 1, ncoef) * scale[:ncoef]
    return K, dist


@pytest.mark.parametrize("ncoef", [4, 5, 8, 12, 14])
def test_random_rigs_match_cv2_project_points(ncoef: int) -> None:
    rng = np.random.default_rng(ncoef)
    for _ in range(10):
        K, dist = _random_rig(rng, ncoef)
        rvec, tvec = rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3)
        xyz = rng.uniform(-3, 3, (2000, 3))
        xyz[:, 2] = rng.uniform(1, 30, 2000)
        T = np.eye(4)
        T[:3, :3] = _rotation(rvec)
        T[:3, 3] = tvec
        cam = apply(T, xyz)
        front = cam[:, 2] > gproj.MIN_DEPTH
        ours = gcam.project_points(cam[front], K, dist)
        ref, _ = cv2.projectPoints(xyz[front], rvec, tvec, K, dist)
        np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-6, rtol=1e-9)
        # and through project_cloud (culling + bounds) for the ones inside a 1000x800 image
        proj = gproj.project_cloud(xyz, T, K, dist, 1000, 800)
        ref_all, _ = cv2.projectPoints(xyz, rvec, tvec, K, dist)
        ref_all = ref_all.reshape(-1, 2)
        inside = front & (ref_all[:, 0] >= -0.5) & (ref_all[:, 0] < 999.5) & (ref_all[:, 1] >= -0.5) \
            & (ref_all[:, 1] < 799.5)
        # where the polynomial folds back, cv2 draws far off-axis points mirrored into the image; we cull them
        r_max = gcam.max_valid_radius(dist)
        with np.errstate(divide="ignore", invalid="ignore"):
            radius = np.hypot(cam[:, 0], cam[:, 1]) / cam[:, 2]
        inside &= radius < r_max
        np.testing.assert_array_equal(proj.index, np.flatnonzero(inside))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-0.3, 0.3, allow_nan=False), min_size=14, max_size=14),
       st.floats(-2, 2), st.floats(-2, 2), st.floats(0.2, 50))
def test_hypothesis_single_points_match_cv2(coefs: list[float], x: float, y: float, z: float) -> None:
    dist = np.array(coefs) * np.array([1, 0.1, 0.01, 0.01, 0.01, 1, 0.1, 0.01, 0.01, 0.01, 0.01, 0.01, 0.1, 0.1])
    K = np.array([[800.0, 0, 400], [0, 780, 300], [0, 0, 1]])
    p = np.array([[x, y, z]])
    ours = gcam.project_points(p, K, dist)
    ref, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), K, dist)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), rtol=1e-9, atol=1e-6)


def test_fold_back_points_are_culled() -> None:
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    dist = np.array([-0.5, 0.0, 0, 0, 0])  # r * (1 - 0.5 r^2) folds back at r = 0.816
    r_max = gcam.max_valid_radius(dist)
    assert r_max == pytest.approx(np.sqrt(1 / 1.5), abs=2e-3)
    p = np.array([[1.55, 0.0, 1.0]])  # r = 1.55: cv2 maps it to u = 320 + 500 * (-0.31) = 165, inside
    ref, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), K, dist)
    assert 0 <= ref[0, 0, 0] < 640
    assert len(gproj.project_cloud(p, np.eye(4), K, dist, 640, 480)) == 0
    assert len(gproj.project_cloud(p, np.eye(4), K, dist, 640, 480, fold_cull=False)) == 1
    assert gcam.max_valid_radius(np.array([-0.108, 0.139, -0.0038, -0.0048])) == float("inf")  # PJLab


def test_points_behind_the_camera_are_never_drawn() -> None:
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    rng = np.random.default_rng(3)
    behind = rng.uniform(-1, 1, (5000, 3))
    behind[:, 2] = rng.uniform(-20, 0, 5000)  # z <= 0: cv2 would project these onto the image (mirrored)
    behind[:10, 2] = 0.0
    behind[10:20, 2] = gproj.MIN_DEPTH / 2
    ref, _ = cv2.projectPoints(behind[20:], np.zeros(3), np.zeros(3), K, None)
    ref = ref.reshape(-1, 2)
    assert ((ref[:, 0] >= 0) & (ref[:, 0] < 640) & (ref[:, 1] >= 0) & (ref[:, 1] < 480)).sum() > 100
    proj = gproj.project_cloud(behind, np.eye(4), K, np.zeros(5), 640, 480)
    assert len(proj) == 0 and proj.n_front == 0
    img = lidar_render.render(proj, "depth", densify=3)
    assert not img.any()
    # mixed with points in front, only the front ones appear
    front = np.array([[0.0, 0.0, 5.0], [0.1, 0.0, 5.0]])
    proj = gproj.project_cloud(np.vstack([behind, front]), np.eye(4), K, None, 640, 480)
    np.testing.assert_array_equal(proj.index, [5000, 5001])


def test_zbuffer_keeps_nearest_return_per_pixel() -> None:
    rng = np.random.default_rng(7)
    m = 20000
    uv = rng.uniform(-0.5, [39.5, 29.5], (m, 2))  # many collisions in a 40x30 image
    depth = rng.uniform(1, 50, m)
    pix, win = lidar_render.zbuffer(uv, depth, 40, 30)
    assert np.unique(pix).size == pix.size
    flat = np.floor(uv[:, 1] + 0.5).astype(int) * 40 + np.floor(uv[:, 0] + 0.5).astype(int)
    for p, w in zip(pix[:200], win[:200], strict=True):
        same = np.flatnonzero(flat == p)
        assert depth[w] == depth[same].min()
    assert set(pix.tolist()) == set(flat.tolist())
    # exact ties: one winner per pixel
    pix, win = lidar_render.zbuffer(np.array([[1.2, 1.4], [1.4, 1.1], [3.0, 0.0]]), np.array([2.0, 2.0, 1.0]), 5, 5)
    assert sorted(pix.tolist()) == [3, 6]


def test_render_intensity_nearest_wins_and_encodings() -> None:
    K = np.array([[100.0, 0, 50], [0, 100, 50], [0, 0, 1]])
    xyz = np.array([[0.0, 0, 10], [0.0, 0, 5], [1.0, 0.5, 20]])  # first two share pixel (50, 50)
    inten = np.array([0.9, 0.2, 0.5])
    proj = gproj.project_cloud(xyz, np.eye(4), K, None, 100, 100)
    img = lidar_render.render(proj, "intensity", inten, bits=8)
    assert img.dtype == np.uint8 and img[50, 50] == round(0.2 * 255)
    assert img[53, 55] == round(0.5 * 255) and np.count_nonzero(img) == 2
    depth16 = lidar_render.render(proj, "depth", bits=16, max_range=80)
    assert depth16.dtype == np.uint16 and depth16[50, 50] == round(5 / 80 * 65535)
    rng16 = lidar_render.render(proj, "range", bits=16, max_range=40)
    assert rng16[53, 55] == round(np.linalg.norm(xyz[2]) / 40 * 65535)
    # zero intensity still marks a return (code 1), zero means "no return"
    img = lidar_render.render(proj, "intensity", np.zeros(3))
    assert img[50, 50] == 1


def test_densify_fills_only_empty_pixels_from_nearest() -> None:
    values = np.zeros((9, 9), np.uint8)
    depth = np.full((9, 9), np.inf, np.float32)
    values[4, 4], depth[4, 4] = 200, 2.0   # near
    values[4, 6], depth[4, 6] = 50, 10.0   # far
    out = lidar_render.densify_nearest(values, depth, 1)
    assert out[4, 4] == 200 and out[4, 6] == 50  # existing returns untouched
    assert out[4, 5] == 200  # between them the nearer wins
    assert out[3, 7] == 50 and out[0, 0] == 0  # far point's own neighbourhood; beyond radius stays empty


def test_lidar_to_thermal_camera() -> None:
    from artuga.geometry.calibration import calibration_from_dict

    d = {"visual": {"width": 100, "height": 100, "K": [[100, 0, 50], [0, 100, 50], [0, 0, 1]]},
         "thermal": {"width": 100, "height": 100, "K": [[100, 0, 50], [0, 100, 50], [0, 0, 1]]},
         "T_visual_lidar": np.eye(4).tolist(),
         "T_visual_thermal": [[1, 0, 0, 0.5], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}
    cam, T = calibration_from_dict(d).lidar_to_camera("thermal")
    np.testing.assert_allclose(apply(T, np.array([[0.5, 0, 1]])), [[0, 0, 1]])


# ----------------------------------------------------------------------------------------------- CLI


def _pjlab_calibration(cli, test_data: Path, tmp_path: Path) -> Path:
    d = test_data / "lidar_camera/pjlab/manual_calib"
    out = tmp_path / "pjlab.yaml"
    code, _, err = cli("calibrate", "import", "--pjlab", d / "center_camera-intrinsic.json", "--extrinsic",
                       d / "top_center_lidar-to-center_camera-extrinsic.json", "--image-size", "1920x1200",
                       "--out", out)
    assert code == 0, err
    return out


def test_cli_pjlab_projects_and_renders(cli, test_data: Path, tmp_path: Path) -> None:
    calib = _pjlab_calibration(cli, test_data, tmp_path)
    d = test_data / "lidar_camera/pjlab/manual_calib"
    out, pts, ov = tmp_path / "lidar.png", tmp_path / "points.csv", tmp_path / "overlay.png"
    code, stdout, err = cli("project", "--calibration", calib, "--cloud", d / "0.pcd", "--image", d / "0.png",
                            "--out", out, "--points", pts, "--overlay", ov, "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    img = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert img.shape == (1200, 1920) and img.dtype == np.uint8
    assert summary["in_image"] > 5000 and summary["pixels_filled"] == np.count_nonzero(img)
    rows = np.loadtxt(pts, delimiter=",", skiprows=1)
    assert rows.shape[0] == summary["in_image"]
    # the CSV reproduces cv2.projectPoints with the 4-coefficient model
    c = load_calibration(calib)
    cloud = read_cloud(d / "0.pcd")
    # (transform first: the file's rotation is 9e-7 off orthonormal, which Rodrigues would "fix")
    cam = apply(c.T_visual_lidar, cloud.xyz[rows[:, 0].astype(int)])
    ref, _ = cv2.projectPoints(cam, np.zeros(3), np.zeros(3), c.visual.K, c.visual.dist)
    np.testing.assert_allclose(rows[:, 1:3], ref.reshape(-1, 2), atol=2e-6)
    assert (rows[:, 3] > 0).all()
    # intensity was kept: the rendered image has many grey levels
    assert np.unique(img).size > 20
    assert cv2.imread(str(ov)).shape == (1200, 1920, 3)
    # 16-bit depth with densification
    out16 = tmp_path / "depth16.png"
    code, _, err = cli("project", "--calibration", calib, "--cloud", d / "0.pcd", "--image-size", "1920x1200",
                       "--out", out16, "--render", "depth", "--bits", "16", "--densify", "2")
    assert code == 0, err
    d16 = cv2.imread(str(out16), cv2.IMREAD_UNCHANGED)
    assert d16.dtype == np.uint16 and np.count_nonzero(d16) > 2 * np.count_nonzero(img)


def test_cli_kitti_points_csv_matches_reference(cli, test_data: Path, tmp_path: Path) -> None:
    kitti = test_data / "kitti"
    calib = tmp_path / "k.yaml"
    assert cli("calibrate", "import", "--kitti", kitti / "calib/000000.txt", "--image-size", "1224x370",
               "--out", calib)[0] == 0
    pts = tmp_path / "p.csv"
    code, _, err = cli("project", "--calibration", calib, "--cloud", kitti / "velodyne/000000.bin", "--image",
                       kitti / "image_2/000000.png", "--out", tmp_path / "k.png", "--points", pts)
    assert code == 0, err
    rows = np.loadtxt(pts, delimiter=",", skiprows=1)
    ref = np.loadtxt(kitti / "reference_projection_000000_kuixu.csv", delimiter=",", comments="#")
    cloud = read_cloud(kitti / "velodyne/000000.bin")
    sel = (cloud.xyz[rows[:, 0].astype(int), 0] > 2) & (rows[:, 1] >= 0) & (rows[:, 2] >= 0)
    # the reference also keeps W - 0.5 <= u < W (outside our raster); everything else is identical
    assert set(ref[:, 0].astype(int)) - set(rows[sel, 0].astype(int)) <= set(
        ref[(ref[:, 1] >= 1223.5) | (ref[:, 2] >= 369.5), 0].astype(int))
    common = np.isin(ref[:, 0], rows[sel, 0])
    ref = ref[common]
    np.testing.assert_array_equal(rows[sel, 0], ref[:, 0])
    assert np.abs(rows[sel, 1:3] - ref[:, 1:3]).max() < 1e-3


def test_cli_nan_points_keep_their_file_index(cli, tmp_path: Path) -> None:
    calib = tmp_path / "c.yaml"
    calib.write_text(yaml.safe_dump({"visual": {"width": 100, "height": 100,
                                                "K": [[100, 0, 50], [0, 100, 50], [0, 0, 1]]},
                                     "T_visual_lidar": np.eye(4).tolist()}))
    cloud = tmp_path / "c.pcd"
    write_pcd(cloud, np.array([[np.nan, 0, 1], [0, 0, 5], [0, 0, -5], [0.1, 0.1, 2]]), np.array([1, 2, 3, 4]))
    pts = tmp_path / "p.csv"
    code, _, err = cli("project", "--calibration", calib, "--cloud", cloud, "--out", tmp_path / "o.png",
                       "--points", pts)
    assert code == 0, err
    assert "dropped 1 points" in err
    rows = np.loadtxt(pts, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(rows[:, 0], [1, 3])


def _write_calib(path: Path, **edits) -> None:
    d = {"visual": {"width": 64, "height": 48, "K": [[50, 0, 32], [0, 50, 24], [0, 0, 1]], "dist": [0] * 5},
         "T_visual_lidar": np.eye(4).tolist()}
    for k, v in edits.items():
        if k.startswith("visual_"):
            d["visual"][k[7:]] = v
        else:
            d[k] = v
    path.write_text(yaml.safe_dump(d))


@pytest.mark.parametrize("edits,key", [
    ({"T_visual_lidar": [[1, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "T_visual_lidar: rotation"),
    ({"visual_K": [[50, 0, 32], [0, 50, 24]]}, "visual.K must have shape"),
    ({"visual_dist": [0.1, 0.2]}, "visual.dist"),
    ({"T_visual_lidar": "identity"}, "T_visual_lidar"),
])
def test_cli_bad_calibration_exits_1_naming_key_and_writes_nothing(cli, tmp_path: Path, edits, key) -> None:
    calib = tmp_path / "calibration.yaml"
    _write_calib(calib, **edits)
    cloud = tmp_path / "c.pcd"
    write_pcd(cloud, np.array([[0, 0, 5.0]]), np.array([1.0]))
    outs = tmp_path / "out"
    code, stdout, err = cli("project", "--calibration", calib, "--cloud", cloud, "--out", outs / "l.png",
                            "--points", outs / "p.csv", "--overlay", outs / "o.png")
    assert code == 1
    assert key in err and str(calib) in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and stdout == ""
    assert not outs.exists() or not any(outs.iterdir())


def test_cli_malformed_yaml(cli, tmp_path: Path) -> None:
    calib = tmp_path / "calibration.yaml"
    calib.write_text("visual: {width: 64, height: [\n")
    code, _, err = cli("project", "--calibration", calib, "--cloud", tmp_path / "c.pcd", "--out",
                       tmp_path / "l.png")
    assert code == 1 and "not valid YAML" in err and not (tmp_path / "l.png").exists()


def test_cli_missing_cloud(cli, tmp_path: Path) -> None:
    calib = tmp_path / "calibration.yaml"
    _write_calib(calib)
    missing = tmp_path / "nope.pcd"
    code, _, err = cli("project", "--calibration", calib, "--cloud", missing, "--image-size", "64x48",
                       "--out", tmp_path / "l.png")
    assert code == 1 and str(missing) in err and "not found" in err
    assert not (tmp_path / "l.png").exists()


def test_cli_empty_cloud_blank_image_and_warning(cli, tmp_path: Path) -> None:
    calib = tmp_path / "calibration.yaml"
    _write_calib(calib)
    cloud = tmp_path / "empty.pcd"
    write_pcd(cloud, np.zeros((0, 3)), np.zeros(0))
    out, pts = tmp_path / "l.png", tmp_path / "p.csv"
    code, _, err = cli("project", "--calibration", calib, "--cloud", cloud, "--out", out, "--points", pts,
                       "--densify", "2")
    assert code == 0
    assert "warning" in err and "empty" in err
    img = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert img.shape == (48, 64) and not img.any()
    assert pts.read_text() == "point_index,u,v,depth\n"


def test_cli_usage_errors(cli, tmp_path: Path) -> None:
    calib = tmp_path / "calibration.yaml"
    _write_calib(calib)
    base = ["project", "--calibration", calib, "--cloud", tmp_path / "c.pcd", "--out", tmp_path / "l.png"]
    assert cli(*base, "--render", "colour")[0] == 2
    assert cli(*base, "--bits", "12")[0] == 2
    assert cli(*base, "--image", tmp_path / "x.png", "--image-size", "64x48")[0] == 2
    assert cli(*base, "--camera", "thermal")[0] == 1  # no thermal camera in this calibration
    code, _, err = cli("project", "--calibration", calib, "--cloud", tmp_path / "c.pcd", "--out", calib)
    assert code == 2 and "overwrite an input" in err and calib.read_text().startswith("T_visual_lidar")
