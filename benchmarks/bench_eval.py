"""Benchmark: `artuga eval --labels --predictions --json` vs the same AP through pycocotools.

Generates (seeded) 10,000 images, ~15 % negatives, 0-3 predictions each, writes
labels.csv and predictions.csv, then times as whole subprocesses, interleaved:

- ours: ``python -m artuga eval --labels labels.csv --predictions predictions.csv --json``
  (reads and validates both CSVs, computes every docs/metrics.md metric);
- pycocotools: a script that reads the same two CSVs with pandas, converts them to
  COCO dicts (images numbered in labels order, area = w*h), runs
  COCOeval(bbox).evaluate/accumulate/summarize and prints AP50 and AP50:95.

Prints the median wall time of each, the speedup, checks the AP values agree to
1e-6, and writes benchmarks/results/eval.json. It also times the COCO mode
(``artuga eval --coco-gt gt.json --coco-dt dt.json --json`` vs pycocotools' own
COCO()/loadRes()/COCOeval on the same data written as COCO JSON, all 12 stats
checked to 1e-10).

    .venv/bin/python benchmarks/bench_eval.py [--images 10000] [--repeats 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
sys.path.insert(0, str(TESTS))
from coco_oracle import to_coco  # noqa: E402  (the documented conversion, shared with the tests)

RESULTS = ROOT / "benchmarks" / "results" / "eval.json"
_CPU: list[float] = []  # CPU seconds (user + sys) of each timed child, in call order

PYCOCO_SCRIPT = r'''
import contextlib, io, json, sys
import pandas as pd
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

sys.path.insert(0, sys.argv[3])  # tests/: the documented conversion, shared with the tests
from coco_oracle import to_coco

gt, dts = to_coco(pd.read_csv(sys.argv[1], dtype={"image": str}), pd.read_csv(sys.argv[2], dtype={"image": str}))
with contextlib.redirect_stdout(io.StringIO()):
    coco = COCO()
    coco.dataset = gt
    coco.createIndex()
    res = coco.loadRes(dts)
    ev = COCOeval(coco, res, "bbox")
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
print(json.dumps({"ap50": float(ev.stats[1]), "ap50_95": float(ev.stats[0])}))
'''

# COCO mode: the same data as COCO files, read by pycocotools itself.
PYCOCO_JSON_SCRIPT = r'''
import contextlib, io, json, sys
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

with contextlib.redirect_stdout(io.StringIO()):
    coco = COCO(sys.argv[1])
    res = coco.loadRes(sys.argv[2])
    ev = COCOeval(coco, res, "bbox")
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
keys = ["AP", "AP50", "AP75", "APs", "APm", "APl", "AR1", "AR10", "AR100", "ARs", "ARm", "ARl"]
print(json.dumps(dict(zip(keys, map(float, ev.stats)))))
'''


def write_coco(folder: Path, lp: Path, pp: Path) -> tuple[Path, Path]:
    """The documented conversion (images 1.. in labels order, area = w*h) as gt.json / dt.json."""
    gt, dts = to_coco(pd.read_csv(lp, dtype={"image": str}), pd.read_csv(pp, dtype={"image": str}))
    (folder / "gt.json").write_text(json.dumps(gt))
    (folder / "dt.json").write_text(json.dumps(dts))
    return folder / "gt.json", folder / "dt.json"


def make_data(folder: Path, n_images: int, seed: int) -> tuple[Path, Path, int]:
    """Seeded labels.csv (15 % negatives) and predictions.csv (0-3 per image, near and far boxes)."""
    rng = np.random.default_rng(seed)
    pos = rng.random(n_images) >= 0.15
    x, y = rng.uniform(0, 120, n_images), rng.uniform(0, 120, n_images)
    w, h = rng.uniform(8, 40, n_images), rng.uniform(8, 40, n_images)
    names = np.array([f"images/{i:06d}.png" for i in range(n_images)])
    labels = pd.DataFrame({"image": names,
                           "xmin": np.where(pos, x, np.nan), "ymin": np.where(pos, y, np.nan),
                           "xmax": np.where(pos, x + w, np.nan), "ymax": np.where(pos, y + h, np.nan),
                           "objectness": pos.astype(int)})
    k = rng.integers(0, 4, n_images)
    im = np.repeat(np.arange(n_images), k)
    jitter = rng.normal(0, 4, (len(im), 4))
    far = rng.random(len(im)) < 0.3
    px = np.where(far, rng.uniform(0, 150, len(im)), x[im] + jitter[:, 0])
    py = np.where(far, rng.uniform(0, 150, len(im)), y[im] + jitter[:, 1])
    pw = np.maximum(w[im] + jitter[:, 2], 1.0)
    ph = np.maximum(h[im] + jitter[:, 3], 1.0)
    score = np.round(np.clip(np.where(pos[im] & ~far, 0.6, 0.3) + rng.normal(0, 0.2, len(im)), 0, 1), 4)
    preds = pd.DataFrame({"image": names[im], "score": score, "xmin": px, "ymin": py,
                          "xmax": px + pw, "ymax": py + ph})
    lp, pp = folder / "labels.csv", folder / "predictions.csv"
    labels.to_csv(lp, index=False, float_format="%.4f")
    preds.to_csv(pp, index=False, float_format="%.4f")
    return lp, pp, len(preds)


def timed(cmd: list[str]) -> tuple[float, dict]:
    """Run ``cmd``; (wall seconds, its last stdout line as JSON); CPU time goes to _CPU."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=ROOT,
                          env={**os.environ, "PYTHONHASHSEED": "0"})
    elapsed = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    _CPU.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"command failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stderr}")
    return elapsed, json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--images", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        lp, pp, n_preds = make_data(folder, args.images, args.seed)
        script = folder / "pycoco_eval.py"
        script.write_text(PYCOCO_SCRIPT)
        ours_cmd = [sys.executable, "-m", "artuga", "eval", "--labels", str(lp), "--predictions", str(pp),
                    "--json"]
        ref_cmd = [sys.executable, str(script), str(lp), str(pp), str(TESTS)]
        gp, dp = write_coco(folder, lp, pp)
        json_script = folder / "pycoco_json.py"
        json_script.write_text(PYCOCO_JSON_SCRIPT)
        coco_cmd = [sys.executable, "-m", "artuga", "eval", "--coco-gt", str(gp), "--coco-dt", str(dp), "--json"]
        coco_ref_cmd = [sys.executable, str(json_script), str(gp), str(dp)]
        ours_t, ref_t, ours_cpu, ref_cpu = [], [], [], []
        coco_t, coco_ref_t = [], []
        ours = ref = coco = coco_ref = {}
        for _ in range(args.repeats):  # interleaved, so load changes hit both
            t, ours = timed(ours_cmd)
            ours_t.append(t)
            ours_cpu.append(_CPU[-1])
            t, ref = timed(ref_cmd)
            ref_t.append(t)
            ref_cpu.append(_CPU[-1])
            t, coco = timed(coco_cmd)
            coco_t.append(t)
            t, coco_ref = timed(coco_ref_cmd)
            coco_ref_t.append(t)
    coco_diff = max(abs(coco[k] - coco_ref[k]) for k in coco_ref)
    d50 = abs(ours["ap50"] - ref["ap50"])
    d5095 = abs(ours["ap50_95"] - ref["ap50_95"])
    result = {
        "benchmark": "artuga eval --labels --predictions --json vs pycocotools COCOeval (whole processes)",
        "images": args.images, "predictions": n_preds, "seed": args.seed, "repeats": args.repeats,
        "artuga_s": statistics.median(ours_t), "pycocotools_s": statistics.median(ref_t),
        "artuga_runs_s": ours_t, "pycocotools_runs_s": ref_t,
        "speedup": statistics.median(ref_t) / statistics.median(ours_t),
        "artuga_cpu_s": statistics.median(ours_cpu), "pycocotools_cpu_s": statistics.median(ref_cpu),
        "cpu_speedup": statistics.median(ref_cpu) / statistics.median(ours_cpu),
        "ap50": ours["ap50"], "ap50_95": ours["ap50_95"],
        "pycocotools_ap50": ref["ap50"], "pycocotools_ap50_95": ref["ap50_95"],
        "max_abs_ap_difference": max(d50, d5095), "ap_agree_1e-6": max(d50, d5095) <= 1e-6,
        "coco_mode": {
            "benchmark": "artuga eval --coco-gt --coco-dt --json vs pycocotools COCO()/loadRes/COCOeval "
                         "on the same data as COCO JSON (whole processes)",
            "artuga_s": statistics.median(coco_t), "pycocotools_s": statistics.median(coco_ref_t),
            "artuga_runs_s": coco_t, "pycocotools_runs_s": coco_ref_t,
            "speedup": statistics.median(coco_ref_t) / statistics.median(coco_t),
            "max_abs_stat_difference": coco_diff, "stats": coco,
        },
        "python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
        "note": "wall-clock medians of interleaved runs on a shared machine; rerun for clean figures",
    }
    print(f"{args.images} images, {n_preds} predictions (seed {args.seed}), median of {args.repeats}:")
    print(f"  artuga eval (whole process) : {result['artuga_s']:.3f} s   "
          f"runs {[round(t, 3) for t in ours_t]}")
    print(f"  pycocotools (whole process) : {result['pycocotools_s']:.3f} s   "
          f"runs {[round(t, 3) for t in ref_t]}")
    print(f"  speedup                     : {result['speedup']:.1f}x (wall), "
          f"{result['cpu_speedup']:.1f}x (CPU: {result['artuga_cpu_s']:.3f} s vs {result['pycocotools_cpu_s']:.3f} s)")
    print(f"  AP50    {ours['ap50']:.12f} vs {ref['ap50']:.12f}")
    print(f"  AP50:95 {ours['ap50_95']:.12f} vs {ref['ap50_95']:.12f}")
    print(f"  max |AP difference|         : {result['max_abs_ap_difference']:.2e}")
    cm = result["coco_mode"]
    print(f"COCO mode (same data as gt.json/dt.json): artuga {cm['artuga_s']:.3f} s, pycocotools "
          f"{cm['pycocotools_s']:.3f} s, speedup {cm['speedup']:.1f}x, "
          f"max |stat difference| {coco_diff:.2e} over the 12 stats")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(ROOT))
    from artuga.core.io import write_text_atomic

    write_text_atomic(args.out, json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.out}")
    if not result["ap_agree_1e-6"]:
        raise SystemExit("AP values differ from pycocotools by more than 1e-6")
    if coco_diff > 1e-10:
        raise SystemExit("COCO-mode stats differ from pycocotools by more than 1e-10")


if __name__ == "__main__":
    main()
