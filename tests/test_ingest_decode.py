"""The pieces of artuga.ingest on real rosbags message objects: image encodings (bayer, yuv, byte order,
padded rows), thermal units, CompressedImage, PointCloud2 layouts, raw header parsing, CameraInfo in both
spellings, the /tf_static tree and the synchronisation rule (with a property test)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from artuga.core.errors import DataError
from artuga.ingest import bags, images, pointcloud2, sync
from artuga.ingest.camera_info import camera_from_info, info_topic_for
from artuga.ingest.tf_static import TransformTree
from hypothesis import given, settings
from hypothesis import strategies as st
from ingest_bags import camera_info_msg, cloud_msg, compressed_msg, image_msg, tf_msg, typestore_for
from scipy.spatial.transform import Rotation

BAG = Path("rig.bag")
ROS1, ROS2 = typestore_for("ros1"), typestore_for("sqlite3")


def test_padded_rows_and_big_endian_16_bit():
    rng = np.random.default_rng(0)
    th = rng.integers(0, 65535, (7, 9), dtype=np.uint16)
    for big in (False, True):
        msg = image_msg(ROS2, th, "mono16", 5, "t", row_padding=6, big_endian=big)
        assert msg.step == 9 * 2 + 6
        out = images.thermal_from_image(msg, "/t", BAG)
        assert out.dtype == np.uint16 and out.dtype.byteorder in "=<" and np.array_equal(out, th)


@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
def test_bayer_patterns_demosaic_to_the_right_colour(pattern):
    """A flat colour sampled through the named colour filter array comes back as that colour (BGR)."""
    bgr = np.array([40, 120, 200], np.uint8)  # blue, green, red
    index = {"r": 2, "g": 1, "b": 0}
    mosaic = np.zeros((8, 10), np.uint8)
    for dy in (0, 1):
        for dx in (0, 1):
            mosaic[dy::2, dx::2] = bgr[index[pattern[2 * dy + dx]]]
    out = images.visual_from_image(image_msg(ROS1, mosaic, f"bayer_{pattern}8", 1, "v"), "/v", BAG)
    assert out.shape == (8, 10, 3)
    assert np.abs(out[2:-2, 2:-2].astype(int) - bgr).max() <= 1, out[4, 4]


def test_rgb_bgra_and_yuv422():
    rng = np.random.default_rng(1)
    bgr = rng.integers(0, 255, (4, 6, 3), dtype=np.uint8)
    assert np.array_equal(images.visual_from_image(image_msg(ROS1, bgr[..., ::-1], "rgb8", 1, "v"), "/v", BAG), bgr)
    bgra = np.dstack([bgr, np.full((4, 6), 7, np.uint8)])
    assert np.array_equal(images.visual_from_image(image_msg(ROS1, bgra, "bgra8", 1, "v"), "/v", BAG), bgr)
    rgba = np.dstack([bgr[..., ::-1], np.full((4, 6), 7, np.uint8)])
    assert np.array_equal(images.visual_from_image(image_msg(ROS1, rgba, "rgba8", 1, "v"), "/v", BAG), bgr)
    y, u, v = 150, 90, 170  # a flat YUV colour as UYVY and YUYV pairs
    # BT.601 with studio swing (Y 16-235), what cameras put in yuv422
    c = 1.164 * (y - 16)
    want = np.array([c + 2.018 * (u - 128), c - 0.813 * (v - 128) - 0.391 * (u - 128), c + 1.596 * (v - 128)])
    uyvy = np.tile(np.array([u, y, v, y], np.uint8), (4, 3)).reshape(4, 6, 2)
    yuyv = np.tile(np.array([y, u, y, v], np.uint8), (4, 3)).reshape(4, 6, 2)
    for enc, px in (("yuv422", uyvy), ("yuv422_yuy2", yuyv)):
        out = images.visual_from_image(image_msg(ROS1, px, enc, 1, "v"), "/v", BAG)
        assert np.abs(out - want).max() <= 1.5, enc


def test_thermal_units_rule():
    k = np.array([[273.15, 300.004, np.nan], [0.0, 700.0, 310.126]], np.float32)
    assert images.centikelvin(k, "kelvin").tolist() == [[27315, 30000, 0], [0, 65535, 31013]]
    c = np.array([[0.0, 26.85, -273.15]], np.float32)
    assert images.centikelvin(c, "celsius").tolist() == [[27315, 30000, 0]]
    msg = image_msg(ROS2, c, "32FC1", 1, "t")
    assert images.thermal_from_image(msg, "/t", BAG, "celsius").tolist() == [[27315, 30000, 0]]
    with pytest.raises(DataError, match="rig.bag: /t: image encoding 'bgr8' is not a thermal image"):
        images.thermal_from_image(image_msg(ROS2, np.zeros((2, 2, 3), np.uint8), "bgr8", 1, "t"), "/t", BAG)
    with pytest.raises(DataError, match="'yuv420' is not supported"):
        images.visual_from_image(image_msg(ROS2, np.zeros((2, 2), np.uint8), "yuv420", 1, "v"), "/v", BAG)


def test_compressed_images():
    rng = np.random.default_rng(2)
    th = rng.integers(20000, 40000, (16, 20), dtype=np.uint16)
    msg = compressed_msg(ROS2, th, "png", 1, "t")
    assert np.array_equal(images.thermal_from_compressed(msg, "/t", BAG), th)
    ok, png = cv2.imencode(".png", th)
    depth = ROS2.types["sensor_msgs/msg/CompressedImage"](
        header=msg.header, format="16UC1; compressedDepth png",
        data=np.concatenate([np.zeros(12, np.uint8), png.reshape(-1)]))
    assert np.array_equal(images.thermal_from_compressed(depth, "/t", BAG), th)
    bgr = rng.integers(0, 255, (16, 20, 3), dtype=np.uint8)
    with pytest.raises(DataError, match="compressed thermal image has colour channels"):
        images.thermal_from_compressed(compressed_msg(ROS2, bgr, "jpeg", 1, "t"), "/t", BAG)
    broken = ROS2.types["sensor_msgs/msg/CompressedImage"](header=msg.header, format="png",
                                                          data=np.arange(50, dtype=np.uint8))
    with pytest.raises(DataError, match="cannot decode the 'png' compressed image"):
        images.visual_from_compressed(broken, "/v", BAG)
    other = ROS2.types["sensor_msgs/msg/CompressedImage"](header=msg.header, format="theora", data=png.reshape(-1))
    with pytest.raises(DataError, match="'theora' is not supported"):
        images.visual_from_compressed(other, "/v", BAG)


@pytest.mark.parametrize("layout", ["packed", "ouster", "float64"])
@pytest.mark.parametrize("big", [False, True])
@pytest.mark.parametrize("rows", [1, 3])
def test_pointcloud2_layouts(layout, big, rows):
    rng = np.random.default_rng(3)
    xyz = rng.normal(0, 10, (100, 3)).astype(np.float32)
    inten = rng.uniform(0, 255, 100).astype(np.float32)
    msg = cloud_msg(ROS1, xyz, inten, 1, "l", layout, big, rows)
    out = pointcloud2.decode_cloud(msg, "/l", BAG)
    n_pad = -(-100 // rows) * rows - 100
    assert out.dropped == n_pad and np.array_equal(out.xyz, xyz) and np.array_equal(out.intensity, inten)
    assert out.intensity_field == "intensity"


def test_pointcloud2_intensity_choice_and_missing_fields():
    xyz = np.ones((5, 3), np.float32)
    msg = cloud_msg(ROS2, xyz, np.arange(5, dtype=np.float32), 1, "l", "ouster")
    out = pointcloud2.decode_cloud(msg, "/l", BAG, "ring")
    assert out.intensity_field == "ring" and out.intensity.tolist() == [0, 1, 2, 3, 4]
    with pytest.raises(DataError, match=r"rig.bag: /l: the cloud has no field 'signal' \(--intensity-field\)"):
        pointcloud2.decode_cloud(msg, "/l", BAG, "signal")
    msg.fields = [f for f in msg.fields if f.name not in ("z", "intensity", "reflectivity")]
    with pytest.raises(DataError, match="/l: the cloud has no z field"):
        pointcloud2.decode_cloud(msg, "/l", BAG)
    msg.fields = [f for f in msg.fields if f.name != "x"]
    with pytest.raises(DataError, match="no x/z field"):
        pointcloud2.decode_cloud(msg, "/l", BAG)
    short = cloud_msg(ROS2, xyz, xyz[:, 0], 1, "l", "packed")
    short.data = short.data[:-1]
    with pytest.raises(DataError, match="does not fit"):
        pointcloud2.decode_cloud(short, "/l", BAG)


def test_real_luminar_cloud(test_data):
    """A real PointCloud2 (gap at bytes 12-16, 32-byte points): our strided reader against numpy's own
    structured dtype built from the message's fields."""
    from rosbags.highlevel import AnyReader

    with AnyReader([test_data / "ros" / "pointcloud2_luminar.bag"]) as reader:
        conns = [c for c in reader.connections if c.topic == "/luminar_pointcloud"]
        n = 0
        for c, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            out = pointcloud2.decode_cloud(msg, c.topic, BAG)
            names = [f.name for f in msg.fields]
            dtype = np.dtype({"names": names, "formats": [pointcloud2.DATATYPES[f.datatype] for f in msg.fields],
                              "offsets": [f.offset for f in msg.fields], "itemsize": msg.point_step})
            rec = np.frombuffer(msg.data.tobytes(), dtype=dtype)
            finite = np.isfinite(np.stack([rec["x"], rec["y"], rec["z"]], 1)).all(1)
            assert out.xyz.shape == (int(finite.sum()), 3) and len(rec) == msg.width * msg.height > 30000
            assert np.array_equal(out.xyz[:, 2], rec["z"][finite])
            assert np.array_equal(out.intensity, rec["intensity"][finite])
            n += 1
    assert n == 5


