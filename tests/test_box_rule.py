"""The one box rule (finite, xmin < xmax and ymin < ymax, inside the image up to round-off) and the
commands that apply it: `annotate apply`, `annotate import` (COCO, YOLO, VOC alike) and `land --replay`
refuse a box that breaks it with one line naming the file and the entry, and write nothing."""

from __future__ import annotations

import json

import numpy as np
import pytest
from annotate_fixtures import labels_bytes, make_dataset
from artuga.core.errors import DataError
from artuga.datasets.box_rule import (
    INVERTED,
    NOT_FINITE,
    OK,
    OUTSIDE,
    TOLERANCE_PX,
    box_faults,
    box_problem,
    checked_box,
)

# ---------------------------------------------------------------------------------------------- the rule


def test_faults_of_each_kind():
    nan, inf = float("nan"), float("inf")
    boxes = [
        (0, 0, 720, 540),              # the whole image
        (10.5, 20.25, 300, 280),       # inside
        (nan, 10, 20, 30),             # not finite
        (10, 20, inf, 30),
        (10, 20, 10, 30),              # zero width
        (10.5, 20.25, 300, -5),        # inverted (and past the edge: inverted is named first)
        (-50, 10, 2000, 300),          # past the left and right edges
        (5000, 5000, 5100, 5100),      # wholly outside
        (0, 0, 720 + TOLERANCE_PX / 2, 540),  # round-off past the edge
        (0, 0, 720 + 2 * TOLERANCE_PX, 540),  # more than round-off
        (720 + TOLERANCE_PX / 4, 10, 720 + TOLERANCE_PX / 2, 20),  # nothing left once on the edge
    ]
    assert box_faults(np.array(boxes, float), 720, 540).tolist() == [
        OK, OK, NOT_FINITE, NOT_FINITE, INVERTED, INVERTED, OUTSIDE, OUTSIDE, OK, OUTSIDE, INVERTED]
    assert box_faults(np.zeros((0, 4)), 720, 540).shape == (0,)


def test_problem_names_the_box_and_what_is_wrong():
    assert box_problem((0, 0, 720, 540), 720, 540) is None
    assert box_problem((-50, 10, 2000, 300), 720, 540) == (
        "box (-50, 10, 2000, 300) lies outside the 720x540 image (xmin -50 < 0, xmax 2000 > 720)")
    assert box_problem((5000, 5000, 5100, 5100), 720, 540).endswith(
        "(xmin 5000 > 720, ymin 5000 > 540, xmax 5100 > 720, ymax 5100 > 540)")
    assert box_problem((float("nan"), 1, 2, 3), 720, 540) == "box (nan, 1, 2, 3) is not four finite numbers"
    assert box_problem((10, 20.25, 300, -5), 720, 540) == "box (10, 20.25, 300, -5) needs xmin < xmax and ymin < ymax"
    assert "has no area inside the 720x540 image" in box_problem((720.0002, 1, 720.0005, 3), 720, 540)


def test_checked_box_moves_round_off_onto_the_edge_and_refuses_the_rest(tmp_path):
    box = checked_box(np.array([-TOLERANCE_PX / 2, 0, 160 + TOLERANCE_PX / 2, 80]), 160, 160, tmp_path / "f", "row 2")
    assert box.tolist() == [0.0, 0.0, 160.0, 80.0]
    with pytest.raises(DataError) as err:
        checked_box(np.array([150, 150, 650, 650]), 160, 160, tmp_path / "f", "row 2")
    assert str(err.value) == (f"{tmp_path / 'f'}: row 2: box (150, 150, 650, 650) lies outside the 160x160 image "
                              "(xmax 650 > 160, ymax 650 > 160)")


# ---------------------------------------------------------------------------------------------- annotate apply


def _capture(root):
    """A capture with a calibration (720x540 visual camera) and a two-frame annotations.csv."""
    from artuga.annotate.records import ANNOTATIONS, annotations_text
    from artuga.datasets.synth.rig import default_rig

    root.mkdir()
    default_rig().calibration().save(root / "calibration.yaml")
    common = {"confidence": 0.5, "sensors": "visual", "spread_px": 1.0, "visible": 1.0, "visual": "",
              "thermal": "", "lidar": "", "reason": "low confidence", "decision": ""}
    rows = [{"frame": "000000", "status": "needs-review", "objectness": 1, "xmin": 100.0, "ymin": 100.0,
             "xmax": 200.0, "ymax": 180.0, **common},
            {"frame": "000001", "status": "needs-review", "objectness": 0, **common}]
    (root / ANNOTATIONS).write_text(annotations_text(rows))
    return root


