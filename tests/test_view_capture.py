"""`artuga view --capture`: the MCAP file read back with the mcap reader, every message decoded with
the schema it carries, and compared with the capture's own files (docs/view.md#capture)."""

from __future__ import annotations

import hashlib
import sys

import numpy as np
import pytest
from artuga.annotate.records import ANNOTATIONS, annotations_text
from artuga.app import run
from artuga.datasets.capture import CaptureLayout, read_frames, read_ground_truth
from artuga.datasets.clouds import read_cloud
from artuga.geometry.calibration import load_calibration
from scipy.spatial.transform import Rotation
from view_decode import boxes, cloud_arrays, image_array, ns, read_mcap

pytest.importorskip("foxglove", reason="the view extra is not installed (pip install 'artuga[view]')")
FRAMES = 4


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    """A 4-frame 160x120 capture with an annotations.csv: frame 0 auto-accepted by visual and thermal,
    frame 1 needs review, frame 2 reviewed, frame 3 has no row."""
    from artuga.datasets.synth.generate import SynthConfig, generate_capture

    root = tmp_path_factory.mktemp("viewcap") / "capture"
    generate_capture(root, SynthConfig(frames=FRAMES, seed=3, visual_size=(160, 120), negatives=0.25), workers=1)
    truth = read_ground_truth(root)
    rows = []
    for frame, status, sensors in (("000000", "auto-accepted", "visual|thermal"), ("000001", "needs-review", "lidar"),
                                   ("000002", "reviewed", "visual")):
        box, obj = truth[frame]
        rows.append({"frame": frame, "status": status, "objectness": 1, "xmin": 10.5, "ymin": 20.25, "xmax": 60.0,
                     "ymax": 70.125, "confidence": 0.875, "sensors": sensors, "spread_px": 1.5, "visible": 1.0,
                     "visual": "ArUco id 0, RMS 0.12 px", "thermal": "5 heaters, RMS 0.3 px",
                     "lidar": "not found: too few returns", "reason": "" if status != "needs-review" else "spread",
                     "decision": "accept" if status == "reviewed" else ""})
    (root / ANNOTATIONS).write_text(annotations_text(rows), encoding="utf-8")
    return root


@pytest.fixture(scope="module")
def written(capture, tmp_path_factory):
    out = tmp_path_factory.mktemp("viewout") / "cap.mcap"
    assert run(["view", "--capture", str(capture), "--out", str(out), "--quiet"]) == 0
    return out, read_mcap(out)


def test_topics_and_schemas(written):
    assert written[1].schemas() == {
        "/tf": "foxglove.FrameTransforms", "/visual/calibration": "foxglove.CameraCalibration",
        "/visual/image": "foxglove.CompressedImage", "/thermal/calibration": "foxglove.CameraCalibration",
        "/thermal/image": "foxglove.RawImage", "/thermal/colour": "foxglove.CompressedImage",
        "/lidar/points": "foxglove.PointCloud", "/visual/annotations/ground_truth": "foxglove.ImageAnnotations",
        "/visual/annotations/proposal": "foxglove.ImageAnnotations",
        "/visual/annotations/visual": "foxglove.ImageAnnotations",
        "/visual/annotations/thermal": "foxglove.ImageAnnotations",
        "/visual/annotations/lidar": "foxglove.ImageAnnotations"}


def test_every_message_is_on_its_frames_csv_stamp(written, capture):
    table = read_frames(CaptureLayout(capture).frames)
    want = [round(t * 1e9) for t in table.timestamp]
    for topic in written[1].schemas():
        got = written[1].topic(topic)
        assert [t for t, _ in got] == want, topic
        for t, msg in got:
            if hasattr(msg, "timestamp"):
                assert ns(msg.timestamp) == t, topic
            for tr in getattr(msg, "transforms", []):
                assert ns(tr.timestamp) == t


