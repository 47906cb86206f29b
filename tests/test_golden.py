"""Behaviour pinned across refactors: a 40-frame synth run at a fixed seed and everything after it.

The digests, predictions and eval JSON in tests/golden/ were taken before the code was
reorganised (issue 11). Every option is spelled out (not left to a default), so a change
of a command's defaults does not touch this test; a change of what an explicit option
produces does, and must be a deliberate format change: then regenerate with
``python tests/test_golden.py --write`` and say why in the commit.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

GOLDEN = Path(__file__).with_name("golden")

SYNTH = ["synth", "--frames", "40", "--seed", "11", "--workers", "2"]
FUSE = ["fuse", "--size", "64", "--workers", "2", "--fit", "letterbox", "--thermal-range", "273.15-333.15",
        "--thermal-depth", "plane", "--lidar-render", "intensity", "--lidar-densify", "1", "--max-range", "80"]
SPLIT = ["split", "--ratios", "80/10/10", "--seed", "3"]
AUGMENT = ["augment", "--copies", "2", "--hflip", "0.5", "--vflip", "0.5", "--salt-pepper", "0.002",
           "--brightness=-50-50", "--fog", "10-90", "--drop", "visual,thermal,lidar", "--drop-p", "0.2",
           "--lidar-encoding", "auto", "--seed", "5", "--workers", "2"]


def artuga(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "artuga", "--quiet", *args], check=True)


def tree_digest(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root`` (relative POSIX path -> hex digest).

    Text files that record where the run happened (dataset.yaml's ``source``) are hashed
    with the temporary folder's path replaced by ``<TMP>``.
    """
    def data(p: Path) -> bytes:
        raw = p.read_bytes()
        if p.suffix in (".yaml", ".json", ".csv"):
            for where in {str(root.parent.resolve()), str(root.parent)}:
                raw = raw.replace(where.encode(), b"<TMP>")
        return raw

    return {p.relative_to(root).as_posix(): hashlib.sha256(data(p)).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def fused_digest(root: Path) -> dict[str, str]:
    """Digests of a dataset folder, leaving out the reports that record run times and paths."""
    return {k: v for k, v in tree_digest(root).items() if not k.endswith(("report.json", ".html"))}


def make_model(path: Path) -> None:
    """A tiny ViTAL from a fixed seed (untrained: initialisation is deterministic across CPUs)."""
    import torch
    from artuga.model.checkpoint import save_checkpoint
    from artuga.model.vital import ViTAL, preset_config

    torch.manual_seed(0)
    config = preset_config("tiny", input_size=32)
    model = ViTAL(config).eval()
    save_checkpoint(path, {"config": config.to_dict(), "channels": ["visual", "thermal", "lidar"],
                           "model": model.state_dict(), "epoch": 0})


def run_all(tmp: Path) -> dict:
    cap, ds, aug = tmp / "capture", tmp / "dataset", tmp / "aug"
    artuga(*SYNTH, "--out", str(cap))
    artuga(*FUSE, "--capture", str(cap), "--out", str(ds))
    fused = fused_digest(ds)
    artuga(*SPLIT, "--data", str(ds))
    split = hashlib.sha256((ds / "labels.csv").read_bytes()).hexdigest()
    artuga(*AUGMENT, "--data", str(ds), "--out", str(aug))
    make_model(tmp / "tiny.pt")
    artuga("predict", "--model", str(tmp / "tiny.pt"), "--data", str(ds), "--split", "all",
           "--device", "cpu", "--out", str(tmp / "predictions.csv"))
    return {"synth": tree_digest(cap), "fuse": fused, "split_labels": split, "augment": fused_digest(aug),
            "predictions": pd.read_csv(tmp / "predictions.csv"), "labels": ds / "labels.csv"}


def eval_json(labels: Path, predictions: Path) -> dict:
    out = subprocess.run([sys.executable, "-m", "artuga", "eval", "--labels", str(labels), "--predictions",
                          str(predictions), "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    return run_all(tmp_path_factory.mktemp("golden"))


@pytest.mark.parametrize("stage", ["synth", "fuse", "augment"])
def test_stage_bytes_unchanged(outputs, stage):
    pinned = json.loads((GOLDEN / "digests.json").read_text())[stage]
    got = outputs[stage]
    assert sorted(got) == sorted(pinned), f"{stage}: other files than before"
    changed = [k for k in pinned if got[k] != pinned[k]]
    assert not changed, f"{stage}: {len(changed)} files differ, e.g. {changed[:5]}"


def test_split_unchanged(outputs):
    assert outputs["split_labels"] == json.loads((GOLDEN / "digests.json").read_text())["split_labels"]


def test_predictions_within_1e6(outputs):
    pinned = pd.read_csv(GOLDEN / "predictions.csv")
    got = outputs["predictions"]
    assert list(got["image"]) == list(pinned["image"])
    cols = ["score", "xmin", "ymin", "xmax", "ymax"]
    np.testing.assert_allclose(got[cols].to_numpy(), pinned[cols].to_numpy(), rtol=0, atol=1e-6 * 64)
    # predictions.csv rounds to 6 decimals, so two runs 1e-7 apart may print 1e-6 apart
    np.testing.assert_allclose(got["score"].to_numpy(), pinned["score"].to_numpy(), rtol=0, atol=1.01e-6)


def test_eval_json_identical(outputs):
    # the pinned predictions against the (pinned) labels: the evaluator's output must not move at all
    assert eval_json(outputs["labels"], GOLDEN / "predictions.csv") == json.loads((GOLDEN / "eval.json").read_text())


if __name__ == "__main__" and "--write" in sys.argv:
    import tempfile

    GOLDEN.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as d:
        res = run_all(Path(d))
        (GOLDEN / "digests.json").write_text(json.dumps(
            {k: res[k] for k in ("synth", "fuse", "split_labels", "augment")}, indent=1, sort_keys=True) + "\n")
        res["predictions"].to_csv(GOLDEN / "predictions.csv", index=False, float_format="%.9g")
        (GOLDEN / "eval.json").write_text(json.dumps(eval_json(res["labels"], GOLDEN / "predictions.csv"),
                                                     indent=1) + "\n")
    print("wrote", GOLDEN)
