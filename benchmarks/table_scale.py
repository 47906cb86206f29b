"""The section of benchmarks/README.md for results/scale.json (bench_scale.py): Ray against local workers,
and a fleet ingest against one command a bag. Every figure is read from the result."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from table_format import Result, num, table, yes  # noqa: E402


def scale_body(r: Result) -> str:
    rows = [[x["command"], x["executor"], x["workers"], yes(x["pool"]), x["frames"], num(x["wall_s"], 1),
             num(x["seconds"], 1), num(x["fps_wall"]), num(x["fps_own"]), num(x["ray_over_local_wall"]),
             num(x["ray_over_local_own"])] for x in r["runs"]]
    out = table(["command", "executor", "workers", "pool", "frames", "wall (s)", "own (s)", "frames/s (wall)",
                 "frames/s (own)", "Ray / local (wall)", "Ray / local (own)"], rows)
    i = r["ingest"]
    out += "\n" + table(["recordings", "frames", "one --bags-from command (s)", "one command a bag (s)", "speed-up"],
                        [[i["recordings"], i["frames"], num(i["fleet_wall_s"], 1), num(i["separate_wall_s"], 1),
                          num(i["speedup"])]])
    return out + (f"\nRay {r['ray_version']}; each Ray command starts its own local cluster when its first pool "
                  f"opens (the start-up is in both times); pool: whether the frames went through a pool (local with 1 "
                  f"worker runs them in the command's own process). The fleet "
                  f"command ran {i['fleet_workers']} workers. Conditions: {r['conditions']}.\n")


def scale_head(r: Result) -> str:
    ray2 = next(x for x in r["runs"] if x["command"] == "fuse" and x["executor"] == "ray" and x["workers"] == 2)
    return (f"fuse on a Ray cluster started by the command, 2 workers: {ray2['ray_over_local_wall']:.2f}x local's "
            f"frames/s; {r['ingest']['recordings']} "
            f"recordings in one command: {r['ingest']['speedup']:.1f}x faster than one command each")