def test_images_are_the_pngs(written, capture):
    import cv2

    layout = CaptureLayout(capture)
    frames = read_frames(layout.frames).frame
    for (_, vis), (_, th), (_, col), frame in zip(written[1].topic("/visual/image"), written[1].topic("/thermal/image"),
                                                  written[1].topic("/thermal/colour"), frames, strict=True):
        assert vis.format == "png" and vis.frame_id == "visual"
        assert vis.data == layout.visual(frame).read_bytes()  # the file itself, so the same pixels
        raw = cv2.imread(str(layout.thermal(frame)), cv2.IMREAD_UNCHANGED)
        assert raw.dtype == np.uint16 and th.encoding == "mono16" and th.frame_id == "thermal"
        np.testing.assert_array_equal(image_array(th), raw)
        shown = cv2.imdecode(np.frombuffer(col.data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert col.format == "png" and shown.shape == (*raw.shape, 3) and shown.dtype == np.uint8


def test_clouds_are_the_pcds(written, capture):
    layout = CaptureLayout(capture)
    for (_, msg), frame in zip(written[1].topic("/lidar/points"), read_frames(layout.frames).frame, strict=True):
        cloud = read_cloud(layout.lidar(frame))
        got = cloud_arrays(msg)
        assert msg.frame_id == "lidar" and len(got["x"]) == len(cloud) > 0
        # the PCDs hold float32, which the message carries unchanged: exact
        np.testing.assert_array_equal(np.stack([got["x"], got["y"], got["z"]], 1), cloud.xyz.astype(np.float32))
        np.testing.assert_array_equal(got["intensity"], cloud.intensity.astype(np.float32))


def _matrix(tr) -> np.ndarray:
    T = np.eye(4)
    q = tr.rotation
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = [tr.translation.x, tr.translation.y, tr.translation.z]
    return T


def test_transforms_and_intrinsics_are_calibration_yaml(written, capture):
    calib = load_calibration(CaptureLayout(capture).calibration)
    for _, msg in written[1].topic("/tf"):
        got = {(tr.parent_frame_id, tr.child_frame_id): _matrix(tr) for tr in msg.transforms}
        assert set(got) == {("visual", "lidar"), ("visual", "thermal")}
        np.testing.assert_allclose(got["visual", "lidar"], calib.T_visual_lidar, atol=1e-9)
        np.testing.assert_allclose(got["visual", "thermal"], calib.T_visual_thermal, atol=1e-9)
    for topic, cam in (("/visual/calibration", calib.visual), ("/thermal/calibration", calib.thermal)):
        for _, msg in written[1].topic(topic):
            assert (msg.width, msg.height) == (cam.width, cam.height)
            np.testing.assert_array_equal(np.reshape(msg.K, (3, 3)), cam.K)
            np.testing.assert_array_equal(list(msg.D)[: len(cam.dist)], cam.dist)
    assert written[1].metadata["calibration"]["calibration.yaml"] == calib.to_yaml()


def test_ground_truth_is_a_layer(written, capture):
    truth = read_ground_truth(capture)
    frames = read_frames(CaptureLayout(capture).frames).frame
    for (_, msg), frame in zip(written[1].topic("/visual/annotations/ground_truth"), frames, strict=True):
        box, obj = truth[frame]
        got = boxes(msg)
        if obj == 1:
            assert len(got) == 1
            np.testing.assert_allclose(got[0], box, atol=1e-9)  # doubles in the message: exact up to round-off
        else:
            assert got == [] and "no marker" in msg.texts[0].text


def test_annotations_are_a_layer_per_sensor_with_the_status(written):
    proposal = written[1].topic("/visual/annotations/proposal")
    status = [{kv.key: kv.value for kv in msg.metadata}.get("status") for _, msg in proposal]
    assert status == ["auto-accepted", "needs-review", "reviewed", None]
    np.testing.assert_allclose(boxes(proposal[0][1])[0], [10.5, 20.25, 60.0, 70.125], atol=1e-12)
    assert "not annotated" in proposal[3][1].texts[0].text
    agree = {s: [len(boxes(m)) for _, m in written[1].topic(f"/visual/annotations/{s}")]
             for s in ("visual", "thermal", "lidar")}
    assert agree == {"visual": [1, 0, 1, 0], "thermal": [1, 0, 0, 0], "lidar": [0, 1, 0, 0]}
    first = written[1].topic("/visual/annotations/lidar")[0][1]
    assert first.texts[0].text == "lidar: not found: too few returns [auto-accepted]"


def test_same_capture_same_bytes(written, capture, tmp_path):
    again = tmp_path / "again.mcap"
    assert run(["view", "--capture", str(capture), "--out", str(again), "--quiet"]) == 0
    assert hashlib.sha256(again.read_bytes()).digest() == hashlib.sha256(written[0].read_bytes()).digest()


def test_existing_output_is_refused_without_overwrite(written, capture, cli):
    code, _, err = cli("view", "--capture", capture, "--out", written[0])
    assert code == 1 and err.strip().endswith("exists (use --overwrite to replace it)")
    assert not list(written[0].parent.glob(".*.partial*"))


@pytest.mark.parametrize("args, words", [
    (["--out", "x.mcap", "--capture", "c", "--data", "d"], "give --capture or --data, not both"),
    (["--capture", "c"], "give --out FILE, --live, or both"),
    (["--out", "x.mcap", "--predictions", "p.csv"], "--predictions goes with --data"),
])
def test_bad_usage_is_one_line_exit_2(args, words, cli):
    code, _, err = cli("view", *args)
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1


def test_a_missing_capture_is_one_line_exit_1(tmp_path, cli):
    code, _, err = cli("view", "--capture", tmp_path / "nope", "--out", tmp_path / "x.mcap")
    assert code == 1 and err.strip() == f"artuga: error: {tmp_path / 'nope'}: capture folder not found"


def test_without_the_sdk_the_command_names_the_extra(capture, tmp_path, cli, monkeypatch):
    monkeypatch.setitem(sys.modules, "foxglove", None)
    code, _, err = cli("view", "--capture", capture, "--out", tmp_path / "x.mcap")
    assert code == 1 and "pip install 'artuga[view]'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.mcap").exists()


def test_the_capture_layout_names_only_topics_it_gets(written):
    from test_view_layouts import layout_topics

    assert layout_topics("capture") <= set(written[1].schemas())


def test_the_capture_preview_draws_the_layout_from_the_file(written, tmp_path):
    import cv2
    from artuga.view.preview import PANEL_H, write_preview

    out = write_preview(written[0], "capture", tmp_path / "preview.png")
    img = cv2.imread(str(out))
    assert img.shape[0] == PANEL_H and img.std() > 0

