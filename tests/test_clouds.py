"""Point-cloud readers and writers against open3d and real files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from artuga.core.errors import DataError
from artuga.datasets.clouds import read_cloud, read_cloud_open3d, write_kitti_bin
from artuga.datasets.pcd import parse_pcd_header, pcd_bytes, write_pcd

HEADER = ("VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH {n}\n"
          "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n")


@pytest.mark.parametrize("rel", ["manual_calib/0.pcd", "auto_calib/calib.pcd"])
def test_pjlab_pcd_matches_open3d(test_data: Path, rel: str) -> None:
    path = test_data / "lidar_camera/pjlab" / rel
    ours = read_cloud(path)
    ref = read_cloud_open3d(path)
    header = parse_pcd_header(path.read_bytes()[:4096])
    assert header.data == ("ascii" if rel.startswith("manual") else "binary_compressed")
    assert len(ours) == len(ref) == header.points
    # open3d parses ascii to float32; ours keeps float64
    np.testing.assert_allclose(ours.xyz, ref.xyz, atol=1e-5, rtol=0)
    np.testing.assert_array_equal(ours.intensity, ref.intensity)
    assert ours.has_intensity


def test_kitti_bin(test_data: Path, tmp_path: Path) -> None:
    cloud = read_cloud(test_data / "kitti/velodyne/000000.bin")
    assert len(cloud) == 115384 and cloud.dropped == 0
    assert 0 <= cloud.intensity.min() and cloud.intensity.max() <= 1
    out = tmp_path / "copy.bin"
    write_kitti_bin(out, cloud.xyz, cloud.intensity)
    again = read_cloud(out)
    np.testing.assert_array_equal(again.xyz, cloud.xyz)
    np.testing.assert_array_equal(again.intensity, cloud.intensity)


def test_write_pcd_roundtrip_and_open3d_reads_it(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(500, 3)).astype(np.float32)
    inten = rng.uniform(0, 255, 500).astype(np.float32)
    path = tmp_path / "c.pcd"
    write_pcd(path, xyz, inten)
    ours = read_cloud(path)
    np.testing.assert_array_equal(ours.xyz, xyz)
    np.testing.assert_array_equal(ours.intensity, inten)
    ref = read_cloud_open3d(path)
    np.testing.assert_array_equal(ref.xyz, xyz)
    np.testing.assert_array_equal(ref.intensity, inten)
    assert not list(tmp_path.glob("*.partial*"))


def test_nan_and_inf_points_dropped_and_counted(tmp_path: Path) -> None:
    xyz = np.array([[1, 2, 3], [np.nan, 0, 0], [4, 5, 6], [0, np.inf, 1], [7, 8, 9]], np.float32)
    inten = np.array([1, 2, 3, 4, 5], np.float32)
    for path in (tmp_path / "n.pcd", tmp_path / "n.bin"):
        (write_pcd if path.suffix == ".pcd" else write_kitti_bin)(path, xyz, inten)
        cloud = read_cloud(path)
        assert len(cloud) == 3 and cloud.dropped == 2
        np.testing.assert_array_equal(cloud.index, [0, 2, 4])
        np.testing.assert_array_equal(cloud.intensity, [1, 3, 5])
    ascii_path = tmp_path / "a.pcd"
    ascii_path.write_text(HEADER.format(n=3, data="ascii") + "1 2 3 4\nnan nan nan 0\n5 6 7 8\n")
    cloud = read_cloud(ascii_path)
    assert len(cloud) == 2 and cloud.dropped == 1
    np.testing.assert_array_equal(cloud.xyz, [[1, 2, 3], [5, 6, 7]])


def test_pcd_without_intensity_and_extra_fields(tmp_path: Path) -> None:
    path = tmp_path / "xyz.pcd"
    body = np.array([[1, 2, 3], [4, 5, 6]], "<f4")
    path.write_bytes((b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
                      b"POINTS 2\nDATA binary\n") + body.tobytes())
    cloud = read_cloud(path)
    np.testing.assert_array_equal(cloud.xyz, body)
    np.testing.assert_array_equal(cloud.intensity, [0, 0])
    # mixed field types (ring uint16, timestamp float64), as real drivers write
    rec = np.zeros(3, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2"),
                             ("t", "<f8")])
    rec["x"], rec["intensity"], rec["ring"], rec["t"] = [1, 2, 3], [10, 20, 30], [4, 5, 6], 1.5
    path2 = tmp_path / "mixed.pcd"
    path2.write_bytes((b"VERSION 0.7\nFIELDS x y z intensity ring timestamp\nSIZE 4 4 4 4 2 8\n"
                       b"TYPE F F F F U F\nCOUNT 1 1 1 1 1 1\nWIDTH 3\nHEIGHT 1\nPOINTS 3\n"
                       b"DATA binary\n")
                      + rec.tobytes())
    cloud = read_cloud(path2)
    np.testing.assert_array_equal(cloud.xyz[:, 0], [1, 2, 3])
    np.testing.assert_array_equal(cloud.intensity, [10, 20, 30])
    ref = read_cloud_open3d(path2)
    np.testing.assert_array_equal(ref.intensity, [10, 20, 30])


def test_ply_with_intensity(tmp_path: Path) -> None:
    import open3d as o3d

    xyz = np.random.default_rng(1).normal(size=(50, 3)).astype(np.float32)
    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(xyz))
    pc.point.intensity = o3d.core.Tensor(np.arange(50, dtype=np.float32).reshape(50, 1))
    path = tmp_path / "c.ply"
    o3d.t.io.write_point_cloud(str(path), pc)
    cloud = read_cloud(path)
    np.testing.assert_allclose(cloud.xyz, xyz)
    np.testing.assert_array_equal(cloud.intensity, np.arange(50))


def test_empty_cloud(tmp_path: Path) -> None:
    path = tmp_path / "empty.pcd"
    write_pcd(path, np.zeros((0, 3)), np.zeros(0))
    cloud = read_cloud(path)
    assert len(cloud) == 0 and cloud.xyz.shape == (0, 3)
    empty_bin = tmp_path / "empty.bin"
    empty_bin.write_bytes(b"")
    assert len(read_cloud(empty_bin)) == 0


@pytest.mark.parametrize("case", ["missing", "truncated_binary", "truncated_ascii", "garbage", "bad_bin",
                                  "bad_suffix", "compressed_corrupt", "no_z"])
def test_bad_clouds_raise_data_error_naming_the_file(tmp_path: Path, case: str) -> None:
    path = tmp_path / f"{case}.pcd"
    good = pcd_bytes(np.ones((10, 3)), np.ones(10))
    if case == "truncated_binary":
        path.write_bytes(good[:-7])
    elif case == "truncated_ascii":
        path.write_text(HEADER.format(n=3, data="ascii") + "1 2 3 4\n5 6 7 8\n")
    elif case == "garbage":
        path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    elif case == "bad_bin":
        path = tmp_path / "bad.bin"
        path.write_bytes(b"\0" * 17)
    elif case == "bad_suffix":
        path = tmp_path / "cloud.xyz"
        path.write_text("1 2 3\n")
    elif case == "compressed_corrupt":
        path.write_bytes(HEADER.format(n=10, data="binary_compressed").encode()
                         + np.array([20, 160], "<u4").tobytes() + b"\xff" * 20)
    elif case == "no_z":
        path.write_text("VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nPOINTS 1\n"
                        "DATA ascii\n1 2\n")
    with pytest.raises(DataError) as exc:
        read_cloud(path)
    assert str(path) in str(exc.value)
    assert "\n" not in str(exc.value)
