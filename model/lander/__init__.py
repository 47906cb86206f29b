"""The DQN lander (paper §II-B): grid environment, reward, DQN training, policy files,
closed-loop flight simulation and replay of detections (docs/lander.md).

Importing this package registers the Gymnasium environment ``artuga/Landing-v0``.
"""

from __future__ import annotations

import gymnasium as gym
from artuga.model.lander.env import ENV_ID

if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point="artuga.model.lander.env:LandingEnv", max_episode_steps=100)


def make_env(options=None, render_mode: str | None = None) -> gym.Env:
    """``gym.make("artuga/Landing-v0")`` with the step limit of ``options`` (100 steps at 1 m)."""
    from artuga.model.lander.env import EnvOptions

    opts = options if options is not None else EnvOptions()
    return gym.make(ENV_ID, options=opts, render_mode=render_mode, max_episode_steps=opts.episode_limit())
