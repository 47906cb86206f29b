"""`artuga split`: stratified, seeded, copies follow their source, bad ratios are usage errors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import yaml
from artuga.datasets.labels import read_labels


def make_dataset(root, n=100, n_neg=20, copies=0):
    root.mkdir()
    (root / "dataset.yaml").write_text(yaml.safe_dump({"name": "t", "image_size": [160, 160],
                                                       "channels": ["visual", "thermal", "lidar"]}))
    rows = []
    for i in range(n):
        neg = i < n_neg
        box = ["", "", "", ""] if neg else [10.0, 12.0, 50.0, 60.0]
        rows.append([f"images/{i:04d}.png", *box, 0 if neg else 1, "", ""])
        for k in range(copies):
            rows.append([f"images/{i:04d}_aug{k}.png", *box, 0 if neg else 1, f"images/{i:04d}.png", "hflip"])
    pd.DataFrame(rows, columns=["image", "xmin", "ymin", "xmax", "ymax", "objectness", "source", "ops"]).to_csv(
        root / "labels.csv", index=False)
    return root


def test_split_is_stratified_and_seeded(cli, tmp_path):
    data = make_dataset(tmp_path / "d", n=914, n_neg=137)
    code, out, err = cli("split", "--data", data, "--json")
    assert code == 0, err
    counts = json.loads(out)
    assert sum(c["images"] for c in counts.values()) == 914
    # largest remainder: 731.2/91.4/91.4 -> the image left over goes to val (the first tied remainder)
    assert [counts[s]["images"] for s in ("train", "val", "test")] == [731, 92, 91]
    # each split keeps the positive rate within one image of the whole
    for c in counts.values():
        assert abs(c["positives"] - c["images"] * 777 / 914) <= 1.5
    first = read_labels(data / "labels.csv")["split"].tolist()
    cli("split", "--data", data)
    assert read_labels(data / "labels.csv")["split"].tolist() == first
    cli("split", "--data", data, "--seed", "1")
    assert read_labels(data / "labels.csv")["split"].tolist() != first
    meta = yaml.safe_load((data / "dataset.yaml").read_text())
    assert meta["split"]["counts"]["train"]["images"] == 731


def test_copies_follow_their_source(cli, tmp_path):
    data = make_dataset(tmp_path / "d", n=50, n_neg=10, copies=3)
    assert cli("split", "--data", data)[0] == 0
    df = read_labels(data / "labels.csv")
    key = df["source"].where(df["source"].notna(), df["image"])
    assert (df.groupby(key)["split"].nunique() == 1).all()


@pytest.mark.parametrize("ratios", ["80/20", "a/b/c", "-1/50/51"])
def test_bad_ratios_exit_2(cli, tmp_path, ratios):
    data = make_dataset(tmp_path / "d", n=10, n_neg=2)
    before = (data / "labels.csv").read_bytes()
    code, _, err = cli("split", "--data", data, "--ratios", ratios)
    assert code == 2 and "--ratios" in err and len(err.strip().splitlines()) == 1
    assert (data / "labels.csv").read_bytes() == before


def test_missing_dataset_exits_1(cli, tmp_path):
    code, _, err = cli("split", "--data", tmp_path / "nothing")
    assert code == 1 and "dataset.yaml" in err and len(err.strip().splitlines()) == 1


def test_bad_labels_row_named(cli, tmp_path):
    data = make_dataset(tmp_path / "d", n=5, n_neg=1)
    df = pd.read_csv(data / "labels.csv")
    df.loc[3, "xmin"] = 99.0  # xmin > xmax
    df.to_csv(data / "labels.csv", index=False)
    code, _, err = cli("split", "--data", data)
    assert code == 1 and "row 5" in err and "labels.csv" in err
    assert np.isclose(pd.read_csv(data / "labels.csv").loc[3, "xmin"], 99.0)


def test_unlabelled_images_are_refused(cli, tmp_path):
    data = make_dataset(tmp_path / "d", n=10, n_neg=2)
    text = (data / "labels.csv").read_text().splitlines()
    text[3] = "images/0002.png,,,,,,,"  # empty objectness: not labelled yet
    text[4] = "images/0003.png,,,,,,,"
    (data / "labels.csv").write_text("\n".join(text) + "\n")
    before = (data / "labels.csv").read_bytes()
    code, out, err = cli("split", "--data", data)
    assert code == 1 and out == "" and len(err.strip().splitlines()) == 1, err
    assert "labels.csv" in err and "2 unlabelled images" in err and "artuga annotate" in err
    assert (data / "labels.csv").read_bytes() == before
