"""Benchmark: how long `artuga --help` and `artuga --version` take, each in a fresh process.

    .venv/bin/python benchmarks/bench_cli_startup.py [--runs 5]

Runs ``python -c pass`` (the floor: the interpreter's own start-up), ``artuga --version`` and
``artuga --help`` (the console script beside this interpreter, output to /dev/null) ``--runs``
times each after one warm-up run, one process at a time, and records the wall seconds of each
run (median, min, max) and the median CPU seconds (user + system) of the child. The target is a
median ``artuga --help`` under 0.5 s. Writes benchmarks/results/cli_startup.json.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import machine_info, write_result  # noqa: E402

TARGET_S = 0.5  # the median wall seconds of `artuga --help`


def commands() -> dict[str, list[str]]:
    """What is timed: name -> argv."""
    artuga = str(Path(sys.executable).with_name("artuga"))
    return {"python -c pass": [sys.executable, "-c", "pass"], "artuga --version": [artuga, "--version"],
            "artuga --help": [artuga, "--help"]}


def timed(argv: list[str]) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the child) of one run of ``argv``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def measure(argv: list[str], runs: int) -> dict[str, float]:
    timed(argv)  # warm-up: the files in the page cache, as for a second command typed
    walls, cpus = zip(*(timed(argv) for _ in range(runs)), strict=True)
    return {"median_s": round(statistics.median(walls), 3), "min_s": round(min(walls), 3),
            "max_s": round(max(walls), 3), "cpu_median_s": round(statistics.median(cpus), 3)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="timed runs of each command, after one warm-up")
    ap.add_argument("--conditions", default="other jobs may share the machine (its load at the start is in "
                    "machine)", help="what else ran on the machine, for the table")
    args = ap.parse_args(argv)
    rows = []
    for name, cmd in commands().items():
        row = {"command": name, "runs": args.runs, **measure(cmd, args.runs)}
        rows.append(row)
        print(f"{name}: median {row['median_s']:.3f} s (min {row['min_s']:.3f}, max {row['max_s']:.3f}), "
              f"CPU {row['cpu_median_s']:.3f} s", flush=True)
    help_row = next(r for r in rows if r["command"] == "artuga --help")
    result = {"runs": rows, "target_s": TARGET_S, "meets_target": help_row["median_s"] < TARGET_S,
              "conditions": args.conditions, "machine": machine_info()}
    print(write_result("cli_startup", result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
