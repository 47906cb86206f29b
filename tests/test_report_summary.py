"""report.html's summary (our headline numbers beside the paper's, met or not), its folded
configuration and raw tables, the training-curve figure, and the preview tiles' labels.

The pipeline folder is built by hand with the few files the report reads, written as the stages
write them (JSON, CSV), with values chosen so that both marks occur.
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from artuga.core.errors import DataError
from artuga.datasets.synth.preview import LABEL_FONT, LABEL_SCALE, label_box, label_tile
from artuga.model.lander.closed_loop import conditions_markdown
from artuga.report import write_report
from artuga.report_summary import summary_rows, worst_condition

RESULTS_HEADER = ("epoch,lr,train_loss,train_obj_loss,train_box_loss,val_loss,val_obj_loss,val_box_loss,"
                  "acc_obj,acc_box,acc,tpr,tnr,ap50,ap50_95,seconds")


def write_json(path: Path, value: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value), encoding="utf-8")


def metrics(condition: str, tpr: float | None, ap50: float | None, n: int = 10) -> dict:
    return {"condition": condition, "n_images": n, "n_positive": n - 2, "tpr": tpr, "recall": tpr, "f1": tpr,
            "ap50": ap50, "ap50_95": None if ap50 is None else ap50 / 2}


def make_run(out: Path) -> Path:
    """A pipeline folder: status, eval, ablation and weather tables, two lander simulations, results.csv."""
    write_json(out / "pipeline.json", {"config": {"frames": 12, "epochs": 3}, "stages": [
        {"stage": "eval", "command": "eval", "status": "done", "seconds": 1.5, "argv": ["eval", "--out", "x"]}]})
    write_json(out / "eval" / "metrics.json", metrics("All", 0.9, 0.95))
    (out / "eval" / "metrics.md").write_text("## Evaluation\n\n| Condition | AP50 |\n|:---|---:|\n| All | 0.95 |\n")
    write_json(out / "eval_ablation" / "ablation.json", {"rows": [
        metrics("LiDAR", 1.0, 0.75), metrics("Visual", 0.5, 0.70), metrics("All", 0.9, 0.95)], "paper": []})
    write_json(out / "eval_weather" / "weather.json", {"rows": [
        metrics("Bright 90%", 1.0, 0.80), metrics("Dark 90%", 1.0, 0.60), metrics("Fog [90%,100%]", 1.0, None),
        metrics("No restrictions", 0.9, 0.95)], "paper": []})
    (out / "eval_weather" / "weather.md").write_text("| Condition | AP50 |\n|:---|---:|\n| Dark 90% | 0.60 |\n")
    write_json(out / "land_sim" / "sim.json", {"trials": 5, "success_rate": 0.8, "mean_deviation_m": 0.1})
    write_json(out / "land_sim_wind" / "sim.json", {"trials": 5, "success_rate": 0.6, "mean_deviation_m": 0.2})
    write_json(out / "land_perception" / "sim.json", {"trials": 1, "success_rate": 0.0, "mean_deviation_m": None})
    loop = [{"condition": c, "success_rate": r, "mean_deviation_m": d, "p95_deviation_m": d, "lost": 0,
             "bridged_share": 0.0, "frame_tpr": 0.9} for c, r, d in (("LiDAR", 1.0, 0.1), ("Thermal", 0.5, 0.3),
                                                                    ("Night", 0.5, 0.2))]
    write_json(out / "land_conditions" / "conditions.json", {"trials": 2, "rows": loop})
    (out / "land_conditions" / "conditions.md").write_text(conditions_markdown(loop))
    (out / "run").mkdir()
    (out / "run" / "results.csv").write_text(RESULTS_HEADER + "\n" + "\n".join(
        f"{e},0.0003,{1 / e:.3f},0.1,0.8,{1.2 / e:.3f},0.1,1.1,0.5,0.2,0.4,{e / 3:.3f},,{e / 4:.3f},{e / 8:.3f},2"
        for e in (1, 2, 3)) + "\n")
    return out


@pytest.fixture
def run(tmp_path) -> Path:
    return make_run(tmp_path / "run")


@pytest.fixture(scope="module")
def page(tmp_path_factory) -> str:
    """report.html of ``make_run``'s folder (rendered once: the curve figure takes a moment)."""
    return write_report(make_run(tmp_path_factory.mktemp("page") / "run")).read_text()


