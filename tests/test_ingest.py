"""`artuga ingest` round trip: a synth capture written into real bags (rosbags' writers: ROS 1 .bag,
ROS 2 sqlite3 and mcap, with jitter, drops and out-of-order messages) comes back as the same capture.

The bags are made by tests/ingest_bags.py; each frame of the ingested capture is compared with the
synth frame it came from: byte-identical pixels (8-bit visual, 16-bit thermal), identical points
and intensities, stamps equal to 1 us, one frame per complete set, the dropped sets reported.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import yaml
from artuga.datasets.clouds import read_cloud
from artuga.geometry.calibration import load_calibration
from ingest_bags import LIDAR_TOPIC, THERMAL_TOPIC, VISUAL_TOPIC, BagSpec, BagTruth, write_capture_bag
from ingest_bags import synth_capture as make_synth_capture

TOPICS = ["--visual-topic", VISUAL_TOPIC, "--thermal-topic", THERMAL_TOPIC, "--lidar-topic", LIDAR_TOPIC]
# thermal of frame 2 and LiDAR of frame 4 never recorded; frame 1's cloud arrives 3 s late
DROPS = {"thermal": {2}, "lidar": {4}}


@pytest.fixture(scope="session")
def synth_capture(tmp_path_factory) -> Path:
    return make_synth_capture(tmp_path_factory)


def bag_name(storage: str) -> str:
    return "flight.bag" if storage == "ros1" else f"flight_{storage}"


@pytest.fixture(scope="session", params=["ros1", "mcap", "sqlite3"])
def recorded(request, synth_capture, tmp_path_factory) -> tuple[Path, BagTruth, str]:
    storage = request.param
    bag = tmp_path_factory.mktemp(f"bag_{storage}") / bag_name(storage)
    truth = write_capture_bag(synth_capture, bag, BagSpec(storage=storage, drop=DROPS, late={"lidar": 1}, seed=1))
    return bag, truth, storage


@pytest.fixture(scope="session")
def ingested(recorded, tmp_path_factory) -> tuple[Path, dict, BagTruth]:
    from artuga.app import run

    bag, truth, storage = recorded
    out = tmp_path_factory.mktemp(f"ingested_{storage}") / "capture"
    assert run(["ingest", "--bag", str(bag), *TOPICS, "--out", str(out), "--quiet"]) == 0
    summary = yaml.safe_load((out / "capture.yaml").read_text())
    return out, summary, truth


def test_bag_order_is_not_stamp_order(recorded):
    """The fixture really is out of order: in the bag (log-time order) the header stamps are not sorted."""
    from rosbags.highlevel import AnyReader

    bag, truth, _ = recorded
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in (THERMAL_TOPIC, LIDAR_TOPIC, VISUAL_TOPIC)]
        stamps = []
        for c, _, raw in reader.messages(connections=conns):
            h = reader.deserialize(raw, c.msgtype).header.stamp
            stamps.append(h.sec * 10**9 + h.nanosec)
    assert len(stamps) == 16 and stamps != sorted(stamps)
    assert truth.logs["lidar"][1] - truth.stamps["lidar"][1] > 2.5e9  # the late cloud


def test_one_frame_per_complete_set(ingested):
    out, meta, truth = ingested
    frames = pd.read_csv(out / "frames.csv", dtype={"frame": str})
    assert list(frames.columns) == ["frame", "timestamp", "altitude_m"]
    assert len(frames) == len(truth.complete) == 4
    assert frames["frame"].tolist() == [f"{i:06d}" for i in range(4)]
    expected = np.array([truth.stamps["visual"][k] for k in truth.complete]) / 1e9
    assert np.abs(frames["timestamp"].to_numpy() - expected).max() < 1e-6
    assert frames["altitude_m"].isna().all()
    assert meta["frames"] == 4 and meta["left_out"] == 2
    assert meta["left_out_reasons"] == {"no_lidar": 1, "no_thermal": 1}


def test_pixels_points_and_intensities_are_identical(ingested, synth_capture):
    out, _, truth = ingested
    for i, k in enumerate(truth.complete):
        src, dst = f"{truth.source[k]:06d}", f"{i:06d}"
        for modality in ("visual", "thermal"):
            a = cv2.imread(str(synth_capture / modality / f"{src}.png"), cv2.IMREAD_UNCHANGED)
            b = cv2.imread(str(out / modality / f"{dst}.png"), cv2.IMREAD_UNCHANGED)
            assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), (modality, dst)
        assert cv2.imread(str(out / "thermal" / f"{dst}.png"), cv2.IMREAD_UNCHANGED).dtype == np.uint16
        ca, cb = read_cloud(synth_capture / "lidar" / f"{src}.pcd"), read_cloud(out / "lidar" / f"{dst}.pcd")
        assert len(ca) > 1000 and np.array_equal(ca.xyz, cb.xyz) and np.array_equal(ca.intensity, cb.intensity)


def test_left_out_csv_lists_the_dropped_sets(ingested):
    out, _, truth = ingested
    left = pd.read_csv(out / "left_out.csv")
    assert list(left.columns) == ["visual_index", "stamp", "reason", "thermal_dt_ms", "lidar_dt_ms"]
    assert sorted(left["reason"]) == ["no_lidar", "no_thermal"]
    by_reason = dict(zip(left["reason"], left["stamp"], strict=True))
    assert abs(by_reason["no_thermal"] - truth.stamps["visual"][2] / 1e9) < 1e-6
    assert abs(by_reason["no_lidar"] - truth.stamps["visual"][4] / 1e9) < 1e-6
    row = left[left["reason"] == "no_thermal"].iloc[0]
    assert np.isnan(row["thermal_dt_ms"]) and abs(row["lidar_dt_ms"]) <= 8.0


def test_calibration_from_camera_info_and_tf_static(ingested, synth_capture):
    out, meta, _ = ingested
    got, want = load_calibration(out / "calibration.yaml"), load_calibration(synth_capture / "calibration.yaml")
    for cam in ("visual", "thermal"):
        g, w = getattr(got, cam), getattr(want, cam)
        assert (g.width, g.height) == (w.width, w.height)
        assert np.array_equal(g.K, w.K) and np.array_equal(g.dist, w.dist)
    # through base_link and back, quaternions in between
    assert np.abs(got.T_visual_lidar - want.T_visual_lidar).max() < 1e-9
    assert np.abs(got.T_visual_thermal - want.T_visual_thermal).max() < 1e-9
    assert meta["calibration"]["source"] == "bag"
    assert meta["calibration"]["camera_info"] == {"visual": "/rig/visual/camera_info",
                                                  "thermal": "/rig/thermal/camera_info"}


def test_capture_yaml_records_bags_topics_and_options(ingested, recorded):
    out, meta, _ = ingested
    bag, _, storage = recorded
    assert meta["generator"] == "artuga ingest"
    assert meta["bags"] == [str(bag.resolve())]
    assert meta["storage"] == ("ros1" if storage == "ros1" else "ros2")
    assert meta["topics"]["visual"]["topic"] == VISUAL_TOPIC and meta["topics"]["visual"]["encoding"] == "bgr8"
    assert meta["topics"]["thermal"]["encoding"] == "mono16"
    assert meta["topics"]["lidar"]["point_step"] == 48 and meta["topics"]["lidar"]["intensity_field"] == "intensity"
    assert meta["options"]["max_skew_ms"] == 50.0 and meta["options"]["every"] == 1
    assert not list(out.parent.glob(".*partial*"))


def test_json_summary_keys_and_every(cli, recorded, tmp_path):
    bag, truth, _ = recorded
    code, stdout, stderr = cli("ingest", "--bag", bag, *TOPICS, "--out", tmp_path / "cap", "--every", "2", "--json")
    assert code == 0, stderr
    summary = json.loads(stdout)
    for key in ("out", "bags", "storage", "frames", "messages", "left_out", "left_out_reasons", "every_skipped",
                "unused", "skew_ms", "calibration", "seconds", "fps"):
        assert key in summary, key
    assert summary["frames"] == 2 and summary["every_skipped"] == 2 and summary["left_out"] == 2
    assert summary["messages"] == {"visual": 6, "thermal": 5, "lidar": 5}
    assert summary["skew_ms"]["thermal"]["max_abs_ms"] <= 8.0
    frames = pd.read_csv(tmp_path / "cap" / "frames.csv")
    expected = [truth.stamps["visual"][k] / 1e9 for k in truth.complete[::2]]
    assert np.abs(frames["timestamp"].to_numpy() - expected).max() < 1e-6


def test_start_end_select_visual_messages_by_log_time(cli, recorded, tmp_path):
    bag, truth, _ = recorded
    first = min(min(v.values()) for v in truth.logs.values())  # the bag's first message
    lo, hi = first + 0.15e9, first + 0.45e9
    window = [k for k, log in truth.logs["visual"].items() if lo <= log < hi]
    code, stdout, stderr = cli("ingest", "--bag", bag, *TOPICS, "--out", tmp_path / "cap", "--start", "0.15",
                               "--end", "0.45", "--json")
    assert code == 0, stderr
    summary = json.loads(stdout)
    assert summary["visual_in_window"] == len(window)
    assert summary["frames"] == len([k for k in truth.complete if k in window]) >= 1
    frames = pd.read_csv(tmp_path / "cap" / "frames.csv")
    expected = sorted(truth.stamps["visual"][k] / 1e9 for k in truth.complete if k in window)
    assert np.abs(frames["timestamp"].to_numpy() - expected).max() < 1e-6


def test_list_prints_topics_types_counts(cli, recorded):
    bag, _, _ = recorded
    code, stdout, stderr = cli("ingest", "--bag", bag, "--list")
    assert code == 0, stderr
    for topic in (VISUAL_TOPIC, THERMAL_TOPIC, LIDAR_TOPIC, "/tf_static", "/rig/visual/camera_info"):
        assert topic in stdout
    assert "sensor_msgs/msg/PointCloud2" in stdout
    code, stdout, _ = cli("ingest", "--bag", bag, "--list", "--json")
    listing = json.loads(stdout)
    counts = {t["topic"]: t["count"] for t in listing["topics"]}
    assert counts[VISUAL_TOPIC] == 6 and counts[THERMAL_TOPIC] == 5 and counts[LIDAR_TOPIC] == 5
    assert listing["duration_s"] > 0.5


def test_calibration_file_is_validated_and_copied(cli, recorded, synth_capture, tmp_path):
    bag, _, _ = recorded
    code, _, stderr = cli("ingest", "--bag", bag, *TOPICS, "--out", tmp_path / "cap", "--calibration",
                          synth_capture / "calibration.yaml")
    assert code == 0, stderr
    assert (tmp_path / "cap" / "calibration.yaml").read_bytes() == (synth_capture / "calibration.yaml").read_bytes()
    meta = yaml.safe_load((tmp_path / "cap" / "capture.yaml").read_text())
    assert meta["calibration"]["source"] == str(synth_capture / "calibration.yaml")


@pytest.mark.slow
def test_command_line_loads_no_bag_reader():
    """`artuga ingest --help` does not import rosbags or numpy (its defaults come from a light module)."""
    from fresh_imports import imported_by

    codes, _, modules = imported_by(["ingest", "--help"])
    assert codes == [0] and "artuga.commands.ingest" in modules
    assert [m for m in ("rosbags", "numpy", "artuga.ingest.convert") if m in modules] == []


def test_split_ros1_bags_and_a_bare_mcap_file(cli, synth_capture, tmp_path):
    """A recording split over two .bag files is read as one; a ROS 2 .mcap file without its folder too."""
    first, second = tmp_path / "flight_0.bag", tmp_path / "flight_1.bag"
    t0 = write_capture_bag(synth_capture, first, BagSpec(storage="ros1", frames=[0, 1, 2], seed=3))
    t1 = write_capture_bag(synth_capture, second, BagSpec(storage="ros1", frames=[3, 4, 5], seed=4,
                                                          camera_info=False, tf_static=False))
    code, stdout, stderr = cli("ingest", "--bag", first, "--bag", second, *TOPICS, "--out", tmp_path / "cap",
                               "--json")
    assert code == 0, stderr
    assert json.loads(stdout)["frames"] == 6
    frames = pd.read_csv(tmp_path / "cap" / "frames.csv")
    expected = sorted([t0.stamps["visual"][k] for k in t0.complete] + [t1.stamps["visual"][k] for k in t1.complete])
    assert np.abs(frames["timestamp"].to_numpy() - np.array(expected) / 1e9).max() < 1e-6
    folder = tmp_path / "flight_mcap"
    write_capture_bag(synth_capture, folder, BagSpec(storage="mcap", frames=[0, 1]))
    bare = next(folder.glob("*.mcap"))
    code, stdout, stderr = cli("ingest", "--bag", bare, *TOPICS, "--out", tmp_path / "cap2", "--json")
    assert code == 0, stderr
    assert json.loads(stdout)["frames"] == 2
