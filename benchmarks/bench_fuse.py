"""Benchmark: `artuga fuse` frames per second with --workers 1 and 2.

    .venv/bin/python benchmarks/bench_fuse.py --capture CAPTURE [--repeat 1]
    .venv/bin/python benchmarks/bench_fuse.py --frames 48          # synthesises a capture first

Each run fuses the whole capture into a fresh temporary folder (no resume), once per worker
count, in the same process session, and reports wall-clock frames/s and the speed-up.
Writes benchmarks/results/fuse.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from machine import machine_info  # noqa: E402


def artuga(*args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("artuga")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, check=False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--capture", type=Path, help="an existing capture folder (docs/formats.md#capture)")
    ap.add_argument("--frames", type=int, default=48, help="frames to synthesise when --capture is not given")
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "fuse.json")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="bench_fuse."))
    try:
        capture = args.capture
        if capture is None:
            capture = tmp / "capture"
            r = artuga("synth", "--out", str(capture), "--frames", str(args.frames), "--seed", "0", "--workers", "2")
            if r.returncode:
                sys.exit(f"synth failed: {r.stderr.strip()}")
        frames = sum(1 for _ in (capture / "visual").glob("*.png"))
        results = {"capture": str(capture), "frames": frames, "size": 160, "runs": {},
                   "cpu_count": os.cpu_count(), "python": platform.python_version(), "machine": machine_info()}
        for w in (int(v) for v in args.workers.split(",")):
            times = []
            for k in range(args.repeat):
                out = tmp / f"ds_w{w}_{k}"
                t0 = time.perf_counter()
                r = artuga("fuse", "--capture", str(capture), "--out", str(out), "--workers", str(w), "--json")
                dt = time.perf_counter() - t0
                if r.returncode:
                    sys.exit(f"fuse failed: {r.stderr.strip()}")
                report = json.loads(r.stdout)
                times.append({"wall_s": dt, "in_process_s": report["seconds"], "fused": report["fused"]})
                shutil.rmtree(out)
            best = min(times, key=lambda t: t["wall_s"])
            results["runs"][str(w)] = {"wall_s": round(best["wall_s"], 3),
                                       "fps": round(best["fused"] / best["in_process_s"], 2),
                                       "fps_including_startup": round(best["fused"] / best["wall_s"], 2)}
        base = results["runs"].get("1")
        for w, r in results["runs"].items():
            if base:
                r["speedup"] = round(r["fps"] / base["fps"], 2)
            print(f"workers {w}: {r['fps']:.1f} frames/s ({r['fps_including_startup']:.1f} with start-up), "
                  f"{r['wall_s']:.1f} s for {frames} frames" + (f", x{r['speedup']}" if base else ""))
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.out}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
