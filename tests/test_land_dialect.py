"""`artuga land` in the command-line dialect (docs/cli.md): `land replay` and the `land --replay` form
are one replay, `--grid-resolution` keeps its old spelling `--resolution` for a release, and
`land sim --out` refuses an existing folder without `--overwrite`."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from artuga.dialect import deprecation_line
from artuga.model.lander.grid import state_to_pixel

OLD, NEW = "--resolution", "--grid-resolution"


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory):
    """An untrained policy on the 1 m grid (its actions are arbitrary but fixed by the seed)."""
    import torch
    from artuga.model.lander.dqn import QNetwork
    from artuga.model.lander.policy import Policy, save_policy
    from artuga.model.lander_options import EnvOptions

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("policy") / "lander.pt"
    save_policy(path, Policy(QNetwork(), EnvOptions(resolution=1.0)))
    return path


@pytest.fixture(scope="module")
def camera(tmp_path_factory):
    """(calibration.yaml of the default rig, detections.csv: six frames, two of them below --conf)."""
    from artuga.datasets.synth.rig import default_rig

    folder = tmp_path_factory.mktemp("camera")
    rig = default_rig()
    rig.calibration().save(folder / "calibration.yaml")
    states = np.array([[2.0, -1.0, 6.0], [1.0, -1.0, 6.0], [0.0, -1.0, 6.0], [0.0, -1.0, 5.0],
                       [0.0, 0.0, 4.0], [0.0, 0.0, 3.0]])
    uv = state_to_pixel(states, rig.visual.K)
    pd.DataFrame({"frame": [f"{i:06d}" for i in range(len(uv))], "timestamp": np.arange(len(uv)) * 0.5,
                  "altitude_m": states[:, 2], "score": [0.97, 0.9, 0.2, 0.1, 0.95, 0.99],
                  "xmin": uv[:, 0] - 20, "ymin": uv[:, 1] - 20, "xmax": uv[:, 0] + 20,
                  "ymax": uv[:, 1] + 20}).to_csv(folder / "detections.csv", index=False)
    return folder / "calibration.yaml", folder / "detections.csv"


def replay_forms(policy, calibration, detections, *extra):
    """The same replay as `land replay` and as the user's `land --replay` form (out: actions.csv here)."""
    rest = ["--policy", policy, "--calibration", calibration, "--out", "actions.csv", *extra]
    return {"land replay": ["land", "replay", "--detections", detections, *rest],
            "land --replay": ["land", "--replay", detections, *rest]}


def test_both_replay_forms_write_the_same_files_and_say_the_same(cli, policy_file, camera, tmp_path,
                                                                 monkeypatch):
    calibration, detections = camera
    results = {}
    for form, args in replay_forms(policy_file, calibration, detections, "--json").items():
        folder = tmp_path / form.replace(" ", "_")
        folder.mkdir()
        monkeypatch.chdir(folder)
        code, out, err = cli(*args)
        assert code == 0, err
        files = {p.name: p.read_bytes() for p in sorted(folder.iterdir())}
        results[form] = (out, err, files)
    assert results["land replay"] == results["land --replay"]
    out, err, files = results["land --replay"]
    assert set(files) == {"actions.csv", "actions_path.png"}
    assert json.loads(out)["modes"] == {"policy": 6}  # the state filter bridges the two low scores
    assert err.startswith("wrote actions.csv (6 frames") and len(err.splitlines()) == 1  # nothing extra


@pytest.mark.parametrize("form", ["land replay", "land --replay"])
def test_the_old_grid_spelling_warns_once_in_both_forms(cli, policy_file, camera, tmp_path, monkeypatch, form):
    calibration, detections = camera
    monkeypatch.chdir(tmp_path)
    args = replay_forms(policy_file, calibration, detections, OLD, "0.5", f"{OLD}=0.5")[form]
    code, out, err = cli(*args)
    assert (code, out) == (1, "")
    assert err.splitlines() == [deprecation_line(OLD, NEW),
                                f"artuga: error: {policy_file}: policy was trained for a 1 m grid, not 0.5 m "
                                f"(train one with `artuga land train {NEW} 0.5`)"]
    code, _, err = cli(*replay_forms(policy_file, calibration, detections, OLD, "1")[form])
    assert code == 0 and err.splitlines()[0] == deprecation_line(OLD, NEW) and len(err.splitlines()) == 2
    assert (tmp_path / "actions.csv").exists()


def test_land_replay_needs_a_camera(cli, tmp_path):
    code, out, err = cli("land", "replay", "--detections", "d.csv", "--policy", "p.pt", "--out",
                         tmp_path / "a.csv", "--image-size", "720x540")
    assert (code, out, err.splitlines()) == (
        2, "", ["artuga land replay: error: the camera is missing: --calibration (or --image-size and --fov)"])
    assert list(tmp_path.iterdir()) == []


def test_land_train_takes_the_old_grid_spelling(cli, tmp_path):
    code, _, err = cli("land", "train", "--out", tmp_path / "p.pt", OLD, "0.3")
    assert code == 2 and err.splitlines() == [
        deprecation_line(OLD, NEW), "artuga: error: --grid-resolution must be one of 1, 0.5, 0.25 (got 0.3)"]
    assert list(tmp_path.iterdir()) == []


def test_sim_refuses_a_folder_that_is_not_empty_unless_overwrite(cli, policy_file, tmp_path):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    args = ["land", "sim", "--policy", policy_file, "--trials", "1", "--out", out]
    code, stdout, err = cli(*args)
    assert (code, stdout) == (1, "")
    assert err.splitlines() == [f"artuga: error: {out}: folder is not empty (use --overwrite to replace it)"]
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    code, stdout, err = cli(*args, "--overwrite", "--json")
    assert code == 0, err
    assert {p.name for p in out.iterdir()} >= {"sim.json", "trials.csv"} and not (out / "notes.txt").exists()
    assert json.loads(stdout) == json.loads((out / "sim.json").read_text())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]  # no partial folder left beside it
