"""The paper's Table I on synthetic data: GIoU vs DIoU vs CIoU box loss, tiny preset.

    python benchmarks/bench_losses.py [--work DIR] [--epochs E] [--threads 1]

Needs the prepared folders of bench_train_recipe.py in --work (augmented/, heldout/). Trains
`artuga train --preset tiny --loss giou|diou|ciou [--epochs E]` into run_tiny_<loss>_e<E>
(runs that already have E epochs in last.pt are reused; without --epochs, the CIoU run of
bench_train_recipe.py, run_tiny, is reused), predicts the held-out capture with each best.pt
and evaluates it. Writes benchmarks/results/model_losses.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def artuga(*args: object, capture: bool = False) -> str:
    cmd = [sys.executable, "-m", "artuga", *map(str, args)]
    print("+", " ".join(cmd[2:]), flush=True)
    return subprocess.run(cmd, check=True, capture_output=capture, text=True).stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=ROOT / "benchmarks" / "work" / "train_recipe")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--epochs", type=int, default=None)
    args = ap.parse_args()
    w = args.work
    rows = []
    for loss in ("giou", "diou", "ciou"):
        if args.epochs is None:
            run = w / ("run_tiny" if loss == "ciou" else f"run_tiny_{loss}")
        else:
            run = w / f"run_tiny_{loss}_e{args.epochs}"
        done = (run / "results.csv").is_file() and (
            args.epochs is None or len(pd.read_csv(run / "results.csv")) >= args.epochs
        )
        if not done:
            extra = ["--threads", args.threads] if args.threads else []
            extra += ["--epochs", args.epochs] if args.epochs else []
            if run.exists():
                extra.append("--resume")
            artuga("train", "--data", w / "augmented", "--preset", "tiny", "--loss", loss, "--out", run, *extra)
        pred = w / f"heldout_pred_{loss}.csv"
        artuga("predict", "--model", run / "best.pt", "--data", w / "heldout", "--out", pred)
        m = json.loads(
            artuga("eval", "--labels", w / "heldout" / "labels.csv", "--predictions", pred, "--json", capture=True)
        )
        hist = pd.read_csv(run / "results.csv")
        if args.epochs is not None:
            hist = hist[hist["epoch"] <= args.epochs]
        best = hist.loc[hist["val_loss"].idxmin()]
        rows.append(
            {
                "loss": loss,
                "heldout_ap50": m["ap50"],
                "heldout_ap50_95": m["ap50_95"],
                "heldout_tpr": m["tpr"],
                "heldout_f1": m["f1"],
                "heldout_acc_box": m["acc_box"],
                "best_epoch": int(best["epoch"]),
                "val_ap50": float(best["ap50"]),
                "val_ap50_95": float(best["ap50_95"]),
                "train_seconds": round(float(hist["seconds"].sum()), 1),
            }
        )
    out = {
        "rows": rows,
        "paper_table_I": {"giou": [0.852, 0.389], "diou": [0.907, 0.441], "ciou": [0.896, 0.453]},
        "note": "one seed each; tiny preset, 8 epochs; shared 2-core CPU (timings noisy)",
    }
    path = ROOT / "benchmarks" / "results" / "model_losses.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    for r in rows:
        print(
            f"{r['loss']:5} held-out AP50 {r['heldout_ap50']:.3f}  AP50:95 {r['heldout_ap50_95']:.3f}  "
            f"TPR {r['heldout_tpr']:.3f}  ({r['train_seconds']:.0f} s)"
        )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
