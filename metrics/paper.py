"""The paper's evaluation conditions and published numbers (Tables II and III).

``ABLATION`` lists the seven modality combinations of Table II in the paper's
row order, each with the modalities that stay *active* (the others are zeroed,
as ``artuga eval --disable`` does). ``WEATHER`` lists Table III's restrictions
with the parameters of ``artuga augment``'s transforms: brightness in signed
percent on the visual channel (negative darkens), fog as a percent range sampled
uniformly per image. ``PAPER_TABLE_II`` / ``PAPER_TABLE_III`` hold the published
values (TPR, recall, F1, AP50, AP50:95) for side-by-side tables.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from artuga.datasets.fused import CHANNELS
from artuga.metrics.tables import PAPER_COLUMNS, format_value

#: The paper's modalities (the dataset channels).
MODALITIES = CHANNELS


@dataclass(frozen=True)
class Ablation:
    """A Table II row: its label and the active modalities."""

    condition: str
    active: tuple[str, ...]

    @property
    def disabled(self) -> tuple[str, ...]:
        return tuple(m for m in MODALITIES if m not in self.active)


@dataclass(frozen=True)
class Weather:
    """A Table III row: brightness (signed percent, visual only) or fog (percent range)."""

    condition: str
    brightness: float | None = None
    fog: tuple[float, float] | None = None


ABLATION: list[Ablation] = [
    Ablation("LiDAR", ("lidar",)),
    Ablation("Thermal", ("thermal",)),
    Ablation("Visual", ("visual",)),
    Ablation("LiDAR+Thermal", ("thermal", "lidar")),
    Ablation("Thermal+Visual", ("visual", "thermal")),
    Ablation("LiDAR+Visual", ("visual", "lidar")),
    Ablation("All", MODALITIES),
]

WEATHER: list[Weather] = [
    Weather("Bright 10%", brightness=10.0),
    Weather("Bright 50%", brightness=50.0),
    Weather("Bright 90%", brightness=90.0),
    Weather("Dark 10%", brightness=-10.0),
    Weather("Dark 50%", brightness=-50.0),
    Weather("Dark 90%", brightness=-90.0),
    Weather("Fog [10%,50%]", fog=(10.0, 50.0)),
    Weather("Fog [50%,90%]", fog=(50.0, 90.0)),
    Weather("Fog [90%,100%]", fog=(90.0, 100.0)),
    Weather("No restrictions"),
]


def _rows(values: dict[str, tuple[float, float, float, float, float]]) -> list[dict[str, Any]]:
    keys = [k for k, _ in PAPER_COLUMNS]
    return [{"condition": c, **dict(zip(keys, v, strict=True))} for c, v in values.items()]


#: Table II (modality failure): TPR, Recall, F1-Score, AP50, AP50:95.
PAPER_TABLE_II = _rows({
    "LiDAR": (1.0, 1.0, 0.99, 0.72, 0.22),
    "Thermal": (1.0, 0.98, 0.99, 0.66, 0.16),
    "Visual": (1.0, 0.71, 0.83, 0.68, 0.16),
    "LiDAR+Thermal": (1.0, 1.0, 1.0, 0.93, 0.30),
    "Thermal+Visual": (1.0, 1.0, 1.0, 0.77, 0.40),
    "LiDAR+Visual": (1.0, 1.0, 1.0, 0.82, 0.39),
    "All": (1.0, 1.0, 1.0, 0.90, 0.45),
})

#: Table III (weather): TPR, Recall, F1-Score, AP50, AP50:95.
PAPER_TABLE_III = _rows({
    "Bright 10%": (1.0, 1.0, 1.0, 0.90, 0.45),
    "Bright 50%": (1.0, 1.0, 1.0, 0.90, 0.42),
    "Bright 90%": (1.0, 1.0, 1.0, 0.90, 0.38),
    "Dark 10%": (1.0, 1.0, 1.0, 0.92, 0.46),
    "Dark 50%": (1.0, 1.0, 1.0, 0.82, 0.40),
    "Dark 90%": (1.0, 1.0, 1.0, 0.83, 0.30),
    "Fog [10%,50%]": (1.0, 1.0, 1.0, 0.88, 0.44),
    "Fog [50%,90%]": (1.0, 1.0, 1.0, 0.85, 0.43),
    "Fog [90%,100%]": (1.0, 1.0, 1.0, 0.87, 0.40),
    "No restrictions": (1.0, 1.0, 1.0, 0.90, 0.45),
})


def comparison_markdown(rows: Sequence[dict[str, Any]], paper: Sequence[dict[str, Any]],
                        first_header: str = "Condition") -> str:
    """Markdown table with 'ours (paper)' cells for the paper's five columns, rows matched by condition."""
    ref = {r["condition"]: r for r in paper}
    head = [first_header, *[h for _, h in PAPER_COLUMNS]]
    lines = ["| " + " | ".join(head) + " |", "|:---|" + "---:|" * len(PAPER_COLUMNS)]
    for r in rows:
        p = ref.get(r.get("condition"), {})
        cells = [f"{format_value(r.get(k), 2)} ({format_value(p.get(k), 2)})" for k, _ in PAPER_COLUMNS]
        lines.append("| " + " | ".join([str(r.get("condition", "")), *cells]) + " |")
    return "\n".join(lines) + "\n"
