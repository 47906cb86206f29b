"""Message encodings and cloud layouts through real bags: what a rig's drivers publish comes back as the
capture the synth rig wrote (rgb8 with padded rows, mono8, png/jpeg CompressedImage, 16UC1, 32FC1 in
kelvin and Celsius, 16-bit png thermal; packed, Ouster-like, float64, big-endian and organised clouds)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from artuga.datasets.clouds import read_cloud
from ingest_bags import LIDAR_TOPIC, THERMAL_TOPIC, VISUAL_TOPIC, BagSpec, write_capture_bag
from ingest_bags import synth_capture as make_synth_capture

TOPICS = ["--visual-topic", VISUAL_TOPIC, "--thermal-topic", THERMAL_TOPIC, "--lidar-topic", LIDAR_TOPIC]

CASES = {
    "rgb8-padded_32FC1-kelvin_packed-bigendian-organised": (
        BagSpec(storage="ros1", visual_encoding="rgb8", image_row_padding=3, thermal_encoding="32FC1",
                cloud_layout="packed", cloud_bigendian=True, cloud_rows=4, frames=[0, 1, 2]), []),
    "png_png16_float64": (
        BagSpec(storage="sqlite3", visual_encoding="png", thermal_encoding="png", cloud_layout="float64",
                frames=[3, 4]), []),
    "mono8_32FC1-celsius_ouster-reflectivity": (
        BagSpec(storage="mcap", visual_encoding="mono8", thermal_encoding="32FC1C", frames=[0, 5]),
        ["--thermal-units", "celsius", "--intensity-field", "reflectivity"]),
    "jpeg_16UC1_ouster": (BagSpec(storage="ros1", visual_encoding="jpeg", thermal_encoding="16UC1", frames=[2]), []),
    "ros1-lz4-chunks": (BagSpec(storage="ros1", compression="lz4", frames=[1, 4]), []),
    "ros1-bz2-chunks": (BagSpec(storage="ros1", compression="bz2", frames=[0]), []),
    "mcap-zstd-messages": (BagSpec(storage="mcap", compression="message", frames=[1, 4]), []),
    "sqlite3-zstd-file": (BagSpec(storage="sqlite3", compression="file", frames=[2, 3]), []),
}


@pytest.fixture(scope="module")
def synth_capture(tmp_path_factory):
    return make_synth_capture(tmp_path_factory)


@pytest.mark.parametrize("case", list(CASES))
def test_encodings_and_layouts_round_trip(cli, synth_capture, tmp_path, case):
    spec, extra = CASES[case]
    bag = tmp_path / ("rig.bag" if spec.storage == "ros1" else "rig")
    truth = write_capture_bag(synth_capture, bag, spec)
    out = tmp_path / "capture"
    code, stdout, stderr = cli("ingest", "--bag", bag, *TOPICS, "--out", out, *extra, "--json")
    assert code == 0, stderr
    summary = json.loads(stdout)
    assert summary["frames"] == len(truth.complete) == len(list(spec.frames))
    for i, k in enumerate(truth.complete):
        src, dst = f"{truth.source[k]:06d}", f"{i:06d}"
        vis = cv2.imread(str(synth_capture / "visual" / f"{src}.png"), cv2.IMREAD_UNCHANGED)
        got = cv2.imread(str(out / "visual" / f"{dst}.png"), cv2.IMREAD_UNCHANGED)
        if spec.visual_encoding == "mono8":
            assert np.array_equal(got, cv2.cvtColor(vis, cv2.COLOR_BGR2GRAY))
        elif spec.visual_encoding == "jpeg":  # lossy: close, not equal
            assert got.shape == vis.shape and np.abs(got.astype(int) - vis).mean() < 3.0
        else:
            assert np.array_equal(got, vis)
        th = cv2.imread(str(synth_capture / "thermal" / f"{src}.png"), cv2.IMREAD_UNCHANGED)
        got_th = cv2.imread(str(out / "thermal" / f"{dst}.png"), cv2.IMREAD_UNCHANGED)
        assert got_th.dtype == np.uint16 and np.array_equal(got_th, th), spec.thermal_encoding
        a, b = read_cloud(synth_capture / "lidar" / f"{src}.pcd"), read_cloud(out / "lidar" / f"{dst}.pcd")
        assert np.array_equal(a.xyz, b.xyz)
        if "--intensity-field" in extra:  # the Ouster layout's reflectivity field holds index % 200
            assert np.array_equal(b.intensity, np.arange(len(b)) % 200)
        else:
            assert np.array_equal(a.intensity, b.intensity)
    # an organised cloud's unfilled last row is NaN ("no return"): left out and counted
    rows = spec.cloud_rows
    sizes = [len(read_cloud(synth_capture / "lidar" / f"{truth.source[k]:06d}.pcd")) for k in truth.complete]
    assert summary["points_dropped"] == sum(-(-n // rows) * rows - n for n in sizes)
    if rows > 1:
        assert summary["points_dropped"] > 0


def test_celsius_read_as_kelvin_is_flagged(cli, synth_capture, tmp_path):
    """Float thermal in degrees Celsius without --thermal-units celsius: written as told, with a warning."""
    bag = tmp_path / "celsius.bag"
    write_capture_bag(synth_capture, bag, BagSpec(storage="ros1", thermal_encoding="32FC1C", frames=[0]))
    code, stdout, stderr = cli("ingest", "--bag", bag, *TOPICS, "--out", tmp_path / "cap", "--json")
    assert code == 0, stderr
    summary = json.loads(stdout)
    assert len(summary["warnings"]) == 1 and "--thermal-units celsius" in summary["warnings"][0]
    assert THERMAL_TOPIC in summary["warnings"][0] and "read as kelvin" in summary["warnings"][0]
    code, stdout, _ = cli("ingest", "--bag", bag, *TOPICS, "--out", tmp_path / "cap", "--overwrite",
                          "--thermal-units", "celsius", "--json")
    assert code == 0 and json.loads(stdout)["warnings"] == []
