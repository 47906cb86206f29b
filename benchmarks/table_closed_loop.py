"""The closed-loop section of benchmarks/README.md (bench_closed_loop.py's result), for table_sections.py."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from table_format import Result, num, pct, table  # noqa: E402

EMPTY = {"success_rate": None, "mean_deviation_m": None, "p95_deviation_m": None, "lost": None,
         "bridged_share": None, "frame_tpr": None}  # a half not flown yet (a run in parts)


def _pair(a: str, b: str) -> str:
    return f"{a} / {b}" if a or b else ""


def _count(x) -> str:
    return "" if x is None else str(x)


def _flights(r: Result, d: dict) -> int:
    return d.get("flights", r["flights"])  # results before per-checkpoint counts kept one at the top


def _counts(r: Result, sep: str) -> str:
    """The checkpoints' flight counts, each once, ascending: '40' or '30, 100'."""
    return sep.join(str(c) for c in sorted({_flights(r, d) for d in r["detectors"]}))


def closed_loop_body(r: Result) -> str:
    """Per checkpoint: one row per condition, each figure with the filter / without it."""
    out = [f"{_counts(r, ', ')} flights per condition and filter setting from {r['start_z_m'][0]:g}-"
           f"{r['start_z_m'][1]:g} m, the pad in view, no wind; the filter bridges up to {r['bridge']} decisions; "
           f"policy: {r['policy']}. Each cell: with the filter / without it."
           + ("" if r.get("complete", True) else " *The run is not finished: the rows shown are the cells "
              "flown so far.*")
           + (f" {r['note']}." if r.get("note") else "") + "\n"]
    for d in r["detectors"]:
        rows = []
        for e in d["rows"]:
            f, n = e["filter"] or EMPTY, e["no_filter"] or EMPTY
            rows.append([e["condition"], _pair(pct(f["success_rate"], 0), pct(n["success_rate"], 0)),
                         _pair(num(f["mean_deviation_m"]), num(n["mean_deviation_m"])),
                         _pair(num(f["p95_deviation_m"]), num(n["p95_deviation_m"])),
                         _pair(_count(f["lost"]), _count(n["lost"])), pct(f["bridged_share"], 0),
                         _pair(pct(f["frame_tpr"], 0), pct(n["frame_tpr"], 0))])
        out.append(f"`{d['checkpoint']}`, {_flights(r, d)} flights each:\n\n" + table(
            ["condition", "success", "mean deviation (m)", "p95 deviation (m)", "lost", "bridged (filter)",
             "frame TPR"], rows))
    return "\n".join(out)


def closed_loop_head(r: Result) -> str:
    rows = [e for d in r["detectors"] for e in d["rows"]]
    on = [e["filter"]["success_rate"] for e in rows if e.get("filter")]
    off = [e["no_filter"]["success_rate"] for e in rows if e.get("no_filter")]
    conditions = len({e["condition"] for e in rows})
    return (f"mean success over {conditions} conditions {100 * sum(on) / max(1, len(on)):.0f} % with the state "
            f"filter, {100 * sum(off) / max(1, len(off)):.0f} % without ({_counts(r, '/')} flights each)")


HEADLINE_FLIGHTS = 10  # fewer flights per condition give no column in the README's results table


def loop_detector(r: Result) -> dict | None:
    """The checkpoint behind the README's closed-loop column: the one with the most flights (at least
    HEADLINE_FLIGHTS; None when no checkpoint has flown that many)."""
    flown = [d for d in r["detectors"] if d["rows"] and _flights(r, d) >= HEADLINE_FLIGHTS]
    return max(flown, key=lambda d: _flights(r, d)) if flown else None


def with_loop_column(md: str, r: Result) -> str:
    """A README results table (bench_robustness.markdown) with a column "Landing in the loop": the
    landing success of ``loop_detector`` under that row's condition, with the filter / without it."""
    d = loop_detector(r)
    rows = {e["condition"]: e for e in d["rows"]} if d else {}
    out = []
    for line in md.splitlines():
        if line.startswith("| Condition |"):
            line += " Landing in the loop |"
        elif line.startswith("|:---|"):
            line += "---:|"
        elif line.startswith("| "):
            e = rows.get(line[2:].split(" | ", 1)[0])
            f, n = (e["filter"] or EMPTY, e["no_filter"] or EMPTY) if e else (EMPTY, EMPTY)
            a, b = (pct(h["success_rate"], 0) or "-" for h in (f, n))
            line += f" {'-' if a == b == '-' else f'{a} / {b}'} |"
        out.append(line)
    return "\n".join(out) + ("\n" if md.endswith("\n") else "")


def loop_column_note(r: Result) -> str:
    d = loop_detector(r)
    return (f"Landing in the loop: landing success with the detector deciding every waypoint under that "
            f"row's condition, with the state filter / without it: {_flights(r, d)} flights from "
            f"{r['start_z_m'][0]:g}-{r['start_z_m'][1]:g} m with one detector, `{Path(d['checkpoint']).name}` "
            f"(`benchmarks/results/closed_loop.json`)." if d else "")
