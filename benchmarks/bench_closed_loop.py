"""The closed loop under sensor failure and weather (docs/lander.md#conditions-in-the-loop).

    python benchmarks/bench_closed_loop.py --detector best.pt [--detector other.pt] [--flights 100,30,30]
        [--start-z 3-8] [--conditions all] [--bridge 3] [--max-decisions N] [--policy lander.pt]
        [--jobs 2] [--threads 1] [--out closed_loop] [--resume]

For each checkpoint and each condition (Table II's seven sensor-failure rows, Table III's ten
weather rows, and Night), a number of landings with the detector in the loop (`land sim --detector
--condition`), from starts at --start-z metres with the pad in view, no wind, once with the state
filter and once without it: success rate, mean and p95 landing deviation, flights lost, the share
of bridged decisions and the frame TPR. Every row flies the same starts and seeds (TEST_SEED), so
only the condition and the filter differ. The policy is `artuga land train`'s defaults (seed 0)
unless --policy names one.

``--flights``: one count for every checkpoint, or one per checkpoint (the issue's 100,30,30).
``--jobs N``: N worker processes, each flying whole (checkpoint, condition, filter) cells with
one torch thread; the figures do not depend on N (each flight's generators come from its seeds).
The result file is rewritten after every finished cell; ``--resume`` keeps the cells of an
existing result file that was made with the same settings, so a long run can be done in parts.
Writes benchmarks/results/<out>.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, wait
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import RESULTS, machine_info, write_result  # noqa: E402

TEST_SEED = 20261215  # flights and starts: a seed no development run used
SETTINGS = ("test_seed", "start_z_m", "bridge", "max_decisions", "policy")  # what --resume checks
FILTERS = ("filter", "no_filter")


def default_policy():
    from artuga.model.lander.dqn import DQNOptions, train
    from artuga.model.lander.policy import Policy
    from artuga.model.lander_options import EnvOptions

    env, opts = EnvOptions(), DQNOptions(seed=0)
    return Policy(train(env, opts).q, env, opts)


def view_starts(calib, flights: int, z_range: tuple[float, float]) -> np.ndarray:
    """(flights, 3) starts with the pad in view, the same for every checkpoint and row."""
    from artuga.model.lander.perception import sample_view_starts

    cam = calib.visual
    return sample_view_starts(flights, np.random.default_rng([TEST_SEED, 2**31 - 1]), z_range, cam.K,
                              cam.width, cam.height)


_WORKER: dict[str, Any] = {}  # per worker process: the policy and one observer per checkpoint


def _init_worker(policy_path: str, threads: int) -> None:
    import torch
    from artuga.model.lander.policy import load_policy

    torch.set_num_threads(threads)
    _WORKER.update(policy=load_policy(policy_path), observers={})


def fly_cell(checkpoint: str, condition: str, use_filter: bool, flights: int, z_range: tuple[float, float],
             bridge: int, max_decisions: int | None) -> tuple[str, str, str, dict, float]:
    """One cell: ``flights`` flights of one checkpoint under one condition, with or without the filter."""
    from artuga.model.lander.closed_loop import fly_conditions
    from artuga.model.lander.conditions import find_condition
    from artuga.model.lander.flight import FlightOptions
    from artuga.model.lander.perception import PerceptionObserver
    from artuga.model.lander.tracker import FilterOptions

    observers = _WORKER["observers"]
    if checkpoint not in observers:
        observers[checkpoint] = PerceptionObserver(checkpoint)
    observer = observers[checkpoint]
    t0 = time.perf_counter()
    starts = view_starts(observer.calib, flights, z_range)
    row = fly_conditions(_WORKER["policy"], observer, [find_condition(condition)], flights,
                         FlightOptions(max_decisions=max_decisions), TEST_SEED, starts,
                         FilterOptions(bridge=bridge) if use_filter else None)[0]
    return checkpoint, condition, FILTERS[0] if use_filter else FILTERS[1], row, time.perf_counter() - t0


def _previous(out: str, settings: dict[str, Any]) -> dict[tuple[str, str, str], dict]:
    """The finished cells of results/OUT.json when it was made with ``settings`` ({} otherwise)."""
    path = RESULTS / f"{out}.json"
    if not path.is_file():
        return {}
    old = json.loads(path.read_text())
    if any(old.get(k) != v for k, v in settings.items()):
        print(f"--resume: {path} was made with other settings; starting over", flush=True)
        return {}
    cells = {}
    for d in old.get("detectors", []):
        for e in d["rows"]:
            for f in FILTERS:
                if e.get(f) is not None:
                    cells[(d["checkpoint"], e["condition"], f)] = {"row": e[f], "seconds": e.get(f"{f}_s") or 0.0,
                                                                   "flights": d.get("flights")}
    return cells


def assemble(result: dict[str, Any], cells: dict, checkpoints: list[str], flights: list[int],
             labels: list[str]) -> dict[str, Any]:
    """The result with one entry per checkpoint and condition, in order, from the finished cells."""
    detectors = []
    for ckpt, n in zip(checkpoints, flights, strict=True):
        rows = []
        for label in labels:
            got = {f: cells.get((ckpt, label, f)) for f in FILTERS}
            if all(v is None for v in got.values()):
                continue
            entry: dict[str, Any] = {"condition": label}
            for f in FILTERS:
                entry[f] = got[f]["row"] if got[f] else None
                entry[f"{f}_s"] = round(got[f]["seconds"], 1) if got[f] else None
            entry["seconds"] = round(sum(v["seconds"] for v in got.values() if v), 1)
            rows.append(entry)
        detectors.append({"checkpoint": ckpt, "flights": n, "rows": rows})
    return {**result, "detectors": detectors}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--detector", type=Path, action="append", required=True, help="ViTAL checkpoint (repeatable)")
    ap.add_argument("--policy", type=Path, default=None, help="lander policy (default: train the defaults, seed 0)")
    ap.add_argument("--flights", default="3", help="flights per condition and filter setting: N, or N1,N2,... "
                    "one per --detector")
    ap.add_argument("--start-z", default="3-8", help="start altitudes A-B (m), the pad in view")
    ap.add_argument("--conditions", default="all", help="ablation, weather or all (with Night)")
    ap.add_argument("--bridge", type=int, default=3, help="the filter's bound on bridged decisions")
    ap.add_argument("--max-decisions", type=int, default=None, help="end a flight after N decisions (timeout)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (each flies whole cells)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per worker (1 is fastest here)")
    ap.add_argument("--out", default="closed_loop", help="results name (benchmarks/results/NAME.json)")
    ap.add_argument("--resume", action="store_true", help="keep the finished cells of results/NAME.json")
    ap.add_argument("--note", default=None, help="a line stored with the result (e.g. 'small run')")
    args = ap.parse_args()
    import torch
    from artuga.core.workers import worker_pool
    from artuga.model.lander.conditions import condition_group
    from artuga.model.lander.policy import save_policy

    checkpoints = [str(c) for c in args.detector]
    flights = [int(v) for v in args.flights.split(",")]
    if len(flights) == 1:
        flights *= len(checkpoints)
    if len(flights) != len(checkpoints):
        ap.error(f"--flights gives {len(flights)} counts for {len(checkpoints)} checkpoints")
    lo, hi = (float(v) for v in args.start_z.split("-"))
    labels = [row.label for row in condition_group(args.conditions)]
    result: dict[str, Any] = {"machine": machine_info(), "test_seed": TEST_SEED, "flights": flights,
                              "start_z_m": [lo, hi], "bridge": args.bridge, "max_decisions": args.max_decisions,
                              "policy": str(args.policy) if args.policy is not None else
                              "land train defaults, seed 0", "jobs": args.jobs, "threads": args.threads,
                              "note": args.note}
    cells = _previous(args.out, {k: result[k] for k in SETTINGS}) if args.resume else {}
    cells = {k: v for k, v in cells.items() if k[0] in checkpoints
             and v["flights"] == flights[checkpoints.index(k[0])]}  # a kept cell flew as many flights
    todo = [(c, label, f == FILTERS[0], n) for c, n in zip(checkpoints, flights, strict=True) for label in labels
            for f in FILTERS if (c, label, f) not in cells]
    print(f"{len(todo)} cells to fly ({len(cells)} kept)", flush=True)
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        policy_path = args.policy
        if policy_path is None:
            torch.set_num_threads(args.threads)  # the DQN trains fastest on one thread (docs/lander.md)
            policy_path = Path(tmp) / "lander.pt"
            save_policy(policy_path, default_policy())
        # artuga's pool: its workers die with this process (kill -9 included) and are killed on an error
        with worker_pool(max(1, args.jobs), _init_worker, (str(policy_path), args.threads), start_method="spawn",
                         single_threaded=args.threads == 1) as pool:
            pending = {pool.submit(fly_cell, c, label, f, n, (lo, hi), args.bridge, args.max_decisions)
                       for c, label, f, n in todo}
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    ckpt, label, f, row, seconds = fut.result()
                    cells[(ckpt, label, f)] = {"row": row, "seconds": seconds,
                                               "flights": flights[checkpoints.index(ckpt)]}
                    print(f"{Path(ckpt).name} {label} {f}: {row} ({seconds:.0f} s)", flush=True)
                write_result(args.out, {**assemble(result, cells, checkpoints, flights, labels),
                                        "seconds": round(time.time() - t0, 1), "complete": not pending})
    print("wrote", RESULTS / f"{args.out}.json")


if __name__ == "__main__":
    main()
