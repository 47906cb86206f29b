"""`artuga train`: a few real training steps on a small PNG dataset, resume exactness, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import torch
from artuga.model.train import RESULTS_COLUMNS, TrainOptions, train
from model_fixtures import make_fused_dataset

SMALL = ["--preset", "tiny", "--image-size", "32", "--widths", "4,8,16", "--embed-dim", "16",
         "--depth", "1", "--heads", "2"]
SMALL_OVERRIDES = {"input_size": 32, "widths": (4, 8, 16), "embed_dim": 16, "depth": 1, "heads": 2}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_fused_dataset(tmp_path_factory.mktemp("ds") / "dataset", n=40, size=64, seed=1)


def _one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 1, err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.mark.slow
def test_train_cli_writes_run_files(cli, dataset, tmp_path):
    run = tmp_path / "run"
    code, out, err = cli("train", "--data", dataset, *SMALL, "--epochs", "2", "--out", run, "--json")
    assert code == 0, err
    import json

    summary = json.loads(out)
    assert summary["epochs"] == 2 and summary["preset"] == "tiny"
    for name in ("best.pt", "last.pt", "results.csv", "results.png"):
        assert (run / name).is_file(), name
    df = pd.read_csv(run / "results.csv")
    assert list(df.columns) == RESULTS_COLUMNS and list(df["epoch"]) == [1, 2]
    assert df[["train_loss", "val_loss", "acc", "ap50"]].notna().all().all()
    ckpt = torch.load(run / "last.pt", weights_only=True)
    assert ckpt["format"] == "artuga.vital" and ckpt["epoch"] == 2
    assert ckpt["config"]["input_size"] == 32 and ckpt["channels"] == ["visual", "thermal", "lidar"]
    assert not list(run.glob("*.partial*"))
    # a second run into the same folder without --resume is refused
    code, _, err = cli("train", "--data", dataset, *SMALL, "--epochs", "1", "--out", run)
    _one_line_error(code, err, "not empty")


@pytest.mark.slow
def test_focal_alpha_is_used_and_kept_by_resume(cli, dataset, tmp_path):
    """--focal-alpha changes the objectness loss, is stored in the checkpoint and kept on --resume."""
    losses = {}
    for alpha in ("0.25", "0.75"):
        run = tmp_path / f"a{alpha}"
        code, _, err = cli("train", "--data", dataset, *SMALL, "--epochs", "1", "--out", run, "--focal-alpha", alpha)
        assert code == 0, err
        assert torch.load(run / "last.pt", weights_only=True)["train"]["focal_alpha"] == float(alpha)
        losses[alpha] = pd.read_csv(run / "results.csv")["train_obj_loss"].iloc[0]
    assert losses["0.25"] != losses["0.75"]
    code, _, err = cli("train", "--data", dataset, "--out", tmp_path / "a0.75", "--resume", "--epochs", "2")
    assert code == 0, err
    assert torch.load(tmp_path / "a0.75" / "last.pt", weights_only=True)["train"]["focal_alpha"] == 0.75
    code, _, err = cli("train", "--data", dataset, *SMALL, "--out", tmp_path / "bad", "--focal-alpha", "1.5")
    assert code == 2 and "--focal-alpha" in err and not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_default_focal_alpha_and_checkpoints_from_before_the_option(cli, dataset, tmp_path):
    """No --focal-alpha: the paper's 0.25 is used and stored; a checkpoint without the key (written
    before the option existed, so trained with 0.25) resumes with 0.25, not with the new run's value."""
    from artuga.model.options import FOCAL_ALPHA

    run = tmp_path / "default"
    code, _, err = cli("train", "--data", dataset, *SMALL, "--epochs", "1", "--out", run)
    assert code == 0, err
    assert torch.load(run / "last.pt", weights_only=True)["train"]["focal_alpha"] == FOCAL_ALPHA == 0.25
    old = tmp_path / "old"
    code, _, err = cli("train", "--data", dataset, *SMALL, "--epochs", "1", "--out", old, "--focal-alpha", "0.75")
    assert code == 0, err
    ckpt = torch.load(old / "last.pt", weights_only=True)
    del ckpt["train"]["focal_alpha"]
    torch.save(ckpt, old / "last.pt")
    code, _, err = cli("train", "--data", dataset, "--out", old, "--resume", "--epochs", "2")
    assert code == 0, err
    assert torch.load(old / "last.pt", weights_only=True)["train"]["focal_alpha"] == 0.25