def test_read_header_ros1_and_both_cdr_byte_orders():
    img = np.zeros((2, 2), np.uint8)
    stamp = 1_700_000_123 * 10**9 + 456_789
    raw1 = ROS1.serialize_ros1(image_msg(ROS1, img, "mono8", stamp, "cam_optical"), "sensor_msgs/msg/Image")
    assert bags.read_header(raw1, ros2=False) == (stamp, "cam_optical")
    for le in (True, False):
        raw2 = ROS2.serialize_cdr(image_msg(ROS2, img, "mono8", stamp, "cam_optical"), "sensor_msgs/msg/Image",
                                  little_endian=le)
        assert bags.read_header(raw2, ros2=True) == (stamp, "cam_optical")


@pytest.mark.parametrize("store", [ROS1, ROS2], ids=["ros1-KDRP", "ros2-kdrp"])
def test_camera_info_both_spellings_and_models(store):
    cam = {"width": 640, "height": 480, "K": [[500.0, 0, 320.5], [0, 501.0, 240.5], [0, 0, 1]],
           "dist": [0.1, -0.2, 0.001, 0.002, 0.03]}
    w, h, K, D = camera_from_info(camera_info_msg(store, cam, 1, "c"), "/c/camera_info", BAG)
    assert (w, h) == (640, 480) and np.array_equal(K, np.array(cam["K"])) and D.tolist() == cam["dist"]
    cam8 = {**cam, "dist": [0.1, -0.2, 0.001, 0.002, 0.03, 0.01, 0.02, 0.003]}
    msg = camera_info_msg(store, cam8, 1, "c")
    assert msg.distortion_model == "rational_polynomial"
    assert camera_from_info(msg, "/c/camera_info", BAG)[3].tolist() == cam8["dist"]
    msg.distortion_model = "equidistant"
    with pytest.raises(DataError, match="distortion model 'equidistant' is not supported"):
        camera_from_info(msg, "/c/camera_info", BAG)
    msg = camera_info_msg(store, cam, 1, "c")
    msg.binning_x = msg.binning_y = 2
    w, h, K, _ = camera_from_info(msg, "/c/camera_info", BAG)
    assert (w, h) == (320, 240) and K[0, 0] == 250.0 and K[1, 2] == 120.25


