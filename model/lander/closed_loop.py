"""Flights with the detector in the loop under each test condition (docs/lander.md#conditions-in-the-loop).

:func:`fly_conditions` flies the same starts, seeds and wind under every row (a paired
comparison: only the condition differs) and gives one row of figures per condition:

``condition, success_rate, mean_deviation_m, p95_deviation_m, lost, bridged_share, frame_tpr``

``lost``: flights the safe behaviour gave up; ``bridged_share``: the share of decisions that
used the state filter's prediction for a missing detection; ``frame_tpr``: the share of the
rendered frames with the pad in view that gave a confident box of IoU >= 0.5 with the pad's
true box. Deviations are over the flights that touched down (None when none did).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
from artuga.model.lander.conditions import LoopCondition
from artuga.model.lander.flight import FlightOptions, bridged_share, simulate, summarise
from artuga.model.lander.policy import Policy
from artuga.model.lander.tracker import FilterOptions

Progress = Callable[[Iterator[int], int, str], Iterator[int]]
ROW_KEYS = ("condition", "success_rate", "mean_deviation_m", "p95_deviation_m", "lost", "bridged_share",
            "frame_tpr")
#: (key, header) of the Markdown table (conditions.md), after the condition
COLUMNS = [("success_rate", "Success"), ("mean_deviation_m", "Mean deviation (m)"),
           ("p95_deviation_m", "p95 deviation (m)"), ("lost", "Lost"), ("bridged_share", "Bridged"),
           ("frame_tpr", "Frame TPR")]


def condition_row(label: str, trials: list, frame_tpr: float | None) -> dict[str, Any]:
    """The figures of one condition's flights (keys ROW_KEYS)."""
    s = summarise(trials)
    return {"condition": label, "success_rate": s["success_rate"], "mean_deviation_m": s["mean_deviation_m"],
            "p95_deviation_m": s["p95_deviation_m"], "lost": int(s["outcomes"].get("lost", 0)),
            "bridged_share": bridged_share(trials), "frame_tpr": frame_tpr}


def conditions_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The rows of :func:`fly_conditions` as a Markdown table (conditions.md)."""
    from artuga.metrics.tables import rows_to_markdown

    return rows_to_markdown(rows, COLUMNS)


def fly_conditions(policy: Policy, observer, rows: Sequence[LoopCondition], trials: int, opts: FlightOptions,
                   seed: int, starts: np.ndarray, filter_opts: FilterOptions | None,
                   progress: Progress | None = None) -> list[dict[str, Any]]:
    """One row per condition; ``observer`` a :class:`artuga.model.lander.perception.PerceptionObserver`
    (its detector loaded once), flown from the (trials, 3) ``starts``."""
    out = []
    for row in rows:
        observer.condition, observer.frames = row, []
        flown = simulate(policy, trials, opts, seed, starts=starts, observer=observer, filter_opts=filter_opts,
                         progress=progress)
        out.append(condition_row(row.label, flown, observer.frame_tpr()))
    return out