def by_quantity(out: Path) -> dict[str, tuple[str, str, bool | None, str]]:
    return {r.quantity: (r.ours, r.paper, r.met, r.source) for r in summary_rows(out)}


def test_summary_puts_ours_beside_the_paper_and_marks_met(run):
    rows = by_quantity(run)
    assert rows["Detector TPR, every sensor on (All)"] == ("0.90", "1.00", False, "eval/metrics.json (10 images)")
    assert rows["Detector AP50, every sensor on (All)"] == ("0.95", "0.90", True, "eval/metrics.json (10 images)")
    # the lowest AP50 over both tables (a row without an AP50 is no candidate), with the paper's value of that row
    worst = "worst condition (Table III: Dark 90%)"
    assert rows[f"Detector TPR, {worst}"] == ("1.00", "1.00", True, "eval_weather/weather.json (10 images)")
    assert rows[f"Detector AP50, {worst}"] == ("0.60", "0.83", False, "eval_weather/weather.json (10 images)")
    assert rows["Lander success, no wind"] == ("80% of 5 flights", "not reported", None, "land_sim/sim.json")
    assert rows["Lander success, 4 m/s wind with gusts"][:3] == ("60% of 5 flights", "not reported", None)
    assert rows["Lander success, detector in the loop"][:3] == ("0% of 1 flight", "not reported", None)
    assert rows["Lander success, detector in the loop, worst condition (Thermal of 3)"] == (
        "50% of 2 flights", "not reported", None, "land_conditions/conditions.json")
    assert rows["Lander mean landing deviation, 4 m/s wind (lower is better)"][:3] == (
        "0.20 m", "0.25 m (3 real flights)", True)


def test_worst_condition_comes_from_the_ablation_table_when_it_is_lower(run):
    rows = json.loads((run / "eval_ablation" / "ablation.json").read_text())
    rows["rows"][1]["ap50"] = 0.10
    write_json(run / "eval_ablation" / "ablation.json", rows)
    row, table, source = worst_condition(run)
    assert (row["condition"], table, source) == ("Visual", "Table II", "eval_ablation/ablation.json")
    assert by_quantity(run)["Detector AP50, worst condition (Table II: Visual)"][:3] == ("0.10", "0.68", False)


def test_summary_of_a_run_without_the_condition_tables_or_the_lander(run):
    for p in ("eval_ablation/ablation.json", "eval_weather/weather.json", "land_sim/sim.json",
              "land_sim_wind/sim.json", "land_perception/sim.json", "land_conditions/conditions.json"):
        (run / p).unlink()
    rows = by_quantity(run)
    assert rows["Detector AP50, worst condition"] == ("not run", "not reported", None, "no ablation or weather table")
    assert rows["Lander mean landing deviation, 4 m/s wind (lower is better)"][0] == "not run"
    assert rows["Lander success, no wind"][:3] == ("not run", "not reported", None)
    assert rows["Lander success, detector in the loop"][:3] == ("not run", "not reported", None)
    assert rows["Lander success, detector in the loop, worst condition"][:2] == ("not run", "not reported")


