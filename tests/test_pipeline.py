"""`artuga pipeline` end to end on a tiny synthetic run: every stage, resume, failure, report."""

from __future__ import annotations

import json

import pytest
import yaml


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory):
    cfg = tmp_path_factory.mktemp("cfg") / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({"frames": 10, "test_frames": 5, "epochs": 1, "copies": 1, "workers": 2,
                                   "ablation": False, "weather": False, "lander_episodes": 20}))
    return cfg


def test_pipeline_runs_resumes_and_reports(cli, tmp_path, tiny_config):
    out = tmp_path / "run"
    code, stdout, err = cli("pipeline", tiny_config, "--out", out, "--json", "--quiet")
    assert code == 0, err
    status = json.loads(stdout)
    by_stage = {s["stage"]: s["status"] for s in status["stages"]}
    for stage in ("synth", "synth_test", "fuse", "fuse_test", "split", "augment", "train", "eval", "export"):
        assert by_stage[stage] == "done", (stage, by_stage)
    assert by_stage["ablation"] == "disabled"
    assert (out / "capture" / "ground_truth.csv").exists()
    assert (out / "dataset_aug" / "labels.csv").exists()
    assert (out / "run" / "best.pt").exists()
    assert (out / "vital.onnx").exists()
    assert json.loads((out / "eval" / "metrics.json").read_text())["n_images"] == 5
    page = (out / "report.html").read_text()
    assert "artuga pipeline report" in page and "data:image" in page and "metrics.md" in page

    # a rerun keeps every finished stage
    code, stdout, err = cli("pipeline", tiny_config, "--out", out, "--json", "--quiet")
    assert code == 0, err
    kept = {s["stage"]: s["status"] for s in json.loads(stdout)["stages"]}
    assert kept["synth"] == "done (kept)" and kept["train"] == "done (kept)"

    # an interrupted stage (no marker) is redone; a broken input fails that stage with its exit code
    (out / ".pipeline" / "split.json").unlink()
    (out / "dataset" / "labels.csv").write_text("image,xmin\n")
    code, _, err = cli("pipeline", tiny_config, "--out", out, "--only", "split", "--quiet")
    assert code == 1
    assert "labels.csv" in err and "stage 'split' failed" in err
    assert not (out / ".pipeline" / "split.json").exists()

    code, _, err = cli("report", out)
    assert code == 0 and (out / "report.html").exists()


def test_pipeline_bad_config_and_stage_names(cli, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("frames: 10\nfrmaes: 3\n")
    code, _, err = cli("pipeline", bad, "--out", tmp_path / "o")
    assert code == 1 and "frmaes" in err and str(bad) in err and len(err.strip().splitlines()) == 1
    code, _, err = cli("pipeline", "--out", tmp_path / "o", "--only", "synth,nope")
    assert code == 2 and "nope" in err
    code, _, err = cli("report", tmp_path / "nothing")
    assert code == 1 and "pipeline.json" in err
