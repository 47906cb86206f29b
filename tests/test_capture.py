"""The capture folder's one reader/writer: the frame listing, ground_truth.csv and the CSV tables."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from artuga.core.errors import DataError
from artuga.datasets.capture import (
    FRAMES_COLUMNS,
    CaptureLayout,
    list_frames,
    read_frames,
    read_ground_truth,
    table_text,
    write_table,
)


def test_listing_follows_frames_csv_else_visual_pngs(tmp_path: Path) -> None:
    layout = CaptureLayout(tmp_path)
    layout.make_folders()
    for name in ("b", "a", "c"):
        layout.visual(name).write_bytes(b"")
    assert list_frames(tmp_path) == (["a", "b", "c"], {})
    write_table(layout.frames, FRAMES_COLUMNS[:3], [["c", "0.0", 2.5], ["a", "0.1", ""]])
    assert list_frames(tmp_path) == (["c", "a"], {"c": 2.5})  # frames.csv order; empty altitude unknown
    assert layout.frames.read_text() == "frame,timestamp,altitude_m\nc,0.0,2.5\na,0.1,\n"
    assert table_text(["frame"], [["000001"]]) == "frame\n000001\n"
    table = read_frames(layout.frames)  # the one frames.csv reader behind the listing, eval --altitude, predict
    assert table.frame == ["c", "a"] and table.timestamp.tolist() == [0.0, 0.1]
    assert table.altitude_m[0] == 2.5 and np.isnan(table.altitude_m[1])


@pytest.mark.parametrize("body, message", [
    ("timestamp\n0\n", "missing column frame"),
    ("frame,timestamp\na,0\na,1\n", "row 3: frame 'a' is listed twice"),
    ("frame,timestamp\n../x,0\n", "row 2: frame '../x' is not a file stem"),
    ("frame,timestamp\n,0\n", "row 2: frame is empty"),
    ("frame,timestamp,altitude_m\na,0,high\n", "row 2: altitude_m is not a number"),
    ("frame,timestamp\na,noon\n", "row 2: timestamp is not a number"),
])
def test_bad_frames_csv_names_the_file_and_row(tmp_path: Path, body: str, message: str) -> None:
    (tmp_path / "frames.csv").write_text(body)
    with pytest.raises(DataError, match=message) as exc:
        list_frames(tmp_path)
    assert "frames.csv" in str(exc.value)


def test_not_a_capture(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="not a capture folder"):
        list_frames(tmp_path)


def test_ground_truth(tmp_path: Path) -> None:
    assert read_ground_truth(tmp_path) is None  # an unlabelled capture
    path = CaptureLayout(tmp_path).ground_truth
    path.write_text("frame,xmin,ymin,xmax,ymax,objectness\n000000,1,2,30.5,40,1\n000001,,,,,0\n")
    gt = read_ground_truth(tmp_path)
    assert gt is not None and list(gt) == ["000000", "000001"]
    assert np.array_equal(gt["000000"][0], [1, 2, 30.5, 40]) and gt["000000"][1] == 1 and gt["000001"][1] == 0
    # a row with empty objectness is an unlabelled frame (annotate auto: left for review): not in the dict
    path.write_text("frame,xmin,ymin,xmax,ymax,objectness\n000000,,,,,\n000001,,,,,0\n")
    assert list(read_ground_truth(tmp_path)) == ["000001"]
    for rows, message in (("000000,5,2,1,4,1", "row 2: a positive needs"),
                          ("000000,1,2,3,4,", "row 2: objectness is empty (an unlabelled frame) but the box is not"),
                          ("000000,,,,,0.5", "row 2: objectness must be 0 or 1"),
                          ("000000,,,,,0\n000000,,,,,1", "row 3: frame '000000' is listed twice")):
        path.write_text("frame,xmin,ymin,xmax,ymax,objectness\n" + rows + "\n")
        with pytest.raises(DataError, match=re.escape(message)):
            read_ground_truth(tmp_path)
    path.write_text("frame,xmin,ymin,xmax,objectness\n")
    with pytest.raises(DataError, match="missing columns"):
        read_ground_truth(tmp_path)


def test_fuse_reports_a_bad_frames_csv_in_one_line(cli, tmp_path: Path) -> None:
    from artuga.datasets.synth.generate import SynthConfig, generate_capture

    cap = tmp_path / "cap"
    generate_capture(cap, SynthConfig(frames=2, seed=1, visual_size=(160, 120)))
    (cap / "frames.csv").write_text("frame,timestamp,altitude_m\n000000,0,1\n000000,0.1,1\n")
    code, _, err = cli("fuse", "--capture", cap, "--out", tmp_path / "ds")
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert "frames.csv" in err and "row 3" in err and not (tmp_path / "ds").exists()
