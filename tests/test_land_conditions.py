"""`land sim --condition`: eval's test conditions applied to the frames rendered in the closed loop."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from artuga.datasets.fused import CHANNELS
from artuga.model.evaluation.conditions import EvalImages, condition_image, condition_images
from artuga.model.lander.conditions import all_rows, condition_group, find_condition

POSITION = np.array([0.4, -0.3, 4.0])


@pytest.fixture(scope="module")
def fused_frame(tmp_path_factory):
    """A real frame of the loop: rendered at a pose by synth's simulator, fused by fuse's registration."""
    from artuga.datasets.synth.rig import default_rig
    from artuga.model.lander.perception import fuse_files, render_frame_at

    rig = default_rig()
    root = tmp_path_factory.mktemp("frame")
    render_frame_at(root, POSITION, 11, np.random.default_rng(0), rig)
    fused, _ = fuse_files(rig.calibration(), root, float(POSITION[2]), 96)
    return fused


def as_dataset(image: np.ndarray) -> EvalImages:
    labels = pd.DataFrame({"image": ["000000.png"], "split": ["test"], "objectness": [1]})
    return EvalImages(root=None, split="test", labels=labels, images=image[None],  # type: ignore[arg-type]
                      channels=list(CHANNELS), size=(image.shape[1], image.shape[0]))


@pytest.mark.parametrize("row", [r for r in all_rows() if r.image is not None], ids=lambda r: r.label)
def test_a_condition_changes_a_frame_as_eval_changes_a_dataset_image(row, fused_frame):
    seed, key = 3, (3, 1, 5)
    index = row.rng_index
    in_eval = condition_images(as_dataset(fused_frame), row.image, seed, index, rows=[0])[0]
    # the one function eval calls per image, with eval's generator: eval's bytes
    assert np.array_equal(condition_image(fused_frame, row.image, np.random.default_rng([seed, index, 0]),
                                          list(CHANNELS)), in_eval)
    # the loop calls it with its own key: (seed, flight, decision, index)
    in_loop = row.apply(fused_frame, list(CHANNELS), key)
    assert np.array_equal(in_loop, condition_image(fused_frame, row.image, np.random.default_rng([*key, index]),
                                                   list(CHANNELS)))
    assert np.array_equal(in_loop, row.apply(fused_frame, list(CHANNELS), key))  # same key, same bytes
    changed = row.image.weather is not None or bool(row.image.disabled)
    assert changed == (not np.array_equal(in_loop, fused_frame)), row.label
    for m in row.image.disabled:
        assert not in_loop[..., list(CHANNELS).index(m)].any()


def test_the_rows_are_evals_and_night():
    from artuga.model.evaluation.conditions import ablation_conditions, weather_conditions

    assert [r.label for r in condition_group("ablation")] == [c.label for c in ablation_conditions()]
    assert [r.label for r in condition_group("weather")] == [c.label for c in weather_conditions()]
    assert len(condition_group("ablation,weather")) == 17 and condition_group("all")[-1].label == "Night"
    assert find_condition("fog [90%,100%]").image.weather == "fog90-100"
    assert find_condition("thermal+visual").image.disabled == ("lidar",)
    with pytest.raises(ValueError, match="choose from LiDAR, Thermal"):
        find_condition("Fogg")


def test_a_group_may_name_rows():
    """Row names beside groups, commas inside a name's brackets kept, table order, each row once."""
    labels = [r.label for r in condition_group("night, Fog [10%,50%],thermal,ablation")]
    assert labels == [*(r.label for r in condition_group("ablation")), "Fog [10%,50%]", "Night"]
    assert [r.label for r in condition_group("Fog [90%,100%]")] == ["Fog [90%,100%]"]
    for bad in ("", " , ", "Fog [10%", "rain"):
        with pytest.raises(ValueError, match="condition group or name"):
            condition_group(bad)


def test_night_renders_the_simulators_night(tmp_path):
    import cv2
    from artuga.datasets.synth.rig import default_rig
    from artuga.datasets.synth.scene import sample_lighting
    from artuga.model.lander.perception import render_frame_at

    assert sample_lighting(np.random.default_rng(1), "night").mode == "night"
    a, b = (sample_lighting(np.random.default_rng(s), None) for s in (1, 1))
    assert a.mode == b.mode and a.t_air == b.t_air  # no mode: the usual draw
    rig = default_rig()
    for sub, lighting in (("day", None), ("night", "night")):
        render_frame_at(tmp_path / sub, POSITION, 1, np.random.default_rng(0), rig, lighting)
    day = cv2.imread(str(tmp_path / "day" / "visual" / "000000.png"))
    night = cv2.imread(str(tmp_path / "night" / "visual" / "000000.png"))
    assert night.mean() < day.mean()  # world 1 draws day lighting


@pytest.mark.parametrize("args, line", [
    (["--condition", "Fogg"], "--condition: unknown condition 'Fogg' (choose from LiDAR, Thermal"),
    (["--conditions", "rain"],
     "--conditions: unknown condition group or name 'rain' (choose from ablation, weather, all"),
    (["--condition", "Night", "--conditions", "all"], "--condition and --conditions are separate runs"),
])
def test_a_bad_condition_is_a_usage_error(args, line, cli, tmp_path):
    code, _, err = cli("land", "sim", "--policy", str(tmp_path / "p.pt"), "--detector", str(tmp_path / "d.pt"),
                       *args)
    assert code == 2 and line in err and "Traceback" not in err


def test_a_condition_needs_the_detector(cli, tmp_path):
    code, _, err = cli("land", "sim", "--policy", str(tmp_path / "p.pt"), "--condition", "Night")
    assert code == 2 and "--condition needs --detector" in err


@pytest.mark.slow
def test_sim_flies_a_condition_and_writes_its_rows(cli, lander_policy_file, tmp_path):
    """One flight under a sensor failure, no confident detection: hold, hold, give up; --json and --out rows."""
    import json

    import torch
    from artuga.model.checkpoint import save_checkpoint
    from artuga.model.lander.closed_loop import ROW_KEYS
    from artuga.model.vital import ViTAL, preset_config

    torch.manual_seed(0)
    config = preset_config("tiny")
    ckpt = tmp_path / "best.pt"
    save_checkpoint(ckpt, {"config": config.to_dict(), "model": ViTAL(config).state_dict(),
                           "channels": list(CHANNELS)})
    code, out, err = cli("land", "sim", "--policy", str(lander_policy_file), "--detector", str(ckpt), "--trials", "1",
                         "--conf", "1", "--start-z", "7.9-8", "--condition", "thermal", "--out", str(tmp_path / "o"),
                         "--json")
    assert code == 0, err
    rows = json.loads(out)["rows"]
    assert [tuple(r) for r in rows] == [ROW_KEYS] and rows[0]["condition"] == "Thermal"
    assert rows[0]["lost"] == 1 and rows[0]["success_rate"] == 0.0 and rows[0]["frame_tpr"] == 0.0
    assert json.loads((tmp_path / "o" / "conditions.json").read_text()) == {"trials": 1, "rows": rows}
    assert (tmp_path / "o" / "conditions.md").read_text().splitlines() == [
        "| Condition | Success | Mean deviation (m) | p95 deviation (m) | Lost | Bridged | Frame TPR |",
        "|:---|---:|---:|---:|---:|---:|---:|",
        f"| Thermal | 0.000 | - | - | 1 | {rows[0]['bridged_share']:.3f} | 0.000 |"]
