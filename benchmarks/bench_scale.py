"""Benchmark: what `--executor ray` costs against local workers, and a fleet ingest against one command a bag.

    .venv/bin/python benchmarks/bench_scale.py              # 24 frames fused and augmented, 10 recordings
    .venv/bin/python benchmarks/bench_scale.py --quick      # 8 frames, 3 recordings: a check that it runs

fuse and augment run as whole commands (`artuga ... --json`, each in its own process) with
``--executor local`` and ``--executor ray`` at 1 and 2 workers; with Ray each command starts its own
local cluster of W CPUs (no ``--ray-address``) when its first pool opens, so the cluster's start-up
is in both figures: frames/s over the command's wall time (Python start-up included) and over the
command's own seconds (its --json ``seconds``: from reading the input to the last file). The ratio is Ray's
frames/s over local's at the same workers (below 1: Ray is slower). With ``--workers 1`` local runs the
frames in the command's own process (no pool) and Ray runs them as tasks on its 1-CPU cluster, so the
Ray row at 1 worker is Ray's cost over no pool at all.

Ingest: ``--recordings`` small ROS 1 bags (six 320x240 synth frames each, rosbags' writers, as the
ingest tests write them), ingested as one ``artuga ingest --bags-from`` command (local, 2 workers)
and as one ``artuga ingest --bag`` command per bag, one after the other. Writes
benchmarks/results/scale.json.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / "tests"))
from ingest_bags import LIDAR_TOPIC, THERMAL_TOPIC, VISUAL_TOPIC, BagSpec, write_capture_bag  # noqa: E402
from machine import machine_info, write_result  # noqa: E402

ARTUGA = [sys.executable, "-m", "artuga"]
TOPICS = ["--visual-topic", VISUAL_TOPIC, "--thermal-topic", THERMAL_TOPIC, "--lidar-topic", LIDAR_TOPIC]
SETTINGS = [("local", 1), ("local", 2), ("ray", 1), ("ray", 2)]


def command(args: list[str]) -> tuple[float, dict]:
    """Run ``artuga ARGS --json --quiet``; (wall seconds, its JSON)."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    t0 = time.perf_counter()
    done = subprocess.run([*ARTUGA, *args, "--json", "--quiet"], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if done.returncode:
        sys.exit(f"artuga {' '.join(args)} failed: {done.stderr.strip()[-2000:]}")
    return wall, json.loads(done.stdout)


def executor_rows(name: str, frames: int, make: Callable[[str, int], tuple[float, dict]]) -> list[dict]:
    rows = []
    for executor, workers in SETTINGS:
        wall, out = make(executor, workers)
        seconds = float(out["seconds"])
        rows.append({"command": name, "executor": executor, "workers": workers, "frames": frames,
                     "wall_s": round(wall, 2), "seconds": round(seconds, 2),
                     "fps_wall": round(frames / wall, 2), "fps_own": round(frames / seconds, 2),
                     "pool": workers > 1 or executor == "ray"})
        print(f"{name} {executor} x{workers}: {wall:.1f} s wall, {seconds:.1f} s own", flush=True)
    local = {r["workers"]: r for r in rows if r["executor"] == "local"}
    for r in rows:
        ref = local[r["workers"]]
        r["ray_over_local_wall"] = round(r["fps_wall"] / ref["fps_wall"], 3) if r["executor"] == "ray" else None
        r["ray_over_local_own"] = round(r["fps_own"] / ref["fps_own"], 3) if r["executor"] == "ray" else None
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--recordings", type=int, default=10)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    frames, recordings = (8, 3) if args.quick else (args.frames, args.recordings)
    tmp = Path(tempfile.mkdtemp(prefix="bench_scale_"))
    try:
        cap = tmp / "capture"
        command(["synth", "--frames", str(frames), "--image-size", "320x240", "--seed", "0", "--workers", "2",
                 "--out", str(cap)])
        command(["fuse", "--capture", str(cap), "--out", str(tmp / "ref"), "--image-size", "64", "--workers", "2"])
        command(["split", "--data", str(tmp / "ref"), "--seed", "0"])

        def fuse(executor: str, workers: int) -> tuple[float, dict]:
            out = tmp / f"fused_{executor}_{workers}"
            return command(["fuse", "--capture", str(cap), "--out", str(out), "--image-size", "64", "--workers",
                            str(workers), "--executor", executor])

        def augment(executor: str, workers: int) -> tuple[float, dict]:
            out = tmp / f"aug_{executor}_{workers}"
            return command(["augment", "--data", str(tmp / "ref"), "--out", str(out), "--copies", "2", "--fog",
                            "10-90", "--seed", "1", "--workers", str(workers), "--executor", executor])

        rows = executor_rows("fuse", frames, fuse)
        n_aug = len((tmp / "ref" / "labels.csv").read_text().splitlines()) - 1
        rows += executor_rows("augment", n_aug, augment)

        small = tmp / "small"
        command(["synth", "--frames", "6", "--image-size", "320x240", "--seed", "2", "--workers", "1",
                 "--out", str(small)])
        bags = tmp / "bags"
        bags.mkdir()
        for i in range(recordings):
            write_capture_bag(small, bags / f"flight_{i:02d}.bag", BagSpec(storage="ros1", seed=i))
        fleet_wall, fleet = command(["ingest", "--bags-from", str(bags), *TOPICS, "--workers", "2", "--out",
                                     str(tmp / "fleet")])
        print(f"ingest --bags-from ({recordings} recordings): {fleet_wall:.1f} s", flush=True)
        t0 = time.perf_counter()
        for i, bag in enumerate(sorted(bags.iterdir())):
            command(["ingest", "--bag", str(bag), *TOPICS, "--out", str(tmp / f"one_{i:02d}")])
        separate_wall = time.perf_counter() - t0
        print(f"{recordings} separate ingest commands: {separate_wall:.1f} s", flush=True)
        ingest = {"recordings": recordings, "frames": int(fleet["frames"]), "fleet_workers": 2,
                  "fleet_wall_s": round(fleet_wall, 2), "separate_wall_s": round(separate_wall, 2),
                  "speedup": round(separate_wall / fleet_wall, 2)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    import ray

    result = {"machine": machine_info(), "ray_version": ray.__version__, "quick": bool(args.quick),
              "conditions": "one job at a time on this machine (its load at the start is in machine); each Ray "
                            "command starts its own local cluster", "runs": rows, "ingest": ingest}
    print(write_result("scale", result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
