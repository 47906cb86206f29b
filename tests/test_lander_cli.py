"""`artuga land train / sim / --replay` end to end, and every bad-input path of the replay."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pandas as pd
import pytest
from artuga.model.lander.grid import state_to_pixel
from artuga.model.lander.replay import ACTION_COLUMNS


@pytest.fixture(scope="module")
def policy_file(lander_policy_file):
    return lander_policy_file


@pytest.fixture(scope="module")
def calibration_file(tmp_path_factory):
    from artuga.datasets.synth.rig import default_rig

    path = tmp_path_factory.mktemp("calib") / "calibration.yaml"
    default_rig().calibration().save(path)
    return path


def detections(path, states, scores=None, **overrides):
    """detections.csv whose boxes put the pad at ``states`` (N, 3) for the default rig's camera."""
    from artuga.datasets.synth.rig import default_rig

    K = default_rig().visual.K
    uv = state_to_pixel(np.asarray(states, float), K)
    n = len(uv)
    df = pd.DataFrame({"frame": [f"{i:06d}" for i in range(n)], "timestamp": np.arange(n) * 0.5,
                       "altitude_m": np.asarray(states, float)[:, 2],
                       "score": np.full(n, 0.97) if scores is None else scores,
                       "xmin": uv[:, 0] - 20, "ymin": uv[:, 1] - 20, "xmax": uv[:, 0] + 20, "ymax": uv[:, 1] + 20})
    for k, v in overrides.items():
        df[k] = v
    df.to_csv(path, index=False)
    return path


def no_partials(folder):
    return not any(".partial" in p.name for p in folder.rglob("*"))


@pytest.mark.slow
def test_train_writes_policy_csv_and_figure(cli, tmp_path):
    code, out, err = cli("land", "train", "--out", str(tmp_path / "p.pt"), "--episodes", "40", "--seed", "2",
                         "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["episodes"] == 40 and summary["resolution"] == 1.0 and summary["seed"] == 2
    episodes = pd.read_csv(tmp_path / "p_episodes.csv")
    assert list(episodes["episode"]) == list(range(40))
    assert {"return", "net_return", "epsilon", "success"} <= set(episodes.columns)
    assert (tmp_path / "p_return.png").stat().st_size > 1000
    with zipfile.ZipFile(tmp_path / "p.pt") as z:
        assert any(n.endswith("data.pkl") for n in z.namelist())


def test_train_refuses_a_resolution_off_the_list(cli, tmp_path):
    code, _, err = cli("land", "train", "--out", str(tmp_path / "p.pt"), "--grid-resolution", "0.3")
    assert code == 2 and "--grid-resolution must be one of 1, 0.5, 0.25" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "p.pt").exists()