def test_page_opens_with_the_summary_and_folds_configuration_and_raw_tables(page):
    assert page.index("<h2>Summary</h2>") < page.index("<table class='summary'>") < page.index("<h2>Stages</h2>")
    assert page.count("<td class='met'>met</td>") == 3 and page.count("<td class='notmet'>not met</td>") == 2
    folded = re.findall(r"<details>(.*?)</details>", page, flags=re.S)  # closed: no 'open' attribute
    assert "<details open" not in page and len(folded) == 2
    assert "Configuration" in folded[0] and "&quot;frames&quot;: 12" in folded[0]
    assert "results.csv" in folded[1] and "train_loss" in folded[1]
    assert "train_loss" not in page.replace(folded[1], "")  # the per-epoch table only folded away
    for needed in ("artuga pipeline report", "data:image", "metrics.md", "Weather (Table III)"):
        assert needed in page


def test_page_shows_the_closed_loop_conditions_table(page):
    section = page[page.index("Lander in the loop under sensor failure and weather"):]
    assert "conditions.md" in section[:400]
    assert re.search(r"<td>Thermal</td>\s*<td>0.500</td>\s*<td>0.300</td>", section)


def test_training_curves_are_an_embedded_png(page):
    found = re.search(r'<img alt="loss and AP per epoch \(results.csv\)" src="data:image/png;base64,([^"]+)"', page)
    assert found
    img = cv2.imdecode(np.frombuffer(base64.b64decode(found.group(1)), np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape[1] > img.shape[0] > 100
    assert len(np.unique(img.reshape(-1, 3).astype(np.int64) @ [1, 256, 65536])) > 20  # drawn, not blank


@pytest.mark.parametrize(("name", "text", "fragment"), [
    ("eval/metrics.json", "{not json", "eval/metrics.json"),
    ("eval_weather/weather.json", '{"rows": 3}', "weather.json"),
    ("land_sim/sim.json", "[1, 2]", "land_sim/sim.json"),
    ("run/results.csv", "epoch,lr\n1,0.1\n", "results.csv"),
])
def test_a_broken_input_is_a_data_error_naming_the_file(run, name, text, fragment):
    (run / name).write_text(text)
    with pytest.raises(DataError) as err:
        write_report(run)
    assert fragment in str(err.value)
    assert not (run / "report.html").exists()


def ink(tile: np.ndarray, background: int) -> np.ndarray:
    """(H, W) bool: pixels that differ from a uniform ``background``."""
    return (tile != background).any(axis=2)


@pytest.mark.parametrize("text", ["000000 visual", "000123 lidar -> visual"])
def test_a_preview_tile_label_is_drawn_once_on_its_box(text):
    tile = np.full((240, 320, 3), 128, np.uint8)
    x0, y0, x1, y1 = label_tile(tile, text)
    assert (x0, y0, x1, y1) == label_box(text)[0]
    changed = ink(tile, 128)
    assert not changed[y1:].any() and not changed[:, x1:].any()  # nothing outside the label's box
    box = tile[y0:y1, x0:x1]
    assert (box[..., 0] == box[..., 1]).all() and (box[..., 1] == box[..., 2]).all()  # white on black only
    text_px = box[..., 0] > 0
    ys, xs = np.nonzero(text_px)
    # one copy at the box's padding: as wide as the text at stroke 1 (a second, thicker copy is wider)
    (w, h), base = cv2.getTextSize(text, LABEL_FONT, LABEL_SCALE, 1)
    org = label_box(text)[1]
    assert xs.min() >= org[0] and xs.max() < org[0] + w
    assert ys.min() >= org[1] - h and ys.max() <= org[1] + base
    assert box[text_px].max() == 255 and (~text_px).sum() > text_px.sum()  # bright text, dark box around it


def test_label_is_the_same_whatever_the_tile_holds():
    text = "000000 thermal"
    dark, bright = np.zeros((240, 320, 3), np.uint8), np.full((240, 320, 3), 255, np.uint8)
    x0, y0, x1, y1 = label_tile(dark, text)
    label_tile(bright, text)
    assert np.array_equal(dark[y0:y1, x0:x1], bright[y0:y1, x0:x1])
