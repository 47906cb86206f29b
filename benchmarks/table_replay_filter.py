"""The replay-filter section of benchmarks/README.md (bench_replay_filter.py's result), for table_sections.py."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from table_format import Result, num, pct, table  # noqa: E402


def replay_filter_body(r: Result) -> str:
    """One row per miss rate and filter setting: rows with a state, the state's error, action agreement."""
    rows = []
    for e in r["rows"]:
        for label, key in ((f"filter, bridge {r['bridge']}", "filter"), ("no filter", "no_filter")):
            f = e[key]
            o, p = f["observed"], f["predicted"]
            rows.append([pct(e["miss"], 0), label, f["rows"], pct(f["with_state"]),
                         f"{num(o['mean_error_m'], 3)} / {num(o['p95_error_m'], 3)}",
                         f"{p['rows']}: {num(p['mean_error_m'], 3)} / {num(p['p95_error_m'], 3)}"
                         if p["rows"] else "", pct(f["action_agreement"])])
    return (f"{r['flights']} simulated flights (`land train` defaults, seed 0; RTK-like state, no wind) from "
            f"{r['start_z_m'][0]:g}-{r['start_z_m'][1]:g} m, one detections.csv row per decision: the true "
            f"position's pixel with {r['pixel_noise_px']:g} px noise, the altitude with "
            f"{r['altimeter_noise_m']:g} m noise, each detection dropped with the miss rate. Errors are "
            "horizontal, of the row's state against the true position (mean / p95, m); action agreement is "
            "over the rows with a state.\n\n"
            + table(["miss", "replay", "rows", "rows with a state", "observed error (m)",
                     "predicted rows: error (m)", "action agreement"], rows))


def replay_filter_head(r: Result) -> str:
    e = max(r["rows"], key=lambda row: row["miss"])
    return (f"at {100 * e['miss']:.0f} % missed detections, {100 * e['filter']['with_state']:.0f} % of the rows "
            f"have a state with the filter, {100 * e['no_filter']['with_state']:.0f} % without")