@pytest.mark.slow
def test_cosine_lr_schedule_follows_its_formula_and_is_kept_by_resume(cli, dataset, tmp_path):
    """--lr-schedule cosine (the tiny preset's default): epoch e of E trains at lr (1 + cos(pi (e - 1)
    / E)) / 2; stored in the checkpoint; a resume keeps it, and with more --epochs stretches the
    curve. plateau (the paper preset's default) is kept by a resume too."""
    run = tmp_path / "cos"
    code, _, err = cli("train", "--data", dataset, *SMALL, "--epochs", "2", "--lr", "0.001", "--out", run)
    assert code == 0, err
    assert torch.load(run / "last.pt", weights_only=True)["train"]["lr_schedule"] == "cosine"
    assert pd.read_csv(run / "results.csv")["lr"].tolist() == pytest.approx([1e-3, 0.5e-3])
    code, _, err = cli("train", "--data", dataset, "--out", run, "--resume", "--epochs", "4")
    assert code == 0, err
    lrs = pd.read_csv(run / "results.csv")["lr"].tolist()
    assert lrs[2:] == pytest.approx([1e-3 * (1 + math.cos(math.pi * e / 4)) / 2 for e in (2, 3)], rel=1e-4)
    assert torch.load(run / "last.pt", weights_only=True)["train"]["lr_schedule"] == "cosine"
    plateau = tmp_path / "plateau"  # constant until the validation loss stalls
    code, _, err = cli("train", "--data", dataset, *SMALL, "--epochs", "2", "--lr", "0.001", "--out", plateau,
                       "--lr-schedule", "plateau")
    assert code == 0, err
    assert pd.read_csv(plateau / "results.csv")["lr"].tolist() == [1e-3, 1e-3]
    code, _, err = cli("train", "--data", dataset, "--out", plateau, "--resume", "--epochs", "3")
    assert code == 0, err
    assert torch.load(plateau / "last.pt", weights_only=True)["train"]["lr_schedule"] == "plateau"
    assert pd.read_csv(plateau / "results.csv")["lr"].tolist() == [1e-3, 1e-3, 1e-3]
    paper = tmp_path / "paper"  # the paper preset (here at the small test sizes) keeps the paper's scheduler
    code, _, err = cli("train", "--data", dataset, "--preset", "paper", *SMALL[2:], "--epochs", "1", "--out", paper)
    assert code == 0, err
    assert torch.load(paper / "last.pt", weights_only=True)["train"]["lr_schedule"] == "plateau"
    code, _, err = cli("train", "--data", dataset, *SMALL, "--out", tmp_path / "bad", "--lr-schedule", "step")
    assert code == 2 and "--lr-schedule" in err and not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_training_reduces_loss(dataset, tmp_path):
    summary = train(TrainOptions(data=dataset, out=tmp_path / "r", preset="tiny", epochs=6, lr=1e-3,
                                 overrides=SMALL_OVERRIDES, figures=False))
    df = pd.read_csv(tmp_path / "r" / "results.csv")
    assert summary["epochs"] == 6
    assert df["train_loss"].iloc[-1] < df["train_loss"].iloc[0]


def _state(path: Path) -> dict:
    return torch.load(path, weights_only=True)


