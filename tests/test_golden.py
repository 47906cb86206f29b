"""Behaviour pinned across refactors: a 40-frame synth run at a fixed seed and everything after it.

The digests, predictions and eval JSON in tests/golden/ were first taken before the code was
reorganised. Every option is spelled out (not left to a default), so a change
of a command's defaults does not touch this test; a change of what an explicit option
produces does, and must be a deliberate format change: then regenerate with
``python tests/test_golden.py --write`` and say why in the commit.

Text files (yaml, csv, json) are pinned by sha256. PNG and PCD files are pinned by sha256
too, and where that differs by a fingerprint that float rounding on another CPU cannot move
(tests/golden_fingerprint.py, tests/golden/fingerprints.json): the same bytes on every
machine are the aim (synth sums its ray maths in a fixed order for that), but OpenCV's and
numpy's per-CPU SIMD kernels are outside our control.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from golden_fingerprint import differences, fingerprint  # noqa: E402
from synth40 import SYNTH  # noqa: E402

pytestmark = pytest.mark.slow  # end to end: every stage after a 40-frame capture

GOLDEN = Path(__file__).with_name("golden")
STAGE_DIRS = {"synth": "capture", "fuse": "dataset", "augment": "aug"}

FUSE = ["fuse", "--size", "64", "--workers", "2", "--fit", "letterbox", "--thermal-range", "273.15-333.15",
        "--thermal-depth", "plane", "--lidar-render", "intensity", "--lidar-densify", "1", "--max-range", "80"]
SPLIT = ["split", "--ratios", "80/10/10", "--seed", "3"]
AUGMENT = ["augment", "--copies", "2", "--hflip", "0.5", "--vflip", "0.5", "--salt-pepper", "0.002",
           "--brightness=-50-50", "--fog", "10-90", "--drop", "visual,thermal,lidar", "--drop-p", "0.2",
           "--lidar-encoding", "auto", "--seed", "5", "--workers", "2"]


def artuga(*args: str) -> str:
    """``artuga --quiet ARGS`` in this process (the command's own code, without a new interpreter's
    imports); its stdout. torch's thread count is put back afterwards (``--threads`` sets it), for
    the tests after it."""
    import torch
    from artuga.app import run

    threads, out = torch.get_num_threads(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            code = run(["--quiet", *map(str, args)])
    finally:
        torch.set_num_threads(threads)
    assert code == 0, f"artuga {' '.join(map(str, args))} exited {code}"
    return out.getvalue()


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


def tree_fingerprints(root: Path, names: list[str]) -> dict[str, dict]:
    """Fingerprints of the PNG and PCD files among ``names`` (relative paths under ``root``)."""
    return {k: fp for k in names if (fp := fingerprint(root / k)) is not None}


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


def run_all(tmp: Path, capture: Path | None = None) -> dict:
    """Every stage into ``tmp``; the synth stage is a copy of ``capture`` where one is given (the
    session's run of the same SYNTH command line, tests/synth40.py)."""
    cap, ds, aug = tmp / "capture", tmp / "dataset", tmp / "aug"
    if capture is None:
        artuga(*SYNTH, "--out", str(cap))
    else:
        shutil.copytree(capture, cap)
    artuga(*FUSE, "--capture", str(cap), "--out", str(ds))
    fused = fused_digest(ds)
    artuga(*SPLIT, "--data", str(ds))
    split = hashlib.sha256((ds / "labels.csv").read_bytes()).hexdigest()
    artuga(*AUGMENT, "--data", str(ds), "--out", str(aug))
    make_model(tmp / "tiny.pt")
    artuga("predict", "--model", str(tmp / "tiny.pt"), "--data", str(ds), "--split", "all",
           "--device", "cpu", "--out", str(tmp / "predictions.csv"))
    return {"synth": tree_digest(cap), "fuse": fused, "split_labels": split, "augment": fused_digest(aug),
            "predictions": pd.read_csv(tmp / "predictions.csv"), "labels": ds / "labels.csv", "root": tmp}


def eval_json(labels: Path, predictions: Path) -> dict:
    return json.loads(artuga("eval", "--labels", str(labels), "--predictions", str(predictions), "--json"))


@pytest.fixture(scope="module")
def outputs(tmp_path_factory, synth_capture_40):
    return run_all(tmp_path_factory.mktemp("golden"), synth_capture_40)


def moved_files(root: Path, got: dict[str, str], pinned: dict[str, str], prints: dict[str, dict]) -> dict[str, list]:
    """Files whose bytes differ from the pins and that are not explained by CPU float noise.

    A text file must match its sha256; a PNG or PCD whose sha256 differs must match its
    pinned fingerprint. Returns {relative path: what differs}.
    """
    out: dict[str, list] = {}
    for k in (k for k in pinned if got[k] != pinned[k]):
        out[k] = ["bytes differ"] if k not in prints else differences(fingerprint(root / k), prints[k])
    return {k: v for k, v in out.items() if v}


@pytest.mark.parametrize("stage", ["synth", "fuse", "augment"])
def test_stage_outputs_unchanged(outputs, stage):
    pinned = json.loads((GOLDEN / "digests.json").read_text())[stage]
    prints = {k.split("/", 1)[1]: v for k, v in json.loads((GOLDEN / "fingerprints.json").read_text()).items()
              if k.startswith(stage + "/")}
    got = outputs[stage]
    assert sorted(got) == sorted(pinned), f"{stage}: other files than before"
    moved = moved_files(outputs["root"] / STAGE_DIRS[stage], got, pinned, prints)
    assert not moved, f"{stage}: {len(moved)} files differ, e.g. {dict(list(moved.items())[:3])}"


def test_fingerprint_tolerates_reencoding_and_catches_changes(outputs, tmp_path):
    """The fallback passes what CPU noise does and fails what a change of behaviour does."""
    import cv2
    from artuga.datasets.pcd import read_pcd, write_pcd

    fused = outputs["root"] / "dataset" / "images" / "000000.png"
    img = cv2.imread(str(fused), cv2.IMREAD_UNCHANGED)
    pin = fingerprint(fused)

    def png_diff(a: np.ndarray, **kw) -> list[str]:
        p = tmp_path / "x.png"
        cv2.imwrite(str(p), a, [cv2.IMWRITE_PNG_COMPRESSION, kw.get("level", 3)])
        return differences(fingerprint(p), pin)

    assert png_diff(img, level=9) == []  # other bytes, same pixels
    noise = img.copy()
    noise[::9, ::7, 0] ^= 1  # one level on one pixel in 63: far more than the kernels' noise
    assert png_diff(noise) == []
    salt = img.copy()
    salt[20, 30] = np.where(salt[20, 30] < 128, 255, 0)  # one salt-and-pepper pixel
    assert png_diff(salt)
    assert png_diff(img[:, ::-1].copy())
    assert png_diff(cv2.add(img, np.full_like(img, 1)))
    assert png_diff(img[..., ::-1].copy())  # channels swapped

    cloud = outputs["root"] / "capture" / "lidar" / "000000.pcd"
    xyz, intensity = read_pcd(cloud)
    pin = fingerprint(cloud)

    def pcd_diff(x: np.ndarray, i: np.ndarray) -> list[str]:
        p = tmp_path / "x.pcd"
        write_pcd(p, x, i)
        return differences(fingerprint(p), pin)

    assert pcd_diff(xyz, intensity) == []
    ulp = xyz.astype(np.float32)
    ulp = np.nextafter(ulp, np.float32(np.inf))  # every coordinate one float32 ulp up
    assert pcd_diff(ulp, intensity) == []
    moved = xyz.copy()
    moved[1000:1100, 2] += 0.05  # 100 consecutive returns 5 cm higher
    assert pcd_diff(moved, intensity)
    assert pcd_diff(xyz[:-1], intensity[:-1])  # one point fewer
    assert pcd_diff(xyz, intensity * 1.01)
    assert pcd_diff(xyz[::-1].copy(), intensity)  # same set, other scan order


def test_split_unchanged(outputs):
    assert outputs["split_labels"] == json.loads((GOLDEN / "digests.json").read_text())["split_labels"]


def test_predictions_within_cpu_noise(outputs):
    pinned = pd.read_csv(GOLDEN / "predictions.csv")
    got = outputs["predictions"]
    assert list(got["image"]) == list(pinned["image"])
    # boxes within 1e-3 px of 64: a fused pixel one level off on another CPU (OpenCV without its
    # AVX2 kernels) moved one box by 1.2e-4 px; a change of the inference path moves them far more
    cols = ["xmin", "ymin", "xmax", "ymax"]
    np.testing.assert_allclose(got[cols].to_numpy(), pinned[cols].to_numpy(), rtol=0, atol=1e-3)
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
        prints = {stage: tree_fingerprints(res["root"] / d, sorted(res[stage])) for stage, d in STAGE_DIRS.items()}
        (GOLDEN / "fingerprints.json").write_text("{\n" + ",\n".join(  # one line per file: readable diffs
            f'"{stage}/{k}": {json.dumps(fp, separators=(",", ":"))}' for stage in STAGE_DIRS
            for k, fp in prints[stage].items()) + "\n}\n")
        res["predictions"].to_csv(GOLDEN / "predictions.csv", index=False, float_format="%.9g")
        (GOLDEN / "eval.json").write_text(json.dumps(eval_json(res["labels"], GOLDEN / "predictions.csv"),
                                                     indent=1) + "\n")
    print("wrote", GOLDEN)