def test_sim_json_keys_and_files(cli, policy_file, tmp_path):
    code, out, err = cli("land", "sim", "--policy", str(policy_file), "--trials", "8", "--wind", "4", "--seed", "1",
                         "--out", str(tmp_path / "sim"), "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert {"success_rate", "mean_deviation_m", "p95_deviation_m", "mean_steps"} <= set(summary)
    assert summary["success_rate"] == 1.0 and summary["trials"] == 8
    assert json.loads((tmp_path / "sim" / "sim.json").read_text()) == summary
    assert len(pd.read_csv(tmp_path / "sim" / "trials.csv")) == 8
    assert (tmp_path / "sim" / "trajectories.png").exists()
    code2, out2, _ = cli("land", "sim", "--policy", str(policy_file), "--trials", "8", "--wind", "4", "--seed", "1",
                         "--json")
    assert code2 == 0 and json.loads(out2)["mean_deviation_m"] == summary["mean_deviation_m"]


def test_replay_states_actions_and_safe_behaviour(cli, policy_file, calibration_file, tmp_path):
    from artuga.model.lander.policy import load_policy

    states = np.array([[2.0, -1.0, 6.0], [1.0, -1.0, 6.0], [0.0, -1.0, 6.0], [0.0, -1.0, 6.0], [0.0, -1.0, 6.0],
                       [0.0, -1.0, 6.0]])
    det = detections(tmp_path / "detections.csv", states, scores=[0.97, 0.9, 0.2, 0.1, 0.3, 0.95])
    out = tmp_path / "actions.csv"
    code, stdout, err = cli("land", "--replay", str(det), "--policy", str(policy_file), "--calibration",
                            str(calibration_file), "--out", str(out), "--json")
    assert code == 0, err
    assert json.loads(stdout)["modes"] == {"policy": 6}  # the state filter bridges the three low scores
    actions = pd.read_csv(out, dtype={"frame": str})
    assert list(actions.columns) == ACTION_COLUMNS
    assert list(actions["mode"]) == ["policy"] * 6
    assert list(actions["source"]) == ["observed"] * 2 + ["predicted"] * 3 + ["observed"]
    assert actions["reason"].iloc[2] == "score 0.200 < 0.5"
    # the state comes back from the box through the (distorted) camera model within a few cm
    np.testing.assert_allclose(actions.loc[0, ["dx_m", "dy_m", "dz_m"]].to_numpy(float), states[0], atol=0.05)
    policy = load_policy(policy_file)
    action, q, cell = policy.act(states[0])
    assert actions["action"].iloc[0] == ["forward", "backward", "left", "right", "descend"][action]
    np.testing.assert_allclose(actions.loc[0, [c for c in ACTION_COLUMNS if c.startswith("q_")]].to_numpy(float),
                               q, rtol=1e-5)
    assert (tmp_path / "actions_path.png").exists()
    # --image-size/--fov instead of a calibration; without the filter the low scores get the safe behaviour
    code, stdout, err = cli("land", "--replay", str(det), "--policy", str(policy_file), "--image-size", "720x540",
                            "--fov", "45", "--out", str(tmp_path / "a2.csv"), "--no-filter", "--json")
    assert code == 0, err
    assert json.loads(stdout)["modes"] == {"policy": 3, "hold": 2, "climb": 1}
    plain = pd.read_csv(tmp_path / "a2.csv", dtype={"frame": str})
    assert list(plain["mode"]) == ["policy", "policy", "hold", "hold", "climb", "policy"]
    assert plain["wp_z_m"].iloc[4] == pytest.approx(7.0)  # climb one cell


@pytest.mark.parametrize(
    "case, expected",
    [
        ("missing_columns", "detections.csv: missing columns altitude_m, score"),
        ("negative_altitude", "detections.csv: row 3: altitude_m -1.5 is negative"),
        ("backwards", "detections.csv: row 5: timestamp 0.2 goes backwards (row 4 has 1)"),
        ("bad_number", "detections.csv: row 2: score is not a number ('high')"),
        ("half_box", "detections.csv: row 3: box has empty cells"),
    ],
)
def test_replay_bad_detections(cli, policy_file, calibration_file, tmp_path, case, expected):
    path = tmp_path / "detections.csv"
    states = np.array([[1.0, 0.0, 5.0]] * 4)
    if case == "missing_columns":
        detections(path, states)
        pd.read_csv(path).drop(columns=["altitude_m", "score"]).to_csv(path, index=False)
    elif case == "negative_altitude":
        detections(path, states, altitude_m=[5.0, -1.5, 5.0, 5.0])
    elif case == "backwards":
        detections(path, states, timestamp=[0.0, 0.5, 1.0, 0.2])
    elif case == "bad_number":
        detections(path, states, score=["high", 0.9, 0.9, 0.9])
    else:
        detections(path, states)
        df = pd.read_csv(path)
        df.loc[1, "xmax"] = np.nan
        df.to_csv(path, index=False)
    out = tmp_path / "actions.csv"
    code, stdout, err = cli("land", "--replay", str(path), "--policy", str(policy_file), "--calibration",
                            str(calibration_file), "--out", str(out))
    assert code == 1 and stdout == ""
    assert expected in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists() and not (tmp_path / "actions_path.png").exists() and no_partials(tmp_path)


def test_replay_bad_policies(cli, policy_file, calibration_file, tmp_path):
    import torch

    det = detections(tmp_path / "detections.csv", np.array([[1.0, 0.0, 5.0]] * 3))
    out = tmp_path / "actions.csv"
    notes = tmp_path / "notes.pt"
    notes.write_text("not a policy\n")
    vital = tmp_path / "best.pt"
    torch.save({"format": "artuga.vital", "version": 1, "model": {}}, vital)
    cases = [
        (["--policy", str(policy_file), "--grid-resolution", "0.5"], 1, "policy was trained for a 1 m grid, not 0.5 m"),
        (["--policy", str(notes)], 1, "notes.pt: not a lander policy"),
        (["--policy", str(vital)], 1, "best.pt: not a lander policy (format 'artuga.vital'"),
        (["--policy", str(tmp_path / "none.pt")], 1, "none.pt: policy file not found"),
    ]
    for extra, want_code, want in cases:
        code, _, err = cli("land", "--replay", str(det), "--calibration", str(calibration_file), "--out", str(out),
                           *extra)
        assert code == want_code and want in err and len(err.strip().splitlines()) == 1, (extra, err)
        assert not out.exists() and no_partials(tmp_path)


def test_replay_usage_errors(cli, tmp_path):
    code, out, err = cli("land", "--replay", "detections.csv")
    assert code == 2 and out == ""
    assert err.strip() == ("artuga land: error: --replay needs --policy, --out, --calibration (or --image-size "
                           "and --fov)")
    code, _, err = cli("land", "--replay", "d.csv", "--policy", "p.pt", "--out", str(tmp_path / "a.csv"),
                       "--image-size", "720x540", "--fov", "200")
    assert code == 2 and "--fov must be in (0, 180)" in err
    code, _, err = cli("land", "--replay", "d.csv", "sim", "--policy", "p.pt")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "a.csv").exists()


def test_land_help_is_listed(cli):
    code, _, err = cli("land", "--help")
    assert code == 0
    code, out, _ = cli("--help")
    assert "land" in out
