"""`artuga bench` figures for both presets: ViTAL vs ViT-B/16, PyTorch eager vs ONNX Runtime.

    python benchmarks/bench_model.py [--runs 20]
    python benchmarks/bench_model.py --quick --out /tmp/model.json     # 2 runs each: check that it works

Writes benchmarks/results/model.json: {"paper": <artuga bench --json>, "tiny": {...}} with
parameters, GFLOPs, batch-1 latency (median after warm-up), batch-16 throughput, ONNX Runtime
latency/throughput, achieved GFLOP/s and the measured matmul peak of this machine.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from artuga.model.bench import run_bench

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import machine_info, write_result  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--batch-runs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None, help="another file than benchmarks/results/model.json")
    ap.add_argument("--quick", action="store_true", help="2 timed runs and 1 batch run, no warm-up to speak of")
    args = ap.parse_args()
    if args.quick:
        args.runs, args.batch_runs = 2, 1
    out = {
        "paper": run_bench("paper", runs=args.runs, batch_runs=args.batch_runs, threads=args.threads),
        "tiny": run_bench(
            "tiny", runs=args.runs, batch_runs=args.batch_runs, include_baseline=False, threads=args.threads
        ),
        "machine": machine_info(),
    }
    if args.out is None:
        path = write_result("model", out)
    else:
        path = args.out
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=2) + "\n")
    for preset in ("paper", "tiny"):
        for name in ("vital", "vit_b16"):
            if name in out[preset]:
                r = out[preset][name]
                print(
                    f"{preset:5} {name:8} params {r['parameters']:>11,}  GFLOPs {r['gflops']:7.3f}  "
                    f"b1 {r['latency_ms']:8.1f} ms  b16 {r['throughput_ips']:7.1f} img/s  "
                    f"ORT b1 {r.get('onnx_latency_ms', float('nan')):8.1f} ms  "
                    f"ORT b16 {r.get('onnx_throughput_ips', float('nan')):7.1f} img/s"
                )
    print(
        f"latency ViTAL/ViT-B16 (paper preset): {out['paper']['latency_ratio_vital_over_vit_b16']:.2f}; "
        f"matmul peak {out['paper']['machine']['matmul_peak_gflops_per_s']:.1f} GFLOP/s"
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
