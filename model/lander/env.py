"""``artuga/Landing-v0``: the paper's discretised landing task as a Gymnasium environment.

Observation: Box(3,) float32, the UAV relative to the pad ``(dx, dy, dz)`` in metres on the
grid (docs/lander.md#environment). Actions: Discrete(5), ``ACTION_NAMES`` (forward +x,
backward -x, left +y, right -y, descend), one cell each. An episode ends (terminated) on a
touch-down (the descend from the lowest cell) or when a move leaves the grid (a crash);
horizontal moves never end it, so ``max_episode_steps`` (registration, a TimeLimit
wrapper) truncates it. ``info["is_success"]`` is set on the last step: touched down in the
landing zone. The reward is :mod:`artuga.model.lander.reward`.

Starts are uniform over the grid's cells (``start_xy_m``, ``start_min_z_m``, ``start_max_z_m``
narrow them; by default every cell at least one cell above the ground), drawn from the
generator that ``reset(seed=...)`` seeds.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import gymnasium as gym
import numpy as np
from artuga.model.lander.grid import ACTION_DELTAS, ACTION_NAMES, DESCEND, Grid
from artuga.model.lander.reward import (
    RewardOptions,
    in_zone,
    initial_shaping,
    shaping_step,
    touchdown_reward,
)
from artuga.model.lander_options import EnvOptions

ENV_ID = "artuga/Landing-v0"
__all__ = ["ENV_ID", "EnvOptions", "LandingEnv", "render_top_side"]



class LandingEnv(gym.Env):
    """The grid landing task (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, options: EnvOptions | None = None, render_mode: str | None = None, **kwargs: Any) -> None:
        opts = options if options is not None else EnvOptions()
        if kwargs:  # gym.make("artuga/Landing-v0", resolution=0.5, ...)
            reward = kwargs.pop("reward", opts.reward)
            if isinstance(reward, dict):
                reward = RewardOptions.from_dict(reward)
            opts = EnvOptions(**{**asdict(opts), "reward": reward, **kwargs})
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} (got {render_mode!r})")
        self.options = opts
        self.grid = opts.grid
        self.zone_m = opts.reward.zone(opts.resolution)
        self.render_mode = render_mode
        g = self.grid
        self.observation_space = gym.spaces.Box(g.low, g.high, shape=(3,), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(len(ACTION_NAMES))
        lo = opts.start_min_z_m if opts.start_min_z_m is not None else g.resolution
        hi = opts.start_max_z_m if opts.start_max_z_m is not None else g.z_limit
        self._z_cells = (max(1, int(round(lo / g.resolution))), min(g.n_z, int(round(hi / g.resolution))))
        xy = opts.start_xy_m if opts.start_xy_m is not None else g.xy_limit
        self._xy_cells = min(g.n_xy, int(round(xy / g.resolution)))
        if self._z_cells[0] > self._z_cells[1]:
            raise ValueError(f"empty start altitude range {lo}..{hi} m")
        self.cell = np.zeros(3, dtype=np.int64)
        self.prev_shaping = 0.0
        self.path: list[np.ndarray] = []

    # -- Gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode; ``options={"start": (dx, dy, dz)}`` (metres) fixes the start cell."""
        super().reset(seed=seed)
        if options and options.get("start") is not None:
            cell = self.grid.snap(np.asarray(options["start"], dtype=np.float64))
        else:
            n = self._xy_cells
            xy = self.np_random.integers(-n, n + 1, size=2)
            z = self.np_random.integers(self._z_cells[0], self._z_cells[1] + 1)
            cell = np.array([xy[0], xy[1], z], dtype=np.int64)
        self.cell = cell
        state = self.grid.metres(cell)
        self.prev_shaping = initial_shaping(state, self.options.reward, self.zone_m)
        self.path = [state]
        return self._obs(), {"start_shaping": self.prev_shaping}

    def step(self, action):
        a = int(action)
        if not self.action_space.contains(a):
            raise ValueError(f"action {action!r} is not in Discrete(5)")
        prev = self.grid.metres(self.cell)
        cell = self.cell + ACTION_DELTAS[a]
        state = self.grid.metres(cell)
        reward, self.prev_shaping, branch = shaping_step(prev, state, self.prev_shaping, self.options.reward,
                                                         self.zone_m)
        terminated = False
        info: dict[str, Any] = {"branch": branch}
        if a == DESCEND and cell[2] <= 0:
            reward, success = touchdown_reward(state, self.options.reward, self.zone_m)
            terminated = True
            info.update(event="touchdown", is_success=success, distance_m=float(np.hypot(state[0], state[1])))
        elif not self.grid.inside(cell):
            reward, _ = touchdown_reward(state, self.options.reward, -1.0)
            terminated = True
            info.update(event="left_grid", is_success=False, distance_m=float(np.hypot(state[0], state[1])))
        else:
            info["is_success"] = False
        self.cell = cell
        self.path.append(state)
        return self._obs(), float(reward), terminated, False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return render_top_side(self.grid, np.array(self.path), self.zone_m)

    # -- helpers -----------------------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        state = self.grid.metres(self.cell)
        return np.clip(state, self.grid.low, self.grid.high).astype(np.float32)

    def in_zone(self) -> bool:
        return in_zone(self.grid.metres(self.cell), self.zone_m)


def render_top_side(grid: Grid, path: np.ndarray, zone_m: float, px: int = 16) -> np.ndarray:
    """(H, W, 3) uint8 picture: top view (x right, y up) above a side view (x right, z up) of ``path``."""
    n, nz = grid.n_xy, grid.n_z
    size, height = (2 * n + 1) * px, (nz + 1) * px
    top = np.full((size, size, 3), 235, np.uint8)
    side = np.full((height, size, 3), 235, np.uint8)
    z = int(np.ceil(zone_m / grid.resolution - 1e-9))
    c0, c1 = (n - z) * px, (n + z + 1) * px
    top[c0:c1, c0:c1] = (120, 200, 120)
    side[height - px:, c0:c1] = (120, 200, 120)
    for i, s in enumerate(np.asarray(path, dtype=np.float64).reshape(-1, 3)):
        cx, cy, cz = (int(round(v / grid.resolution)) for v in s)
        colour = (200, 40, 40) if i == len(path) - 1 else (40, 40, 200)
        col, row = (cx + n) * px, (n - cy) * px
        if 0 <= col < size and 0 <= row < size:
            top[row + px // 4: row + 3 * px // 4, col + px // 4: col + 3 * px // 4] = colour
        zrow = (nz - cz) * px
        if 0 <= col < size and 0 <= zrow < height:
            side[zrow + px // 4: zrow + 3 * px // 4, col + px // 4: col + 3 * px // 4] = colour
    gap = np.full((px // 2, size, 3), 255, np.uint8)
    return np.concatenate([top, gap, side], 0)
