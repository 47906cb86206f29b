"""`land --replay` with the lander's state filter (docs/lander.md#replay): a gap of missed frames is
bridged by the prediction for `--bridge` rows, then the safe behaviour applies; actions.csv says per row
whether the state was observed, predicted or none; `--no-filter` uses each detection as it is."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from artuga.model.lander.grid import state_to_pixel

#: Frames 0-2 and 10 see the pad; 3-9 are a gap (no box; frame 4 has no altitude either).
SEEN = {0, 1, 2, 10}
STATES = np.array([[2.0, -1.0, 6.0], [1.5, -1.0, 5.5], [1.0, -0.5, 5.0], [1.0, -0.5, 4.8], [1.0, -0.5, 4.6],
                   [1.0, -0.5, 4.6], [1.0, -0.5, 4.6], [1.0, -0.5, 4.6], [1.0, -0.5, 5.6], [1.0, -0.5, 6.6],
                   [0.5, 0.0, 6.6]])
NO_ALTITUDE = 4


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """(policy.pt: an untrained 1 m policy, fixed by its seed; calibration.yaml of the default rig;
    detections.csv of the scripted gap)."""
    import torch
    from artuga.datasets.synth.rig import default_rig
    from artuga.model.lander.dqn import QNetwork
    from artuga.model.lander.policy import Policy, save_policy
    from artuga.model.lander_options import EnvOptions

    folder = tmp_path_factory.mktemp("replay-filter")
    torch.manual_seed(0)
    save_policy(folder / "policy.pt", Policy(QNetwork(), EnvOptions(resolution=1.0)))
    rig = default_rig()
    rig.calibration().save(folder / "calibration.yaml")
    uv = state_to_pixel(STATES, rig.visual.K)
    seen = np.array([i in SEEN for i in range(len(STATES))])
    box = np.stack([uv[:, 0] - 20, uv[:, 1] - 20, uv[:, 0] + 20, uv[:, 1] + 20], -1)
    box[~seen] = np.nan
    alt = STATES[:, 2].copy()
    alt[NO_ALTITUDE] = np.nan
    pd.DataFrame({"frame": [f"{i:06d}" for i in range(len(STATES))], "timestamp": np.arange(len(STATES)) * 0.5,
                  "altitude_m": alt, "score": np.where(seen, 0.95, np.nan),
                  "xmin": box[:, 0], "ymin": box[:, 1], "xmax": box[:, 2], "ymax": box[:, 3]}
                 ).to_csv(folder / "detections.csv", index=False)
    return folder / "policy.pt", folder / "calibration.yaml", folder / "detections.csv"


def replay(inputs, out, *extra, form=("land", "--replay")):
    """Run the replay in-process: (the --json summary, actions.csv read back, its bytes)."""
    import contextlib
    import io

    from artuga.app import run

    policy, calibration, detections = inputs
    where = [*form, str(detections)] if form[-1] == "--replay" else [*form, "--detections", str(detections)]
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = run([*where, "--policy", str(policy), "--calibration", str(calibration), "--out", str(out),
                    "--json", "--quiet", *extra])
    assert code == 0
    actions = pd.read_csv(out, dtype={"frame": str, "reason": str}, keep_default_na=False)
    return json.loads(stdout.getvalue()), actions, Path(out).read_bytes()


@pytest.fixture(scope="module")
def runs(inputs, tmp_path_factory):
    """The replays the tests look at, each run once: --bridge 2 twice, --no-filter."""
    folder = tmp_path_factory.mktemp("replays")
    return {"bridge 2": replay(inputs, folder / "a.csv", "--bridge", "2"),
            "bridge 2 again": replay(inputs, folder / "b.csv", "--bridge", "2"),
            "no filter": replay(inputs, folder / "plain.csv", "--no-filter")}


def in_process(inputs, filter_opts):
    """The library's replay of the same detections (no files): actions.csv rows."""
    from artuga.geometry.calibration import load_calibration
    from artuga.model.lander.policy import load_policy
    from artuga.model.lander.replay import read_detections
    from artuga.model.lander.replay import replay as replay_rows

    policy, calibration, detections = inputs
    cam = load_calibration(calibration).visual
    det = read_detections(detections, (cam.width, cam.height))
    return replay_rows(load_policy(policy), det, np.asarray(cam.K, float), np.asarray(cam.dist, float),
                       filter_opts=filter_opts)


def numbers(actions, cols):
    return actions[cols].replace("", np.nan).to_numpy(np.float64)


def test_replay_with_the_filter_is_deterministic(runs):
    first, _, first_bytes = runs["bridge 2"]
    again, _, again_bytes = runs["bridge 2 again"]
    assert first_bytes == again_bytes
    assert {k: v for k, v in first.items() if k not in ("out", "figure")} == \
        {k: v for k, v in again.items() if k not in ("out", "figure")}


