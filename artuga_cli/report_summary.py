"""The summary at the top of report.html: the run's headline numbers beside the paper's.

Rows (each from the file a pipeline stage wrote, docs/formats.md):

- the detector's TPR and AP50 with every sensor on (``eval/metrics.json``) against Table II's
  "All" row;
- the same in its worst condition: the row of the ablation and weather tables
  (``eval_ablation/ablation.json``, ``eval_weather/weather.json``) with the lowest AP50, against
  the paper's value for that row;
- the lander's success rate with no wind, in 4 m/s wind with gusts and with the detector in the
  loop (``land_sim*/sim.json``, ``land_perception/sim.json``): the paper gives no rate;
- its lowest success rate over the conditions it flew with the detector in the loop
  (``land_conditions/conditions.json``: sensor failures, weather, night);
- its mean landing deviation in 4 m/s wind, against the mean of the paper's three real
  flights (lower is better).

A value is *met* when ours is at least the paper's (at most, for the deviation).
"""

from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from artuga.core.errors import DataError

#: (folder, file, the paper's table) of the condition tables searched for the worst row.
CONDITION_TABLES = [("eval_ablation", "ablation.json", "Table II"), ("eval_weather", "weather.json", "Table III")]
#: (label, folder) of the lander simulations.
LANDER_SIMS = [("no wind", "land_sim"), ("4 m/s wind with gusts", "land_sim_wind"),
               ("detector in the loop", "land_perception")]
#: The paper's real flights (wind up to 4 m/s): deviation from the pad's centre (m) of its three trials.
PAPER_FLIGHT_DEVIATIONS_M = (0.36, 0.03, 0.38)
PAPER_MEAN_DEVIATION_M = 0.25  # as the paper states it (the mean of the three, rounded)
NOT_REPORTED = "not reported"
NOTE = ("Paper: Tables II and III for the detector (TPR, AP50). It reports no landing success rate: it calls "
        "its simulation tests successful, and its three real flights (wind up to 4 m/s) landed "
        f"{', '.join(f'{d:.2f}' for d in PAPER_FLIGHT_DEVIATIONS_M)} m from the pad's centre "
        f"(mean {PAPER_MEAN_DEVIATION_M:.2f} m). Met: ours at least the paper's (at most, for a deviation).")


@dataclass(frozen=True)
class SummaryRow:
    """One line of the summary: ``met`` is None when there is nothing to compare."""

    quantity: str
    ours: str
    paper: str
    met: bool | None
    source: str


def read_json(path: Path) -> Any:
    """The JSON value in ``path``; DataError naming the file when it cannot be read or parsed."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"cannot read JSON ({exc})", path) from exc


def _number(value: Any) -> float | None:
    """A finite float, or None (missing, null, NaN, not a number)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def _met(ours: float | None, paper: float | None, lower_is_better: bool = False) -> bool | None:
    if ours is None or paper is None:
        return None
    return ours <= paper if lower_is_better else ours >= paper


def _fmt(value: float | None, digits: int = 2, unit: str = "") -> str:
    return "-" if value is None else f"{value:.{digits}f}{unit}"


def paper_row(table: str, condition: str) -> dict[str, Any]:
    """The paper's row ``condition`` of ``table`` ("Table II" or "Table III"); {} when it has none."""
    from artuga.metrics.paper import PAPER_TABLE_II, PAPER_TABLE_III  # numpy: not at import

    rows = {"Table II": PAPER_TABLE_II, "Table III": PAPER_TABLE_III}[table]
    return next((r for r in rows if r["condition"] == condition), {})


def _rows_of(path: Path, data: Any = None) -> list[dict[str, Any]]:
    """The ``rows`` of the JSON table at ``path`` (``data``: its content, when already read)."""
    data = read_json(path) if data is None else data
    rows = data.get("rows") if isinstance(data, dict) else None
    if not isinstance(rows, list) or not all(isinstance(r, dict) and "condition" in r for r in rows):
        raise DataError('expected {"rows": [{"condition": ..., ...}, ...]}', path)
    return rows


def worst_condition(out: Path) -> tuple[dict[str, Any], str, str] | None:
    """The condition row with the lowest AP50 over the ablation and weather tables, with the paper's
    table it compares with and the file it came from (first such row on a tie); None when neither
    table holds a row with an AP50."""
    worst, lowest = None, math.inf
    for folder, name, table in CONDITION_TABLES:
        path = out / folder / name
        if not path.is_file():
            continue
        for row in _rows_of(path):
            ap = _number(row.get("ap50"))
            if ap is not None and ap < lowest:
                worst, lowest = (row, table, f"{folder}/{name}"), ap
    return worst