def test_apply_refuses_a_correct_box_outside_the_image(tmp_path, cli):
    cap = _capture(tmp_path / "cap")
    before = (cap / "annotations.csv").read_bytes()
    edits = tmp_path / "edits.csv"
    edits.write_text("frame,decision,xmin,ymin,xmax,ymax\n000001,accept,,,,\n000000,correct,-50,10,2000,300\n")
    code, out, err = cli("annotate", "apply", "--capture", cap, "--edits", edits)
    assert code == 1 and out == "" and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert (f"{edits}: row 3: correct: box (-50, 10, 2000, 300) lies outside the 720x540 image "
            "(xmin -50 < 0, xmax 2000 > 720)") in " ".join(err.split())
    assert (cap / "annotations.csv").read_bytes() == before and not (cap / "ground_truth.csv").exists()
    assert not list(cap.glob(".*partial*"))
    # the same box inside the image is applied
    edits.write_text("frame,decision,xmin,ymin,xmax,ymax\n000000,correct,0,10,720,300\n")
    code, _, err = cli("annotate", "apply", "--capture", cap, "--edits", edits)
    assert code == 0, err
    assert "000000,0,10,720,300,1" in (cap / "ground_truth.csv").read_text()


# ---------------------------------------------------------------------------------------------- annotate import

# the continuous box (104, 104, 184, 184) on a 160 x 160 image, past its right and bottom edges, in each format
PAST_EDGE = "box (104, 104, 184, 184) lies outside the 160x160 image (xmax 184 > 160, ymax 184 > 160)"


def _coco(folder, bbox):
    path = folder / "c.json"
    path.write_text(json.dumps({
        "images": [{"id": 1, "file_name": "images/0000.png", "width": 160, "height": 160},
                   {"id": 2, "file_name": "images/0001.png", "width": 160, "height": 160}],
        "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": bbox, "area": 1, "iscrowd": 0}],
        "categories": [{"id": 1, "name": "artuga_marker"}]}))
    return path, "annotations[0]: bbox"


def _yolo(folder, line):
    (folder / "yolo" / "labels").mkdir(parents=True)
    (folder / "yolo" / "labels" / "0000.txt").write_text(line + "\n")
    (folder / "yolo" / "labels" / "0001.txt").write_text("")
    return folder / "yolo", "line 1:"


def _voc(folder, corners):
    ann = folder / "voc" / "Annotations"
    ann.mkdir(parents=True)
    x0, y0, x1, y1 = corners
    obj = (f"<object><name>artuga_marker</name><bndbox><xmin>{x0}</xmin><ymin>{y0}</ymin><xmax>{x1}</xmax>"
           f"<ymax>{y1}</ymax></bndbox></object>")
    for name, body in (("0000", obj), ("0001", "")):
        (ann / f"{name}.xml").write_text(f"<annotation><folder>images</folder><filename>{name}.png</filename>"
                                         f"<size><width>160</width><height>160</height><depth>3</depth></size>"
                                         f"{body}</annotation>")
    return folder / "voc", "object 1: <bndbox> 105 105 184 184"


WRITERS = {"coco": (_coco, [104, 104, 80, 80]), "yolo": (_yolo, "0 0.9 0.9 0.5 0.5"),
           "voc": (_voc, (105, 105, 184, 184))}


@pytest.fixture
def dataset(tmp_path):
    return make_dataset(tmp_path / "data", [(None, None, None, None, None, "train")] * 2, size=(160, 160))


@pytest.mark.parametrize("fmt", sorted(WRITERS))
def test_import_refuses_a_box_past_the_edge_in_every_format(dataset, tmp_path, cli, fmt):
    write, value = WRITERS[fmt]
    src, entry = write(tmp_path, value)
    before = labels_bytes(dataset)
    code, out, err = cli("annotate", "import", "--format", fmt, "--src", src, "--data", dataset)
    line = " ".join(err.split())
    assert code == 1 and out == "" and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert entry in line and line.endswith(PAST_EDGE)
    assert labels_bytes(dataset) == before and not list(dataset.glob(".*partial*"))


