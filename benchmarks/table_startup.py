"""The section of benchmarks/README.md for results/cli_startup.json (bench_cli_startup.py): how long
`artuga --help` and `artuga --version` take in a fresh process. Every figure is read from the result."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from table_format import Result, num, table  # noqa: E402


def startup_body(r: Result) -> str:
    rows = [[f"`{x['command']}`", x["runs"], num(x["median_s"], 3), num(x["min_s"], 3), num(x["max_s"], 3),
             num(x["cpu_median_s"], 3)] for x in r["runs"]]
    out = table(["command", "runs", "median (s)", "min (s)", "max (s)", "CPU, median (s)"], rows)
    verdict = "meets" if r["meets_target"] else "misses"
    return out + (f"\nEach run a fresh process, after one warm-up run; the median `artuga --help` {verdict} the "
                  f"{r['target_s']} s target. Conditions: {r['conditions']}.\n")


def startup_head(r: Result) -> str:
    row = {x["command"]: x for x in r["runs"]}
    return (f"`artuga --help` {row['artuga --help']['median_s']:.2f} s median "
            f"(`python -c pass` {row['python -c pass']['median_s']:.2f} s)")