def _detector_rows(label: str, row: dict[str, Any] | None, paper: dict[str, Any], source: str) -> list[SummaryRow]:
    rows = []
    for key, name in (("tpr", "TPR"), ("ap50", "AP50")):
        ours = _number(row.get(key)) if row is not None else None
        ref = _number(paper.get(key))
        rows.append(SummaryRow(f"Detector {name}, {label}", _fmt(ours) if row is not None else "not run",
                               _fmt(ref) if ref is not None else NOT_REPORTED, _met(ours, ref), source))
    return rows


def _images(row: dict[str, Any]) -> str:
    n = row.get("n_images")
    return f" ({n} images)" if isinstance(n, int) else ""


def detector_summary(out: Path) -> list[SummaryRow]:
    """TPR and AP50 with every sensor on, then in the worst condition (see the module docstring)."""
    path = out / "eval" / "metrics.json"
    row = read_json(path) if path.is_file() else None
    if row is not None and not isinstance(row, dict):
        raise DataError("expected a JSON object of metrics", path)
    rows = _detector_rows("every sensor on (All)", row, paper_row("Table II", "All"),
                          "eval/metrics.json" + (_images(row) if row else ""))
    worst = worst_condition(out)
    if worst is None:
        return rows + _detector_rows("worst condition", None, {}, "no ablation or weather table")
    wrow, table, source = worst
    cond = str(wrow["condition"])
    return rows + _detector_rows(f"worst condition ({table}: {cond})", wrow, paper_row(table, cond),
                                 source + _images(wrow))


def _of_flights(trials: Any) -> str:
    """' of N flights' (' of 1 flight'); '' when the count is not an integer."""
    return f" of {trials} flight{'s' if trials != 1 else ''}" if isinstance(trials, int) else ""


def lander_summary(out: Path) -> list[SummaryRow]:
    """Success rate of each lander simulation, then the mean landing deviation in wind."""
    rows = []
    sims: dict[str, dict[str, Any]] = {}
    for label, folder in LANDER_SIMS:
        path = out / folder / "sim.json"
        sim = read_json(path) if path.is_file() else None
        if sim is not None and not isinstance(sim, dict):
            raise DataError("expected a JSON object (land sim --json)", path)
        if sim is not None:
            sims[folder] = sim
        rate, trials = (_number(sim.get("success_rate")), sim.get("trials")) if sim else (None, None)
        ours = "not run" if sim is None else _fmt(None if rate is None else 100 * rate, 0, "%") + _of_flights(trials)
        rows.append(SummaryRow(f"Lander success, {label}", ours, NOT_REPORTED, None, f"{folder}/sim.json"))
    rows.append(_worst_loop_condition(out))
    wind = sims.get("land_sim_wind")
    dev = _number(wind.get("mean_deviation_m")) if wind else None
    rows.append(SummaryRow("Lander mean landing deviation, 4 m/s wind (lower is better)",
                           "not run" if wind is None else _fmt(dev, 2, " m"),
                           f"{PAPER_MEAN_DEVIATION_M:.2f} m (3 real flights)",
                           _met(dev, PAPER_MEAN_DEVIATION_M, lower_is_better=True), "land_sim_wind/sim.json"))
    return rows


def _worst_loop_condition(out: Path) -> SummaryRow:
    """The closed-loop condition with the lowest landing success (first on a tie)."""
    source = "land_conditions/conditions.json"
    path = out / source
    if not path.is_file():
        return SummaryRow("Lander success, detector in the loop, worst condition", "not run", NOT_REPORTED, None,
                          source)
    data = read_json(path)
    rows = [r for r in _rows_of(path, data) if _number(r.get("success_rate")) is not None]
    if not rows:
        raise DataError("no row has a success_rate", path)
    worst = min(rows, key=lambda r: float(r["success_rate"]))
    ours = _fmt(100 * float(worst["success_rate"]), 0, "%") + _of_flights(data.get("trials"))
    return SummaryRow(f"Lander success, detector in the loop, worst condition ({worst['condition']} of "
                      f"{len(rows)})", ours, NOT_REPORTED, None, source)


def summary_rows(out: Path) -> list[SummaryRow]:
    """Every row of the summary, detector first."""
    return detector_summary(out) + lander_summary(out)


def summary_html(out: Path) -> str:
    """The summary as an HTML table (class ``summary``) and the note on the paper's values."""
    marks = {True: ("met", "met"), False: ("not met", "notmet"), None: ("-", "")}
    lines = ["<table class='summary'><tr><th>quantity</th><th>ours</th><th>paper</th><th>met</th>"
             "<th>from</th></tr>"]
    for r in summary_rows(out):
        mark, cls = marks[r.met]
        lines.append(f"<tr><td>{html.escape(r.quantity)}</td><td>{html.escape(r.ours)}</td>"
                     f"<td>{html.escape(r.paper)}</td><td class='{cls}'>{mark}</td>"
                     f"<td><code>{html.escape(r.source)}</code></td></tr>")
    lines.append(f"</table><p class='note'>{html.escape(NOTE)}</p>")
    return "\n".join(lines)
