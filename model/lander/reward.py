"""The reward of the paper's Algorithm 1, as resolved in docs/lander.md#reward.

Pure functions of states in metres (``(dx, dy, dz)``, the UAV relative to the pad)::

    shaping(s, K) = -100 * sqrt(Kx dx^2 + Ky dy^2 + Kz dz^2)
    r_appr = shaping(s, k_approach)      outside the landing zone
    r_land = shaping(s, k_land)          inside it (altitude-weighted)

One step from ``prev`` to ``s`` with the carried ``prev_shaping`` (Algorithm 1):

    inside,  was inside  -> reward = r_land(s) - prev_shaping;  carry r_land(s)      branch "inside"
    inside,  was outside -> reward = r_appr(s) - prev_shaping;  carry r_land(s)      branch "enter"
    outside, was inside  -> prev_shaping := r_appr(prev) (leave_rule "previous") or
                            r_appr(s) (leave_rule "zero": the step's reward is 0);
                            reward = r_appr(s) - prev_shaping;  carry r_appr(s)      branch "leave"
    outside, was outside -> reward = r_appr(s) - prev_shaping;  carry r_appr(s)      branch "outside"

A touch-down replaces the step's reward: ``landed_reward`` (+400) inside the zone,
``-crash_per_m * distance`` outside it, distance = horizontal distance to the pad centre (m).
Leaving the grid is a crash scored the same way at the point where it left.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

LEAVE_RULES = ("previous", "zero")
ZONE_TOL = 1e-6


@dataclass(frozen=True)
class RewardOptions:
    """The open constants of Algorithm 1 (chosen by measurement, docs/lander.md#reward)."""

    k_approach: tuple[float, float, float] = (1.0, 1.0, 0.1)
    k_land: tuple[float, float, float] = (1.0, 1.0, 1.0)
    zone_m: float | None = None  # half-width of the square landing zone; None: half a cell (the pad's cell)
    landed_reward: float = 400.0
    crash_per_m: float = 200.0
    leave_rule: str = "previous"

    def __post_init__(self) -> None:
        if self.leave_rule not in LEAVE_RULES:
            raise ValueError(f"leave_rule must be one of {LEAVE_RULES} (got {self.leave_rule!r})")
        for name in ("k_approach", "k_land"):
            k = getattr(self, name)
            if len(k) != 3 or min(k) < 0:
                raise ValueError(f"{name} must be three non-negative weights (got {k!r})")
        if self.zone_m is not None and self.zone_m < 0:
            raise ValueError(f"zone_m must be >= 0 (got {self.zone_m})")

    def zone(self, resolution: float) -> float:
        """The zone half-width in metres for a grid of ``resolution``."""
        return resolution / 2.0 if self.zone_m is None else float(self.zone_m)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["k_approach"], d["k_land"] = list(self.k_approach), list(self.k_land)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RewardOptions:
        d = dict(d)
        for key in ("k_approach", "k_land"):
            if key in d:
                d[key] = tuple(float(v) for v in d[key])
        return cls(**d)


def shaping(state: np.ndarray, k: tuple[float, float, float]) -> float:
    """(3,) state in metres -> -100 * sqrt(sum_i k_i d_i^2)."""
    s = np.asarray(state, dtype=np.float64)
    return -100.0 * math.sqrt(k[0] * s[0] ** 2 + k[1] * s[1] ** 2 + k[2] * s[2] ** 2)


def in_zone(state: np.ndarray, zone_m: float) -> bool:
    """Is the UAV horizontally inside the square landing zone of half-width ``zone_m``?"""
    s = np.asarray(state, dtype=np.float64)
    return bool(abs(s[0]) <= zone_m + ZONE_TOL and abs(s[1]) <= zone_m + ZONE_TOL)


def initial_shaping(state: np.ndarray, opts: RewardOptions, zone_m: float) -> float:
    """The carried shaping at the start of an episode: r_land inside the zone, r_appr outside."""
    return shaping(state, opts.k_land if in_zone(state, zone_m) else opts.k_approach)


def shaping_step(prev: np.ndarray, state: np.ndarray, prev_shaping: float, opts: RewardOptions,
                 zone_m: float) -> tuple[float, float, str]:
    """Algorithm 1 without the touch-down: (reward, shaping to carry, branch name)."""
    inside, was_inside = in_zone(state, zone_m), in_zone(prev, zone_m)
    if inside:
        if was_inside:
            value = shaping(state, opts.k_land)
            return value - prev_shaping, value, "inside"
        return shaping(state, opts.k_approach) - prev_shaping, shaping(state, opts.k_land), "enter"
    value = shaping(state, opts.k_approach)
    branch = "outside"
    if was_inside:
        prev_shaping = shaping(prev, opts.k_approach) if opts.leave_rule == "previous" else value
        branch = "leave"
    return value - prev_shaping, value, branch


def horizontal_distance(state: np.ndarray) -> float:
    s = np.asarray(state, dtype=np.float64)
    return float(math.hypot(s[0], s[1]))


def touchdown_reward(state: np.ndarray, opts: RewardOptions, zone_m: float) -> tuple[float, bool]:
    """(reward, success) of touching down (or crashing) at ``state``: +400 in the zone, -200 x distance outside."""
    if in_zone(state, zone_m):
        return opts.landed_reward, True
    return -opts.crash_per_m * horizontal_distance(state), False