@pytest.mark.slow
def test_resume_is_exact(dataset, tmp_path):
    common = {"data": dataset, "preset": "tiny", "overrides": SMALL_OVERRIDES, "figures": False, "seed": 3}
    train(TrainOptions(out=tmp_path / "straight", epochs=2, **common))
    train(TrainOptions(out=tmp_path / "split", epochs=1, **common))
    train(TrainOptions(out=tmp_path / "split", epochs=2, resume=True, **common))
    a, b = _state(tmp_path / "straight" / "last.pt"), _state(tmp_path / "split" / "last.pt")
    assert b["epoch"] == 2
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k
    for sa, sb in zip(a["optimizer"]["state"].values(), b["optimizer"]["state"].values(), strict=True):
        assert torch.equal(sa["exp_avg"], sb["exp_avg"])
    assert a["scheduler"] == b["scheduler"]
    ra = pd.read_csv(tmp_path / "straight" / "results.csv").drop(columns="seconds")
    rb = pd.read_csv(tmp_path / "split" / "results.csv").drop(columns="seconds")
    pd.testing.assert_frame_equal(ra, rb)


def test_resume_with_nothing_to_resume(cli, dataset, tmp_path, monkeypatch):
    code, _, err = cli("train", "--data", dataset, "--resume", "--out", tmp_path / "none")
    _one_line_error(code, err, "nothing to resume", "last.pt")
    monkeypatch.chdir(tmp_path)
    code, _, err = cli("train", "--data", dataset, "--resume")
    _one_line_error(code, err, "nothing to resume")


def test_train_without_arguments_needs_a_dataset(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = cli("train")
    _one_line_error(code, err, "dataset", "dataset.yaml", "not found")
    assert not (tmp_path / "runs").exists()


def test_no_positives(cli, tmp_path):
    ds = make_fused_dataset(tmp_path / "neg", n=12, size=32, positives=False)
    code, _, err = cli("train", "--data", ds, *SMALL, "--epochs", "1", "--out", tmp_path / "run")
    _one_line_error(code, err, "labels.csv", "no positive")
    assert not (tmp_path / "run").exists()


def test_no_validation_split(cli, tmp_path):
    ds = make_fused_dataset(tmp_path / "noval", n=12, size=32, splits=(1.0, 0.0))
    code, _, err = cli("train", "--data", ds, *SMALL, "--epochs", "1", "--out", tmp_path / "run")
    _one_line_error(code, err, "labels.csv", "no validation split")
    assert not (tmp_path / "run").exists()


def test_mismatched_image_sizes(cli, tmp_path):
    ds = make_fused_dataset(tmp_path / "mixed", n=12, size=32)
    cv2.imwrite(str(ds / "images" / "0003.png"), np.zeros((40, 32, 3), np.uint8))
    code, _, err = cli("train", "--data", ds, *SMALL, "--epochs", "1", "--out", tmp_path / "run")
    _one_line_error(code, err, "0003.png", "32x40")
    assert not (tmp_path / "run").exists()


def test_resume_with_another_preset_or_garbage(cli, dataset, tmp_path, capsys):
    run = tmp_path / "run"
    train(TrainOptions(data=dataset, out=run, preset="tiny", epochs=1, overrides=SMALL_OVERRIDES, figures=False))
    capsys.readouterr()
    code, _, err = cli("train", "--data", dataset, "--preset", "paper", "--resume", "--out", run)
    _one_line_error(code, err, "last.pt", "preset 'tiny'")
    (run / "last.pt").write_bytes(b"this is not a checkpoint")
    code, _, err = cli("train", "--data", dataset, "--resume", "--out", run)
    _one_line_error(code, err, "last.pt")


@pytest.mark.slow
def test_worker_processes_give_the_same_weights(dataset, tmp_path):
    common = {"data": dataset, "preset": "tiny", "overrides": SMALL_OVERRIDES, "figures": False, "epochs": 1}
    train(TrainOptions(out=tmp_path / "w0", workers=0, **common))
    train(TrainOptions(out=tmp_path / "w2", workers=2, **common))
    a, b = _state(tmp_path / "w0" / "last.pt"), _state(tmp_path / "w2" / "last.pt")
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k
