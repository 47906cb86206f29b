"""`land sim --record` and `land --replay --record`: flights as an MCAP file, read back and decoded,
compared with the flights the simulator flies and the actions.csv the replay writes (docs/view.md#flights)."""

from __future__ import annotations

import hashlib

import numpy as np
import pandas as pd
import pytest
from artuga.app import run
from view_decode import boxes, ns, read_mcap

pytest.importorskip("foxglove", reason="the view extra is not installed (pip install 'artuga[view]')")
TRIALS, SEED, WIND = 3, 4, 2.0


@pytest.fixture(scope="module")
def flights(lander_policy_file, tmp_path_factory):
    folder = tmp_path_factory.mktemp("viewland")
    args = ["land", "sim", "--policy", str(lander_policy_file), "--trials", str(TRIALS), "--seed", str(SEED),
            "--wind", str(WIND), "--out", str(folder / "sim"), "--record", str(folder / "flights.mcap"), "--quiet"]
    assert run(args) == 0
    return folder, read_mcap(folder / "flights.mcap"), args


def _flown(policy_file):
    from artuga.model.lander.flight import simulate
    from artuga.model.lander.policy import load_policy
    from artuga.model.lander_options import FlightOptions

    return simulate(load_policy(policy_file), TRIALS, FlightOptions(wind_mps=WIND), SEED)


def test_flights_are_consecutive_time_ranges_with_their_outcome(flights):
    folder, got, _ = flights
    trials = pd.read_csv(folder / "sim" / "trials.csv")
    meta = [got.metadata[f"flight-{i:04d}"] for i in range(TRIALS)]
    assert set(got.metadata) == {"flights", *(f"flight-{i:04d}" for i in range(TRIALS))}
    assert float(meta[0]["start_s"]) == 0.0
    for i, m in enumerate(meta):
        assert m["outcome"] == trials["outcome"][i] and m["success"] == str(bool(trials["success"][i])).lower()
        assert float(m["end_s"]) - float(m["start_s"]) == pytest.approx(trials["flight_time_s"][i], abs=1e-6)
        if i:
            assert float(m["start_s"]) == pytest.approx(float(meta[i - 1]["end_s"]) + 1.0, abs=1e-6)
        assert np.hypot(*[float(v) for v in m["wind_mps"].split()][:2]) == pytest.approx(WIND, abs=1e-6)
    assert got.metadata["flights"]["trials"] == str(TRIALS)


def test_scene_and_pose_are_the_flown_decisions(flights, lander_policy_file):
    _, got, _ = flights
    trials = _flown(lander_policy_file)
    assert got.schemas() == {"/flight/scene": "foxglove.SceneUpdate", "/flight/pose": "foxglove.PoseInFrame"}
    poses, scenes = got.topic("/flight/pose"), got.topic("/flight/scene")
    want, start = [], 0.0
    for trial in trials:
        want += [(round((start + e["t"]) * 1e9), e["position"]) for e in trial.log]
        want.append((round((start + trial.flight_time_s) * 1e9), trial.path[-1]))
        start += trial.flight_time_s + 1.0
    assert len(poses) == len(scenes) == len(want)
    for (t, msg), (t_want, p) in zip(poses, want, strict=True):
        assert t == t_want == ns(msg.timestamp) and msg.frame_id == "pad"
        np.testing.assert_allclose([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z], p, atol=1e-12)
    first = {e.id: e for e in scenes[0][1].entities}
    assert {"pad", "uav", "cell", "action", "wind"} <= set(first) and "path" not in first  # nothing flown yet
    n0 = len(trials[0].log)
    second, last = ({e.id: e for e in scenes[k][1].entities} for k in (1, n0))  # the second decision; the end
    np.testing.assert_allclose([[q.x, q.y, q.z] for q in last["path"].lines[0].points], np.array(trials[0].path),
                               atol=1e-12)
    flown = [[q.x, q.y, q.z] for q in second["path"].lines[0].points]
    np.testing.assert_array_equal(flown[-1], trials[0].log[1]["position"])  # the path ends where it decides
    np.testing.assert_allclose(flown, np.array(trials[0].path)[: len(flown)], atol=1e-12)
    cell = first["cell"].cubes[0].pose.position
    np.testing.assert_allclose([cell.x, cell.y, cell.z], trials[0].log[0]["cell"] * 1.0, atol=1e-12)  # 1 m grid
    assert scenes[0][1].deletions[0].type == 1  # ALL: each update replaces the scene


