"""`artuga eval --model` and `artuga predict` pinned for a fixed checkpoint across refactors.

An untrained tiny ViTAL from a fixed seed (deterministic initialisation) runs on a small
fused dataset of real PNG files (tests/model_fixtures.py). The tables of ``--ablation``,
``--weather`` and ``--disable`` and every predictions file were recorded in
tests/golden/eval_model.json before the inference path was unified; the
outputs must stay the same: metrics JSON equal (every float within 1e-6), predictions within
1e-4 (pixels, score). The tolerances are for CPUs, not for changes: float32 results differ by a
few ulps between CPU kinds (pinned on an Intel Xeon; on an AMD EPYC the boxes differ by up to
1.2e-5 px and the metrics by 9e-8), while a real change of the inference path moves them by far
more. Regenerate only for a deliberate change: ``python tests/test_eval_pinned.py --write``.
"""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from model_fixtures import make_fused_dataset  # noqa: E402
from test_golden import artuga, make_model  # noqa: E402  (in-process runs; the same untrained tiny ViTAL)

PINNED = Path(__file__).with_name("golden") / "eval_model.json"
RUNS = {
    "ablation": ["--split", "all", "--ablation"],
    "weather": ["--split", "test", "--weather", "--seed", "3"],
    "disable": ["--split", "all", "--disable", "lidar,thermal"],
}


def run_all(tmp: Path) -> dict:
    ds = make_fused_dataset(tmp / "dataset", n=24, size=48, seed=5, splits=(0.6, 0.2))
    make_model(tmp / "tiny.pt")
    got: dict = {}
    for name, extra in RUNS.items():
        out = tmp / name
        payload = json.loads(artuga("eval", "--model", tmp / "tiny.pt", "--data", ds, "--out", out, "--json",
                                    "--threads", "1", "--samples", "0", "--device", "cpu", *extra))
        payload.pop("out")
        files = sorted(out.glob("predictions/*.csv")) or [out / "predictions.csv"]
        got[name] = {"json": payload, "predictions": {p.name: p.read_text() for p in files}}
    artuga("predict", "--model", tmp / "tiny.pt", "--data", ds, "--disable", "thermal", "--device", "cpu",
           "--out", tmp / "predict.csv")
    got["predict"] = {"json": None, "predictions": {"predict.csv": (tmp / "predict.csv").read_text()}}
    return got


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    return run_all(tmp_path_factory.mktemp("pinned"))


def assert_json_close(got, want, atol: float = 1e-6, where: str = "") -> None:
    """Equal structure, keys and non-float values; floats within atol (float32 noise between CPUs)."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(want), where
        for k in want:
            assert_json_close(got[k], want[k], atol, f"{where}/{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            assert_json_close(g, w, atol, f"{where}[{i}]")
    elif isinstance(want, float):
        assert isinstance(got, int | float) and abs(got - want) <= atol, f"{where}: {got} != {want}"
    else:
        assert got == want, f"{where}: {got!r} != {want!r}"


@pytest.mark.parametrize("run", [*RUNS, "predict"])
def test_outputs_as_pinned(outputs, run):
    pinned = json.loads(PINNED.read_text())[run]
    got = outputs[run]
    assert_json_close(got["json"], pinned["json"], where=run)
    assert sorted(got["predictions"]) == sorted(pinned["predictions"])
    cols = ["score", "xmin", "ymin", "xmax", "ymax"]
    for name, text in pinned["predictions"].items():
        a, b = pd.read_csv(io.StringIO(got["predictions"][name])), pd.read_csv(io.StringIO(text))
        assert list(a["image"]) == list(b["image"]), name
        np.testing.assert_allclose(a[cols].to_numpy(), b[cols].to_numpy(), rtol=0, atol=1e-4, err_msg=name)


def test_json_comparison_catches_changes():
    """The tolerant comparison still fails on a changed value, key or length."""
    want = {"rows": [{"ap50": 0.5, "n": 3, "condition": "All"}]}
    assert_json_close({"rows": [{"ap50": 0.5 + 5e-7, "n": 3, "condition": "All"}]}, want)
    for bad in ({"rows": [{"ap50": 0.5 + 1e-5, "n": 3, "condition": "All"}]},
                {"rows": [{"ap50": 0.5, "n": 4, "condition": "All"}]},
                {"rows": [{"ap50": 0.5, "n": 3, "condition": "LiDAR"}]},
                {"rows": []}, {"rows": [{"ap50": 0.5, "n": 3}]}):
        with pytest.raises(AssertionError):
            assert_json_close(bad, want)


if __name__ == "__main__" and "--write" in sys.argv:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        PINNED.write_text(json.dumps(run_all(Path(d)), indent=1, sort_keys=True) + "\n")
    print("wrote", PINNED)
