"""`artuga pipeline` end to end on a tiny synthetic run: every stage, resume, failure, report, and
kill -9 at a random point (real processes): nothing of ours keeps running, the rerun exits 0 and
writes what an uninterrupted run writes (bytes; checkpoints: equal tensors)."""

from __future__ import annotations

import hashlib
import json
import random
import shutil
import signal
import time
from pathlib import Path

import pandas as pd
import pytest
import torch
from procs import interrupt, partials
from tiny_pipeline import pipeline

pytestmark = pytest.mark.slow  # end to end: real processes, whole pipelines
XDIST_SPREAD = True  # its tests share the session's tiny pipeline, so xdist may run them on any worker

FOLDERS = ("capture", "capture_test", "dataset", "dataset_test", "dataset_aug", "figures", "eval")
TIMED = {"report.json", "fuse_report.json"}  # they record how long things took


def outputs(out: Path, copied_from: Path | None = None) -> dict:
    """What a pipeline run wrote, comparable across folders and runs (no timings, the folder as <OUT>;
    in a copy of a run, the kept files name the folder it was ``copied_from``: that too)."""
    found: dict = {}
    for sub in FOLDERS:
        for p in sorted((out / sub).rglob("*")):
            if p.is_file() and p.name not in TIMED:
                raw = p.read_bytes()
                if p.suffix in (".yaml", ".json", ".csv", ".md"):
                    for root in (out, copied_from) if copied_from else (out,):
                        raw = raw.replace(str(root).encode(), b"<OUT>")
                found[str(p.relative_to(out))] = hashlib.sha256(raw).hexdigest()
    found["vital.onnx"] = hashlib.sha256((out / "vital.onnx").read_bytes()).hexdigest()
    found["results.csv"] = pd.read_csv(out / "run" / "results.csv").drop(columns="seconds").to_csv()
    for name in ("best.pt", "last.pt"):
        found[name] = {k: v.numpy().tobytes() for k, v in torch.load(out / "run" / name,
                                                                     weights_only=True)["model"].items()}
    return found


@pytest.fixture
def tiny_config(tiny_pipeline) -> Path:
    return tiny_pipeline[0]


@pytest.fixture
def finished(tiny_pipeline) -> tuple[Path, dict]:
    """One uninterrupted run: its folder and its --json summary (read-only: tests copy it)."""
    return tiny_pipeline[1], tiny_pipeline[2]


def test_pipeline_runs_resumes_and_reports(cli, tmp_path, tiny_config, finished):
    ref, status = finished
    by_stage = {s["stage"]: s["status"] for s in status["stages"]}
    for stage in ("synth", "synth_test", "fuse", "fuse_test", "split", "augment", "train", "eval", "export",
                  "lander", "land_sim", "land_sim_wind"):
        assert by_stage[stage] == "done", (stage, by_stage)
    assert by_stage["ablation"] == "disabled" and by_stage["land_perception"] == "disabled"
    assert by_stage["land_conditions"] == "disabled"  # it needs perception in the loop
    assert json.loads((ref / "land_sim_wind" / "sim.json").read_text())["trials"] == 3
    assert (ref / "capture" / "ground_truth.csv").exists()
    assert (ref / "dataset_aug" / "labels.csv").exists()
    assert (ref / "run" / "best.pt").exists()
    assert (ref / "vital.onnx").exists()
    assert json.loads((ref / "eval" / "metrics.json").read_text())["n_images"] == 4
    page = (ref / "report.html").read_text()
    assert "artuga pipeline report" in page and "data:image" in page and "metrics.md" in page
    assert "Lander in simulation, 4 m/s wind" in page and "mean_deviation_m" in page

    out = tmp_path / "run"
    shutil.copytree(ref, out)
    # a rerun keeps every finished stage, however --out is spelled
    code, stdout, err = cli("pipeline", tiny_config, "--out", out / ".." / "run", "--json", "--quiet")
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


def test_changed_settings_redo_the_stage_and_those_after_it(cli, tmp_path, tiny_config, finished):
    """'--frames 20 --only synth,fuse' after a 12-frame run kept the 12-frame capture."""
    out = tmp_path / "run"
    shutil.copytree(finished[0], out)
    code, stdout, err = cli("pipeline", tiny_config, "--out", out, "--frames", "6", "--only", "synth,fuse",
                            "--json", "--quiet")
    assert code == 0, err
    stages = {s["stage"]: s["status"] for s in json.loads(stdout)["stages"]}
    assert stages["synth"] == "done" and stages["fuse"] == "done", stages
    assert len(pd.read_csv(out / "capture" / "frames.csv")) == 6
    assert len(pd.read_csv(out / "dataset" / "labels.csv")) == 6
    markers = {p.name for p in (out / ".pipeline").glob("*.json")}
    # everything that read the old capture is stale now; the held-out branch is not
    assert {"split.json", "augment.json", "train.json", "eval.json", "export.json"}.isdisjoint(markers)
    assert {"synth_test.json", "fuse_test.json"} <= markers
    # the next full run redoes them (and keeps the held-out capture)
    code, stdout, err = cli("pipeline", tiny_config, "--out", out, "--frames", "6", "--json", "--quiet")
    assert code == 0, err
    stages = {s["stage"]: s["status"] for s in json.loads(stdout)["stages"]}
    assert stages["synth_test"] == "done (kept)" and stages["train"] == "done", stages
    n_train = int((pd.read_csv(out / "dataset" / "labels.csv")["split"] == "train").sum())
    assert len(pd.read_csv(out / "dataset_aug" / "labels.csv")) == 6 + n_train  # --copies 1


