"""Named test conditions: the paper's weather restrictions (Table III).

`artuga eval --weather` runs each of WEATHER_CONDITIONS through
:func:`apply_condition` with a fixed seed. Brightness is multiplicative on the
visual channel (see photometric.py); fog intensity is drawn uniformly in the
condition's range for each image (see fog.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from artuga.augment.channels import CHANNELS
from artuga.augment.compose import Pipeline, Step

# key -> (label as in the paper's Table III, pipeline steps)
CONDITIONS: dict[str, tuple[str, tuple[Step, ...]]] = {
    "none": ("No restrictions", ()),
    "bright10": ("Bright 10%", (Step("brightness", params={"percent": 10.0}),)),
    "bright50": ("Bright 50%", (Step("brightness", params={"percent": 50.0}),)),
    "bright90": ("Bright 90%", (Step("brightness", params={"percent": 90.0}),)),
    "dark10": ("Dark 10%", (Step("brightness", params={"percent": -10.0}),)),
    "dark50": ("Dark 50%", (Step("brightness", params={"percent": -50.0}),)),
    "dark90": ("Dark 90%", (Step("brightness", params={"percent": -90.0}),)),
    "fog10-50": ("Fog [10%,50%]", (Step("fog", ranges={"percent": (10.0, 50.0)}),)),
    "fog50-90": ("Fog [50%,90%]", (Step("fog", ranges={"percent": (50.0, 90.0)}),)),
    "fog90-100": ("Fog [90%,100%]", (Step("fog", ranges={"percent": (90.0, 100.0)}),)),
}

# Table III's rows in the paper's order (its last row, "No restrictions", is "none").
WEATHER_CONDITIONS: tuple[str, ...] = ("bright10", "bright50", "bright90", "dark10", "dark50", "dark90",
                                       "fog10-50", "fog50-90", "fog90-100")


def condition_label(condition: str) -> str:
    """The paper's label of ``condition`` (e.g. 'fog50-90' -> 'Fog [50%,90%]')."""
    return _lookup(condition)[0]


def condition_pipeline(condition: str, channels: Sequence[str] = CHANNELS,
                       lidar_encoding: str = "intensity") -> Pipeline:
    """The :class:`Pipeline` of a named condition."""
    steps = tuple(Step(s.name, s.p, {**s.params, "lidar_encoding": lidar_encoding}, s.ranges)
                  if s.name == "fog" else s for s in _lookup(condition)[1])
    return Pipeline(steps, tuple(channels))


def apply_condition(image: np.ndarray, condition: str, rng: np.random.Generator,
                    boxes: np.ndarray | None = None, channels: Sequence[str] = CHANNELS,
                    lidar_encoding: str = "intensity") -> tuple[np.ndarray, np.ndarray, str]:
    """Apply a named condition to one image.

    image ``(H, W, 3)`` uint8 -> ``(new image, boxes (N, 4), op description)``;
    boxes are unchanged by every weather condition (``(0, 4)`` if None).
    Raises ValueError for an unknown condition (the message lists them).
    """
    b = np.zeros((0, 4)) if boxes is None else boxes
    out, nb, ops = condition_pipeline(condition, channels, lidar_encoding)(image, b, rng)
    return out, nb, ";".join(ops) if ops else "none"


def _lookup(condition: str) -> tuple[str, tuple[Step, ...]]:
    key = condition.strip().lower().replace(" ", "").replace("_", "")
    if key not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r} (choose from {', '.join(CONDITIONS)})")
    return CONDITIONS[key]