def test_coco_brief_example_and_a_box_on_the_edge(dataset, tmp_path, cli):
    from artuga.annotate.exchange.items import read_dataset

    src, _ = _coco(tmp_path, [150, 150, 500, 500])
    code, _, err = cli("annotate", "import", "--format", "coco", "--src", src, "--data", dataset)
    assert code == 1 and "box (150, 150, 650, 650) lies outside the 160x160 image" in " ".join(err.split())
    src, _ = _coco(tmp_path, [100, 0, 60.0004, 160])  # COCO's 4 decimals: the right edge off by round-off
    code, _, err = cli("annotate", "import", "--format", "coco", "--src", src, "--data", dataset)
    assert code == 0, err
    items = read_dataset(dataset).items
    assert items[0].box.tolist() == [100.0, 0.0, 160.0, 160.0] and items[1].objectness == 0


# ---------------------------------------------------------------------------------------------- land --replay


@pytest.fixture(scope="module")
def lander_inputs(tmp_path_factory):
    """(an untrained policy file, the default rig's calibration.yaml: a 720x540 visual camera)."""
    from artuga.datasets.synth.rig import default_rig
    from artuga.model.lander.dqn import QNetwork
    from artuga.model.lander.env import EnvOptions
    from artuga.model.lander.policy import Policy, save_policy

    folder = tmp_path_factory.mktemp("replay")
    save_policy(folder / "lander.pt", Policy(QNetwork(), EnvOptions()))
    default_rig().calibration().save(folder / "calibration.yaml")
    return folder / "lander.pt", folder / "calibration.yaml"


GOOD_ROW = "000000,0.0,6.0,0.97,340,250,380,290"


@pytest.mark.parametrize("row, message", [
    ("000001,0.5,6.0,0.97,5000,5000,5100,5100",
     "row 3: box (5000, 5000, 5100, 5100) lies outside the 720x540 image"),
    ("000001,0.5,6.0,nan,340,250,380,290", "row 3: score is not a finite number ('nan')"),
    ("000001,0.5,inf,0.97,340,250,380,290", "row 3: altitude_m is not a finite number ('inf')"),
    ("000001,0.5,6.0,0.97,340,250,340,290", "row 3: box (340, 250, 340, 290) needs xmin < xmax and ymin < ymax"),
], ids=["outside", "nan_score", "inf_altitude", "zero_width"])
def test_replay_refuses_bad_values(lander_inputs, tmp_path, cli, row, message):
    policy, calibration = lander_inputs
    det = tmp_path / "detections.csv"
    det.write_text(f"frame,timestamp,altitude_m,score,xmin,ymin,xmax,ymax\n{GOOD_ROW}\n{row}\n")
    out = tmp_path / "actions.csv"
    code, stdout, err = cli("land", "--replay", det, "--policy", policy, "--calibration", calibration, "--out", out)
    assert code == 1 and stdout == "" and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert f"{det}: {message}" in " ".join(err.split())
    assert not out.exists() and not (tmp_path / "actions_path.png").exists()
    assert not list(tmp_path.glob(".*partial*"))


def test_replay_checks_boxes_against_the_image_size_given(lander_inputs, tmp_path, cli):
    policy, calibration = lander_inputs
    det = tmp_path / "detections.csv"
    det.write_text("frame,timestamp,altitude_m,score,xmin,ymin,xmax,ymax\n"
                   f"{GOOD_ROW}\n000001,0.5,,,,,,\n")  # empty cells: no altitude, no detection
    out = tmp_path / "actions.csv"
    code, _, err = cli("land", "--replay", det, "--policy", policy, "--calibration", calibration, "--out", out)
    assert code == 0, err
    assert [ln.split(",")[4] for ln in out.read_text().splitlines()[1:]] == ["policy", "policy"]  # bridged
    code, _, err = cli("land", "--replay", det, "--policy", policy, "--image-size", "320x240", "--fov", "45",
                       "--out", tmp_path / "small.csv")
    assert code == 1 and "row 2: box (340, 250, 380, 290) lies outside the 320x240 image" in " ".join(err.split())
    assert not (tmp_path / "small.csv").exists()
