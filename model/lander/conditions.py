"""Test conditions in the closed loop (docs/lander.md#conditions-in-the-loop).

The rows are `artuga eval`'s: the seven sensor-failure rows of Table II (``--ablation``:
``LiDAR``, ``Thermal+Visual``, ..., ``All``), the ten weather rows of Table III
(``--weather``: ``Bright 10%`` ... ``Fog [90%,100%]``, ``No restrictions``), and ``Night``:
the simulator's night lighting with every sensor on. An eval row is applied to every fused
frame by the function eval applies to a dataset image
(:func:`artuga.model.evaluation.conditions.condition_image`), with the generator
``default_rng([seed, flight, decision, index])`` (index: eval's row key), so a flight's frames
do not depend on other flights or rows. ``Night`` changes what the simulator renders instead
(``sample_scene(lighting_mode="night")``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from artuga.model.evaluation.conditions import Condition, ablation_conditions, condition_image, weather_conditions

NIGHT = "Night"
GROUPS = ("ablation", "weather", "all")


@dataclass(frozen=True)
class LoopCondition:
    """One closed-loop row: eval's condition for the fused frame (None: unchanged) and the lighting."""

    label: str
    image: Condition | None = None
    lighting: str | None = None  # a synth lighting mode forced for every frame (Night: "night")

    @property
    def rng_index(self) -> int:
        return self.image.rng_index if self.image is not None else 0

    def apply(self, fused: np.ndarray, channels: list[str], key: tuple[int, ...]) -> np.ndarray:
        """(S, S, 3) uint8 fused frame -> the frame under this condition (a new array).

        ``key``: (seed, flight, decision), extended by the row's index for the generator.
        """
        if self.image is None:
            return fused.copy()
        rng = np.random.default_rng([*(int(k) for k in key), self.rng_index])
        return condition_image(fused, self.image, rng, channels)


def ablation_rows() -> list[LoopCondition]:
    return [LoopCondition(c.label, c) for c in ablation_conditions()]


def weather_rows() -> list[LoopCondition]:
    return [LoopCondition(c.label, c) for c in weather_conditions()]


def night_row() -> LoopCondition:
    return LoopCondition(NIGHT, None, "night")


def all_rows() -> list[LoopCondition]:
    """Table II's rows, Table III's rows, then Night."""
    return [*ablation_rows(), *weather_rows(), night_row()]


def condition_names() -> list[str]:
    return [c.label for c in all_rows()]


def _norm(text: str) -> str:
    return "".join(text.lower().split())


def find_condition(name: str) -> LoopCondition:
    """The row called ``name`` (case and spaces ignored); ValueError listing the names otherwise."""
    for row in all_rows():
        if _norm(row.label) == _norm(name):
            return row
    raise ValueError(f"unknown condition {name!r} (choose from {', '.join(condition_names())})")


def _split_list(text: str) -> list[str]:
    """Split at the commas outside brackets ("Fog [10%,50%]" is one name)."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += (ch == "[") - (ch == "]")
        if ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    return [*parts, text[start:]]


def condition_group(spec: str) -> list[LoopCondition]:
    """'ablation', 'weather', 'all' or row names (:func:`condition_names`), comma-separated -> their
    rows, in table order (each once, Night with 'all'); ValueError otherwise."""
    parts = [p.strip() for p in _split_list(spec) if p.strip()]
    if not parts:
        raise ValueError(f"no condition group or name in {spec!r} (choose from {', '.join(GROUPS)} or a row name)")
    groups = dict(zip(GROUPS, (ablation_rows, weather_rows, all_rows), strict=True))
    wanted: set[str] = set()
    for part in parts:
        if part.lower() in groups:
            wanted.update(r.label for r in groups[part.lower()]())
        else:
            try:
                wanted.add(find_condition(part).label)
            except ValueError:
                raise ValueError(f"unknown condition group or name {part!r} (choose from {', '.join(GROUPS)}, "
                                 f"or {', '.join(condition_names())}; comma-separated)") from None
    return [row for row in all_rows() if row.label in wanted]