def test_lander_trials_options_reach_the_lander_stages(cli, tmp_path, tiny_config, finished):
    """--lander-trials sets the flights of land_sim (and land_sim_wind), a changed setting redoes it."""
    out = tmp_path / "run"
    shutil.copytree(finished[0], out)
    code, stdout, err = cli("pipeline", tiny_config, "--out", out, "--lander-trials", "4", "--perception-trials", "0",
                            "--only", "land_sim", "--json", "--quiet")
    assert code == 0, err
    stages = {s["stage"]: s["status"] for s in json.loads(stdout)["stages"]}
    assert stages["land_sim"] == "done" and stages["land_sim_wind"] == "not selected", stages
    assert json.loads((out / "land_sim" / "sim.json").read_text())["trials"] == 4
    code, stdout, err = cli("pipeline", tiny_config, "--out", out, "--lander-trials", "4", "--only",
                            "land_sim,land_sim_wind", "--json", "--quiet")  # its setting changed: redone
    stages = {s["stage"]: s["status"] for s in json.loads(stdout)["stages"]}
    assert stages["land_sim"] == "done (kept)" and stages["land_sim_wind"] == "done", stages
    assert json.loads((out / "land_sim_wind" / "sim.json").read_text())["trials"] == 4
    for flag in ("--lander-trials", "--perception-trials"):
        code, _, err = cli("pipeline", "--out", tmp_path / "o", flag, "-1")
        assert code == 2 and flag in err


def test_pipeline_killed_in_training_resumes_and_force_works(tmp_path, tiny_config, finished):
    """kill -9 once run/last.pt existed; the rerun (also --only train --overwrite) said 'run folder
    is not empty'."""
    out = tmp_path / "run"
    shutil.copytree(finished[0], out)
    shutil.rmtree(out / "run")  # train's outputs gone: it and what reads it run again, the data is kept
    code = interrupt(["pipeline", tiny_config, "--out", out], tmp_path, signal.SIGKILL,
                     lambda: (out / "run" / "last.pt").exists(), timeout=300)
    assert code == -signal.SIGKILL
    assert not (out / ".pipeline" / "train.json").exists()
    done = pipeline(tiny_config, "--out", out, "--json", "--quiet")
    assert done.returncode == 0, done.stderr
    train = next(s for s in json.loads(done.stdout)["stages"] if s["stage"] == "train")
    assert train["status"] == "done" and train.get("resumed") and "--resume" in train["argv"]
    assert outputs(out, copied_from=finished[0]) == outputs(finished[0])
    done = pipeline(tiny_config, "--out", out, "--only", "train", "--overwrite", "--quiet")
    assert done.returncode == 0, done.stderr
    assert not (out / ".pipeline" / "export.json").exists()  # the export of the old weights is stale
    assert not partials(out)


@pytest.mark.parametrize("seed", [7])
def test_pipeline_killed_at_a_random_point(tmp_path, tiny_config, finished, seed):
    """kill -9 once K stages have finished (K random) plus a random delay into the next one."""
    out = tmp_path / "run"
    rng = random.Random(seed)
    k, delay = rng.randint(0, 8), rng.uniform(0, 2.0)
    state = {"since": None}

    def ready() -> bool:
        finished_stages = [p for p in (out / ".pipeline").glob("*.json") if not p.name.endswith(".started.json")]
        if state["since"] is None and len(finished_stages) >= k:
            state["since"] = time.monotonic()
        return state["since"] is not None and time.monotonic() - state["since"] >= delay

    code = interrupt(["pipeline", tiny_config, "--out", out], tmp_path, signal.SIGKILL, ready, timeout=300)
    assert code == -signal.SIGKILL, (k, delay)
    done = pipeline(tiny_config, "--out", out, "--quiet")
    assert done.returncode == 0, done.stderr
    assert outputs(out) == outputs(finished[0]), (k, delay)
    assert not partials(out)


def test_pipeline_bad_config_and_stage_names(cli, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("frames: 10\nfrmaes: 3\n")
    code, _, err = cli("pipeline", bad, "--out", tmp_path / "o")
    assert code == 1 and "frmaes" in err and str(bad) in err and len(err.strip().splitlines()) == 1
    bad.write_text("lander_trials: 0\n")
    code, _, err = cli("pipeline", bad, "--out", tmp_path / "o")
    assert code == 1 and "lander_trials" in err and str(bad) in err and len(err.strip().splitlines()) == 1
    code, _, err = cli("pipeline", "--out", tmp_path / "o", "--only", "synth,nope")
    assert code == 2 and "nope" in err
    code, _, err = cli("report", tmp_path / "nothing")
    assert code == 1 and "pipeline.json" in err