def test_a_gap_is_bridged_for_bridge_rows_then_holds_and_climbs(runs):
    summary, actions, _ = runs["bridge 2"]
    assert list(actions["source"]) == ["observed"] * 3 + ["predicted"] * 2 + ["none"] * 5 + ["observed"]
    assert list(actions["mode"]) == ["policy"] * 5 + ["hold"] * 2 + ["climb"] * 3 + ["policy"]
    assert list(actions["reason"][3:5]) == ["no detection", "no altitude"]
    assert summary["sources"] == {"observed": 4, "predicted": 2, "none": 5}
    assert (summary["bridged"], summary["bridged_share"]) == (2, pytest.approx(2 / 11))
    assert (summary["filter"], summary["bridge"]) == (True, 2)
    assert summary["modes"] == {"policy": 6, "hold": 2, "climb": 3}
    state = numbers(actions, ["dx_m", "dy_m", "dz_m"])
    wp = numbers(actions, ["wp_x_m", "wp_y_m", "wp_z_m"])
    # the prediction: horizontally the previous row's waypoint (the UAV flew it) ...
    np.testing.assert_allclose(state[3:5, :2], wp[2:4, :2], atol=1e-5)
    # ... vertically the altimeter's change where both rows have one, else the commanded change
    assert state[3, 2] == pytest.approx(state[2, 2] + (STATES[3, 2] - STATES[2, 2]), abs=1e-5)
    assert state[4, 2] == pytest.approx(wp[3, 2], abs=1e-5)
    assert not np.isfinite(state[5:10]).any() and np.isfinite(state[10]).all()
    # the first detection initialises the filter: its state is the detection's
    np.testing.assert_allclose(state[0], numbers(runs["no filter"][1], ["dx_m", "dy_m", "dz_m"])[0], atol=1e-6)


def test_without_the_filter_a_row_is_observed_or_none(runs):
    summary, actions, _ = runs["no filter"]
    assert list(actions["source"]) == ["observed"] * 3 + ["none"] * 7 + ["observed"]
    assert list(actions["mode"]) == ["policy"] * 3 + ["hold"] * 2 + ["climb"] * 5 + ["policy"]
    assert summary["sources"] == {"observed": 4, "predicted": 0, "none": 7}
    assert (summary["bridged"], summary["bridged_share"], summary["filter"]) == (0, 0.0, False)
    climbs = actions["mode"] == "climb"
    np.testing.assert_allclose(actions.loc[climbs, "wp_z_m"].astype(float), STATES[climbs.to_numpy(), 2] + 1.0)
    # each detection as it is: the state comes back from the box within a few cm
    seen = sorted(SEEN)
    np.testing.assert_allclose(numbers(actions, ["dx_m", "dy_m", "dz_m"])[seen], STATES[seen], atol=0.05)


def test_the_cli_writes_what_the_library_replays(runs, inputs):
    from artuga.model.lander.replay import ACTION_COLUMNS
    from artuga.model.lander.tracker import FilterOptions

    rows = in_process(inputs, FilterOptions(bridge=2))
    assert list(rows.columns) == ACTION_COLUMNS
    assert list(rows["source"]) == list(runs["bridge 2"][1]["source"])
    np.testing.assert_allclose(rows[["dx_m", "dy_m", "dz_m"]].to_numpy(float),
                               numbers(runs["bridge 2"][1], ["dx_m", "dy_m", "dz_m"]), atol=1e-6)


def test_bridge_zero_predicts_nothing(inputs):
    from artuga.model.lander.tracker import FilterOptions

    rows = in_process(inputs, FilterOptions(bridge=0))
    assert "predicted" not in set(rows["source"])
    assert list(rows["mode"][3:]) == ["hold"] * 2 + ["climb"] * 5 + ["policy"]


def test_the_default_is_the_filter_with_land_sims_bridge():
    import typer
    from artuga.app import app
    from artuga.model.lander.tracker import DEFAULT_BRIDGE, FilterOptions

    land = typer.main.get_command(app).commands["land"]
    for command in (land, land.commands["replay"], land.commands["sim"]):
        opts = {p.opts[0]: p for p in command.params}
        assert opts["--filter"].default is True and opts["--filter"].secondary_opts == ["--no-filter"]
        assert opts["--bridge"].default == DEFAULT_BRIDGE == FilterOptions().bridge


def test_both_replay_forms_take_the_filter_options(runs, inputs, tmp_path):
    _, _, expected = runs["no filter"]
    got = replay(inputs, tmp_path / "plain.csv", "--no-filter", "--bridge", "1", form=("land", "replay"))
    assert got[2] == expected


@pytest.mark.parametrize("form", ["land --replay", "land replay"])
@pytest.mark.parametrize("bad, message", [
    (["--bridge", "-1"], "Invalid value for '--bridge': Input should be greater than or equal to 0"),
    (["--bridge", "two"], "Invalid value for '--bridge': Input should be a valid integer"),
    (["--filter=yes"], "Option '--filter' does not take a value"),
])
def test_bad_filter_options_are_usage_errors(cli, tmp_path, form, bad, message):
    head = ["land", "--replay", "d.csv"] if form == "land --replay" else ["land", "replay", "--detections", "d.csv"]
    code, out, err = cli(*head, "--policy", "p.pt", "--image-size", "720x540", "--fov", "45",
                         "--out", tmp_path / "a.csv", *bad)
    assert (code, out) == (2, "") and len(err.strip().splitlines()) == 1 and message in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow  # a subprocess serving the live view, watched by a WebSocket client
def test_a_client_watches_the_replay_live(inputs, tmp_path):
    pytest.importorskip("foxglove", reason="the view extra is not installed (pip install 'artuga[view]')")
    from test_view_live import watch

    policy, calibration, detections = inputs
    summary, received, port = watch(["land", "--replay", str(detections), "--policy", str(policy),
                                     "--calibration", str(calibration), "--out", str(tmp_path / "actions.csv"),
                                     "--bridge", "2"], 10_000)
    record = summary["record"]
    assert record["out"] is None and record["port"] == port and len(received) == record["messages"]
    actions = pd.read_csv(tmp_path / "actions.csv", dtype={"frame": str})
    scenes = [t for topic, t, _ in received if topic == "/flight/scene"]
    assert scenes == [round(t * 1e9) for t in actions["timestamp"]]
    poses = [m.pose.position for topic, _, m in received if topic == "/flight/pose"]
    with_state = actions[actions["source"] != "none"]
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in poses], with_state[["dx_m", "dy_m", "dz_m"]], atol=1e-9)
