"""`artuga annotate export/import`: COCO (pycocotools loads it, AP 1.000 on its own boxes), YOLO and Pascal VOC
round trips (same boxes, same negatives), Label Studio pre-annotations, and bad foreign files."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml
from annotate_fixtures import labels_bytes, make_dataset, mixed_rows
from artuga.annotate.exchange.items import read_dataset
from artuga.annotate.exchange.voc import from_voc, to_voc


@pytest.fixture
def dataset(tmp_path):
    return make_dataset(tmp_path / "data", mixed_rows())


def _labels(root):
    ds = read_dataset(root)
    return {it.image: (it.objectness, it.box) for it in ds.items}


def _blank(src, dst):
    """A copy of the dataset whose labels are all wrong (every image a negative), for an import to fix."""
    shutil.copytree(src, dst)
    text = "image,xmin,ymin,xmax,ymax,objectness,split\n" + "".join(
        f"images/{i:04d}.png,,,,,0,{r[5]}\n" for i, r in enumerate(mixed_rows()))
    (dst / "labels.csv").write_text(text)
    return dst


def _same(a, b, tol):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k][0] == b[k][0], k
        if a[k][0] == 1:
            assert np.abs(a[k][1] - b[k][1]).max() <= tol, (k, a[k][1], b[k][1])


def test_coco_loads_in_pycocotools_and_scores_ap_1(dataset, tmp_path, cli):
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    out = tmp_path / "coco.json"
    code, _, err = cli("annotate", "export", "--data", dataset, "--format", "coco", "--out", out)
    assert code == 0, err
    gt = COCO(str(out))
    assert len(gt.getImgIds()) == 8 and len(gt.getAnnIds()) == 5 and gt.loadCats(1)[0]["name"] == "artuga_marker"
    negatives = [i for i in gt.getImgIds() if not gt.getAnnIds(imgIds=[i])]
    assert len(negatives) == 3
    ann = gt.loadAnns(gt.getAnnIds())[0]
    assert ann["bbox"] == [10.25, 5.5, 30.5, 24.5] and ann["area"] == pytest.approx(30.5 * 24.5)
    assert ann["iscrowd"] == 0
    dets = [{"image_id": a["image_id"], "category_id": 1, "bbox": a["bbox"], "score": 1.0}
            for a in gt.loadAnns(gt.getAnnIds())]
    ev = COCOeval(gt, gt.loadRes(dets), "bbox")
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
    assert ev.stats[0] == pytest.approx(1.0) and ev.stats[1] == pytest.approx(1.0)


def test_coco_round_trip(dataset, tmp_path):
    from artuga.annotate.exchange.formats import export_dataset, import_dataset

    export_dataset(dataset, "coco", tmp_path / "coco.json")
    other = _blank(dataset, tmp_path / "other")
    s = import_dataset(other, "coco", tmp_path / "coco.json")
    assert s["imported"] == 8 and s["positives"] == 5 and s["negatives"] == 3
    _same(_labels(other), _labels(dataset), 1e-4)
    assert [it.split for it in read_dataset(other).items] == [r[5] for r in mixed_rows()]  # splits kept


def test_yolo_round_trip(dataset, tmp_path, cli):
    out = tmp_path / "yolo"
    code, _, err = cli("annotate", "export", "--data", dataset, "--format", "yolo", "--out", out)
    assert code == 0, err
    data = yaml.safe_load((out / "data.yaml").read_text())
    assert data["nc"] == 1 and data["names"] == {0: "artuga_marker"}
    assert {data[s] for s in ("train", "val", "test")} == {"train.txt", "val.txt", "test.txt"}
    for line in (out / "train.txt").read_text().split():  # every listed image is beside its labels
        assert (out / line).is_file() and (out / line.replace("images", "labels").replace(".png", ".txt")).is_file()
    assert (out / "labels" / "0001.txt").read_text() == ""  # a negative: an empty label file
    cx, cy, w, h = (float(v) for v in (out / "labels" / "0000.txt").read_text().split()[1:])
    assert (cx, cy, w, h) == pytest.approx(((10.25 + 40.75) / 2 / 96, (5.5 + 30) / 2 / 64, 30.5 / 96, 24.5 / 64))
    other = _blank(dataset, tmp_path / "other")
    code, _, err = cli("annotate", "import", "--format", "yolo", "--src", out, "--data", other)
    assert code == 0, err
    _same(_labels(other), _labels(dataset), 0.5)


def test_voc_round_trip_and_convention(dataset, tmp_path, cli):
    assert to_voc(np.array([10.0, 20.0, 30.0, 40.0]), 96, 64) == (11, 21, 30, 40)  # 1-based, inclusive
    assert np.allclose(from_voc(11, 21, 30, 40), [10, 20, 30, 40])
    assert to_voc(np.array([0.0, 0.0, 96.0, 64.0]), 96, 64) == (1, 1, 96, 64)  # the whole image
    out = tmp_path / "voc"
    code, _, err = cli("annotate", "export", "--data", dataset, "--format", "voc", "--out", out)
    assert code == 0, err
    xml = ET.parse(out / "Annotations" / "0001.xml").getroot()
    assert xml.find("object") is None and xml.findtext("size/width") == "96"  # a negative: no object
    assert (out / "ImageSets" / "Main" / "val.txt").read_text().split() == ["0003", "0004"]
    other = _blank(dataset, tmp_path / "other")
    code, _, err = cli("annotate", "import", "--format", "voc", "--src", out, "--data", other)
    assert code == 0, err
    _same(_labels(other), _labels(dataset), 1.0)
    _same(_labels(other), {k: (o, None if b is None else np.floor(b + 0.5)) for k, (o, b) in _labels(dataset).items()},
          0.5 + 1e-9)  # exactly the integer pixel corners


def test_labelstudio_pre_annotations(dataset, tmp_path):
    from artuga.annotate.exchange.formats import export_dataset

    s = export_dataset(dataset, "labelstudio", tmp_path / "ls.json")
    tasks = json.loads((tmp_path / "ls.json").read_text())
    assert len(tasks) == 8 and s["positives"] == 5 and "RectangleLabels" in s["label_config"]
    first = tasks[0]
    assert first["data"]["image"] == "/data/local-files/?d=data/images/0000.png"
    (res,) = first["predictions"][0]["result"]
    v = res["value"]
    assert (v["x"], v["y"], v["width"], v["height"]) == pytest.approx(
        (100 * 10.25 / 96, 100 * 5.5 / 64, 100 * 30.5 / 96, 100 * 24.5 / 64))
    assert res["original_width"] == 96 and v["rectanglelabels"] == ["artuga_marker"] and res["score"] == 1.0
    assert tasks[1]["predictions"][0]["result"] == []  # a negative stays a negative


def _coco(dataset, tmp_path, edit):
    from artuga.annotate.exchange.formats import export_dataset

    export_dataset(dataset, "coco", tmp_path / "c.json")
    data = json.loads((tmp_path / "c.json").read_text())
    edit(data)
    (tmp_path / "c.json").write_text(json.dumps(data))
    return tmp_path / "c.json"


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["categories"].append({"id": 2, "name": "person"}), "categories must be exactly one"),
    (lambda d: d["images"].append({"id": 99, "file_name": "images/elsewhere.png", "width": 96, "height": 64}),
     "images[8]: file_name 'images/elsewhere.png' is not an image of the dataset"),
    (lambda d: d["annotations"][2].update(category_id=7), "annotations[2]: category_id 7"),
    (lambda d: d["annotations"].append({**d["annotations"][0], "id": 50}), "annotations[5]: a second box"),
])
def test_bad_coco_is_refused_and_changes_nothing(dataset, tmp_path, cli, edit, message):
    src = _coco(dataset, tmp_path, edit)
    before = labels_bytes(dataset)
    code, out, err = cli("annotate", "import", "--format", "coco", "--src", src, "--data", dataset)
    line = " ".join(err.split())
    assert code == 1 and out == "" and len(err.strip().splitlines()) == 1
    assert str(src) in line and message in line
    assert labels_bytes(dataset) == before and not list(dataset.glob(".*partial*"))


def test_yolo_line_with_four_numbers(dataset, tmp_path, cli):
    from artuga.annotate.exchange.formats import export_dataset

    export_dataset(dataset, "yolo", tmp_path / "yolo")
    bad = tmp_path / "yolo" / "labels" / "0002.txt"
    bad.write_text("0 0.5 0.5 0.2\n")
    before = labels_bytes(dataset)
    code, out, err = cli("annotate", "import", "--format", "yolo", "--src", tmp_path / "yolo", "--data", dataset)
    line = " ".join(err.split())
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert f"{bad}: line 1: expected 5 numbers (class cx cy w h), got 4" in line
    assert labels_bytes(dataset) == before


def test_yolo_label_for_an_unknown_image(dataset, tmp_path, cli):
    from artuga.annotate.exchange.formats import export_dataset

    export_dataset(dataset, "yolo", tmp_path / "yolo")
    (tmp_path / "yolo" / "labels" / "stranger.txt").write_text("0 0.5 0.5 0.1 0.1\n")
    code, _, err = cli("annotate", "import", "--format", "yolo", "--src", tmp_path / "yolo", "--data", dataset)
    assert code == 1 and "stranger.txt" in err and "names no image of the dataset" in " ".join(err.split())


def test_export_refuses_to_overwrite_and_bad_format_is_usage(dataset, tmp_path, cli):
    out = tmp_path / "c.json"
    out.write_text("{}")
    code, _, err = cli("annotate", "export", "--data", dataset, "--format", "coco", "--out", out)
    assert code == 1 and "--overwrite" in err and out.read_text() == "{}"
    code, _, err = cli("annotate", "export", "--data", dataset, "--format", "coco", "--out", out, "--overwrite")
    assert code == 0 and json.loads(out.read_text())["images"]
    code, _, err = cli("annotate", "export", "--data", dataset, "--format", "kitti", "--out", tmp_path / "k")
    assert code == 2 and "--format must be one of coco, yolo, voc, labelstudio" in err


def test_unlabelled_images_are_left_out_and_filled_in_by_import(dataset, tmp_path):
    from artuga.annotate.exchange.formats import export_dataset, import_dataset

    rows = mixed_rows()
    rows[1] = (None, None, None, None, None, "train")  # image 1 unlabelled
    part = make_dataset(tmp_path / "part", rows, yaml_extra={"labelled": False})
    s = export_dataset(part, "coco", tmp_path / "c.json")
    assert s["images"] == 7 and s["unlabelled_skipped"] == 1
    assert all(im["file_name"] != "images/0001.png" for im in json.loads((tmp_path / "c.json").read_text())["images"])
    s = import_dataset(part, "coco", export_dataset(dataset, "coco", tmp_path / "full.json")["out"])
    assert s["unlabelled_left"] == 0 and _labels(part)["images/0001.png"][0] == 0
    assert yaml.safe_load((part / "dataset.yaml").read_text())["labelled"] is True