def test_real_kinect_camera_info(test_data):
    from rosbags.highlevel import AnyReader

    with AnyReader([test_data / "ros" / "camera_info_kinect.bag"]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/camera/rgb/camera_info")
        _, _, raw = next(reader.messages(connections=[conn]))
        msg = reader.deserialize(raw, conn.msgtype)
    w, h, K, D = camera_from_info(msg, conn.topic, BAG)
    assert (w, h) == (msg.width, msg.height) == (640, 480)
    assert np.array_equal(K.ravel(), msg.K) and np.array_equal(D, msg.D) and msg.distortion_model == "plumb_bob"


def test_info_topic_beside_the_image():
    infos = ["/rig/cam/camera_info", "/other/camera_info"]
    assert info_topic_for("/rig/cam/image_raw", infos) == "/rig/cam/camera_info"
    assert info_topic_for("/rig/cam/image_raw/compressed", infos) == "/rig/cam/camera_info"
    assert info_topic_for("/rig/cam/rect/image", infos) == "/rig/cam/camera_info"
    assert info_topic_for("/lwir/image", infos) is None


def test_tf_tree_composes_and_inverts():
    rng = np.random.default_rng(4)

    def random_T():
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        T[:3, 3] = rng.normal(size=3)
        return T

    T_b_c, T_b_l, T_c_t = random_T(), random_T(), random_T()
    tree = TransformTree()
    tree.add_message(tf_msg(ROS2, [("base", "cam", T_b_c), ("/base", "lidar", T_b_l)], 1))
    tree.add_message(tf_msg(ROS2, [("cam", "thermal", T_c_t)], 1))
    assert np.allclose(tree.lookup("cam", "lidar"), np.linalg.inv(T_b_c) @ T_b_l, atol=1e-12)
    assert np.allclose(tree.lookup("lidar", "thermal"), np.linalg.inv(T_b_l) @ T_b_c @ T_c_t, atol=1e-12)
    assert np.allclose(tree.lookup("thermal", "thermal"), np.eye(4))
    assert tree.lookup("cam", "gps") is None
    assert tree.frames == ["base", "cam", "lidar", "thermal"]


def test_sync_nearest_first_each_message_once():
    ms = 10**6
    v = np.array([0, 100, 200, 300, 400, 500]) * ms
    t = np.array([310, 2, 98, 205, 399, 503, 301]) * ms  # out of order; two candidates near 300
    lidar = np.array([410, 10, 190, 305]) * ms
    r = sync.synchronise(v, t, lidar, 50 * ms)
    assert r.frames.tolist() == [[0, 1, 1], [2, 3, 2], [3, 6, 3], [4, 4, 0]]
    assert r.left_out.tolist() == [1, 5] and r.reasons == ["no_lidar", "no_lidar"]
    assert np.allclose(r.nearest_ms[:, 0], [-2, 3])
    # one LiDAR message between two visual stamps goes to the tighter set; the other is 'taken'
    r = sync.synchronise(np.array([0, 40]) * ms, np.array([1, 39]) * ms, np.array([25]) * ms, 50 * ms)
    assert r.frames.tolist() == [[1, 1, 0]] and r.reasons == ["lidar_taken"]


stamps = st.lists(st.integers(0, 2000), min_size=0, max_size=25)


@settings(max_examples=200, deadline=None)
@given(v=stamps, t=stamps, lidar=stamps, skew=st.integers(1, 120))
def test_sync_properties(v, t, lidar, skew):
    v, t, lidar = (np.array(a, np.int64) for a in (v, t, lidar))
    r = sync.synchronise(v, t, lidar, skew)
    f = r.frames
    # within the window, each message at most once, frames in stamp order, everything accounted for
    assert np.all(np.abs(t[f[:, 1]] - v[f[:, 0]]) <= skew) and np.all(np.abs(lidar[f[:, 2]] - v[f[:, 0]]) <= skew)
    for col in range(3):
        assert len(set(f[:, col].tolist())) == len(f)
    assert np.all(np.diff(v[f[:, 0]]) >= 0)
    assert sorted(f[:, 0].tolist() + r.left_out.tolist()) == list(range(len(v)))
    # maximal: no left-out visual message has an unused thermal and an unused LiDAR message in its window
    free_t = np.setdiff1d(np.arange(len(t)), f[:, 1])
    free_l = np.setdiff1d(np.arange(len(lidar)), f[:, 2])
    for vi, reason in zip(r.left_out.tolist(), r.reasons, strict=True):
        ok_t = np.any(np.abs(t[free_t] - v[vi]) <= skew)
        ok_l = np.any(np.abs(lidar[free_l] - v[vi]) <= skew)
        assert not (ok_t and ok_l) and reason
