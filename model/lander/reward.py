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

import numpy as np
from artuga.model.lander_options import LEAVE_RULES, RewardOptions

__all__ = ["LEAVE_RULES", "RewardOptions", "horizontal_distance", "in_zone", "initial_shaping", "shaping",
           "shaping_step", "touchdown_reward"]

ZONE_TOL = 1e-6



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