def test_same_flights_same_bytes(flights, tmp_path):
    folder, _, args = flights
    again = [a.replace(str(folder / "sim"), str(tmp_path / "sim")).replace(str(folder / "flights.mcap"),
                                                                           str(tmp_path / "again.mcap")) for a in args]
    assert run(again) == 0
    assert hashlib.sha256((tmp_path / "again.mcap").read_bytes()).digest() == \
        hashlib.sha256((folder / "flights.mcap").read_bytes()).digest()


def test_record_with_conditions_is_refused(lander_policy_file, tmp_path, cli):
    code, _, err = cli("land", "sim", "--policy", lander_policy_file, "--detector", tmp_path / "d.pt",
                       "--condition", "Night", "--record", tmp_path / "f.mcap")
    assert code == 2 and "--record and --live fly one condition" in err


def test_replay_records_each_action(lander_policy_file, tmp_path):
    det = tmp_path / "detections.csv"
    det.write_text("frame,timestamp,altitude_m,score,xmin,ymin,xmax,ymax\n"
                   "000000,10.0,6.0,0.9,300,200,400,300\n"
                   "000001,10.5,5.5,0.2,300,200,400,300\n"
                   "000002,11.0,5.0,,,,,\n"
                   "000003,11.5,4.5,0.95,320,240,380,300\n", encoding="utf-8")
    out, rec = tmp_path / "actions.csv", tmp_path / "replay.mcap"
    assert run(["land", "--replay", str(det), "--policy", str(lander_policy_file), "--image-size", "720x540",
                "--fov", "45", "--out", str(out), "--record", str(rec), "--quiet"]) == 0
    actions = pd.read_csv(out, dtype={"frame": str})
    got = read_mcap(rec)
    scenes = got.topic("/flight/scene")
    assert [t for t, _ in scenes] == [10_000_000_000, 10_500_000_000, 11_000_000_000, 11_500_000_000]
    poses = got.topic("/flight/pose")
    policy = actions[actions["mode"] == "policy"]
    assert len(poses) == len(policy) == 4  # the state filter bridges frames 1 and 2
    for (_, msg), row in zip(poses, policy.itertuples(), strict=True):
        np.testing.assert_allclose([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z],
                                   [row.dx_m, row.dy_m, row.dz_m], atol=1e-12)
    labels = [[t.text for e in m.entities for t in e.texts] for _, m in scenes]
    assert labels[1] == [f"frame 000001: {actions['action'].iloc[1]} (score 0.200 < 0.5)"]
    assert got.metadata["replay"]["mode_policy"] == "4"
    assert got.metadata["replay"]["frames"] == "4"


@pytest.mark.slow
def test_sim_with_the_detector_records_its_frames_and_boxes(lander_policy_file, tmp_path):
    """Perception in the loop (an untrained tiny ViTAL at --conf 1: holds, then gives up): every rendered
    frame is on /flight/camera with ViTAL's box and score beside it."""
    import cv2
    import torch
    from artuga.model.checkpoint import save_checkpoint
    from artuga.model.vital import ViTAL, preset_config

    torch.manual_seed(0)
    config = preset_config("tiny")
    save_checkpoint(tmp_path / "d.pt", {"config": config.to_dict(), "model": ViTAL(config).state_dict(),
                                        "channels": ["visual", "thermal", "lidar"]})
    rec = tmp_path / "f.mcap"
    assert run(["land", "sim", "--policy", str(lander_policy_file), "--detector", str(tmp_path / "d.pt"),
                "--trials", "1", "--conf", "1", "--start-z", "7.9-8", "--record", str(rec), "--quiet"]) == 0
    got = read_mcap(rec)
    frames, dets = got.topic("/flight/camera"), got.topic("/flight/camera/detection")
    scenes = got.topic("/flight/scene")
    assert len(frames) == len(dets) == len(scenes) - 1 > 0  # one per decision; the last scene is the outcome
    assert got.metadata["flight-0000"]["outcome"] == "lost"
    for (t, img), (t2, det) in zip(frames, dets, strict=True):
        assert t == t2 and img.format == "png"
        png = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert png.shape[:2] == (540, 720)
        assert len(boxes(det)) == 1 and det.texts[0].text.startswith("ViTAL ") and " < 1" in det.texts[0].text


def test_the_flights_layout_names_only_topics_it_gets(flights):
    from test_view_layouts import layout_topics

    with_detector = {"/flight/camera", "/flight/camera/detection"}  # test_sim_with_the_detector_... checks them
    assert layout_topics("flights") <= set(flights[1].schemas()) | with_detector


def test_the_flights_preview_draws_the_layout_from_the_file(flights, tmp_path):
    import cv2
    from artuga.view.preview import PANEL_H, write_preview

    out = write_preview(flights[0] / "flights.mcap", "flights", tmp_path / "preview.png")
    img = cv2.imread(str(out))
    assert img.shape[0] == PANEL_H and img.std() > 0

