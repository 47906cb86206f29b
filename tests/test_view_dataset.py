"""`artuga view --data`: a fused dataset as an MCAP file, read back and decoded, compared with its
images, labels.csv and predictions.csv (docs/view.md#dataset)."""

from __future__ import annotations

import hashlib

import cv2
import numpy as np
import pandas as pd
import pytest
from artuga.app import run
from artuga.datasets.fused import DatasetInfo, write_dataset_info
from artuga.datasets.labels import UNLABELLED, write_labels
from artuga.datasets.predictions import predictions_frame, write_predictions
from view_decode import boxes, image_array, read_mcap

pytest.importorskip("foxglove", reason="the view extra is not installed (pip install 'artuga[view]')")
SIZE = 32
IMAGES = ["images/a.png", "images/b.png", "images/a_aug0.png", "images/c.png"]
BOXES = [[2.5, 3.25, 20.0, 30.0], [np.nan] * 4, [4.0, 5.0, 12.5, 13.75], [np.nan] * 4]
OBJECTNESS = [1, 0, 1, UNLABELLED]
SPLITS = ["train", "val", "train", "test"]
SOURCES = [None, None, "images/a.png", None]
OPS = [None, None, "hflip;drop(thermal)", None]
PRED = [("images/a.png", 0.91, [2.0, 3.0, 21.0, 29.5]), ("images/a.png", 0.25, [0.0, 0.0, 8.0, 8.0]),
        ("images/b.png", 0.125, [10.0, 10.0, 14.0, 14.0])]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Four 32x32 fused images (a positive, a negative, an augmented copy, an unlabelled image), with predictions."""
    root = tmp_path_factory.mktemp("viewds") / "dataset"
    (root / "images").mkdir(parents=True)
    rng = np.random.default_rng(0)
    for name in IMAGES:
        cv2.imwrite(str(root / name), rng.integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8))
    write_dataset_info(root, DatasetInfo("tiny", (SIZE, SIZE), extra={"fuse": {"thermal_mode": "ambient"}}))
    b = np.array(BOXES)
    write_labels(root / "labels.csv", pd.DataFrame({
        "image": IMAGES, "xmin": b[:, 0], "ymin": b[:, 1], "xmax": b[:, 2], "ymax": b[:, 3],
        "objectness": OBJECTNESS, "split": SPLITS, "source": SOURCES, "ops": OPS}))
    write_predictions(root / "predictions.csv", predictions_frame([p[0] for p in PRED], np.array([p[1] for p in PRED]),
                                                                  np.array([p[2] for p in PRED])))
    return root


@pytest.fixture(scope="module")
def written(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("viewdsout") / "ds.mcap"
    assert run(["view", "--data", str(dataset), "--predictions", str(dataset / "predictions.csv"), "--out", str(out),
                "--quiet"]) == 0
    return out, read_mcap(out)


def test_topics_times_and_images(written, dataset):
    got = written[1]
    assert set(got.schemas()) == {"/fused/stack", "/fused/visual", "/fused/thermal", "/fused/lidar",
                                  "/fused/annotations/label", "/fused/annotations/prediction"}
    for topic in got.schemas():
        assert [t for t, _ in got.topic(topic)] == [i * 100_000_000 for i in range(len(IMAGES))], topic
    for i, name in enumerate(IMAGES):
        png = cv2.imread(str(dataset / name), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(image_array(got.topic("/fused/stack")[i][1]), png)
        for c, channel in enumerate(("visual", "thermal", "lidar")):
            msg = got.topic(f"/fused/{channel}")[i][1]
            assert msg.encoding == "mono8"
            np.testing.assert_array_equal(image_array(msg), png[..., c])


def _meta(msg) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.metadata}


def test_labels_layer_with_split_and_ops(written):
    for i, (_, msg) in enumerate(written[1].topic("/fused/annotations/label")):
        meta = _meta(msg)
        assert meta["split"] == SPLITS[i] and meta["image"] == IMAGES[i]
        assert meta["ops"] == (OPS[i] or "") and meta["source"] == (SOURCES[i] or "")
        got = boxes(msg)
        if OBJECTNESS[i] == 1:
            # labels.csv keeps 4 decimals; these boxes are exact in it and in the message's doubles
            np.testing.assert_allclose(got[0], BOXES[i], atol=1e-9)
        else:
            assert got == []
    texts = [[t.text for t in m.texts] for _, m in written[1].topic("/fused/annotations/label")]
    assert texts[2] == ["label: marker", "train: images/a_aug0.png", "ops: hflip;drop(thermal)"]
    assert texts[3][0] == "unlabelled" and texts[1][0] == "label: no marker"


def test_predictions_layer_with_scores(written):
    layers = written[1].topic("/fused/annotations/prediction")
    by_image: dict[str, list] = {}
    for name, score, box in PRED:
        by_image.setdefault(name, []).append((score, box))
    for (_, msg), name in zip(layers, IMAGES, strict=True):
        want = by_image.get(name, [])
        got = boxes(msg)
        assert len(got) == len(want)
        for g, (_, box) in zip(got, want, strict=True):
            np.testing.assert_allclose(g, box, atol=1e-6)  # predictions.csv keeps 6 decimals
        scores = [float(s) for s in _meta(msg)["scores"].split()]
        np.testing.assert_allclose(scores, [s for s, _ in want], atol=1e-6)
        assert [t.text for t in msg.texts] == ([f"prediction {s:.3f}" for s, _ in want] or ["no prediction"])


def test_dataset_metadata(written):
    meta = written[1].metadata["dataset"]
    assert meta["images"] == "4" and meta["splits"] == "test=1 train=2 val=1"
    assert "thermal_mode: ambient" in meta["dataset.yaml"]


def test_same_dataset_same_bytes(written, dataset, tmp_path):
    again = tmp_path / "again.mcap"
    assert run(["view", "--data", str(dataset), "--predictions", str(dataset / "predictions.csv"), "--out", str(again),
                "--quiet"]) == 0
    assert hashlib.sha256(again.read_bytes()).digest() == hashlib.sha256(written[0].read_bytes()).digest()


def test_a_prediction_of_an_unknown_image_is_refused(dataset, tmp_path, cli):
    bad = tmp_path / "predictions.csv"
    write_predictions(bad, predictions_frame(["images/zzz.png"], np.array([0.5]), np.array([[0.0, 0.0, 1.0, 1.0]])))
    code, _, err = cli("view", "--data", dataset, "--predictions", bad, "--out", tmp_path / "x.mcap")
    assert code == 1 and f"{bad}: row 2: image 'images/zzz.png' is not in the labels" in err
    assert not (tmp_path / "x.mcap").exists()


def test_the_dataset_layout_names_only_topics_it_gets(written):
    from test_view_layouts import layout_topics

    assert layout_topics("dataset") <= set(written[1].schemas())


def test_the_dataset_preview_draws_the_layout_from_the_file(written, tmp_path):
    import cv2
    from artuga.view.preview import PANEL_H, write_preview

    out = write_preview(written[0], "dataset", tmp_path / "preview.png")
    img = cv2.imread(str(out))
    assert img.shape[0] == PANEL_H and img.std() > 0

