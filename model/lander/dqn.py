"""DQN for the grid lander, as one readable training loop (after CleanRL's dqn.py).

The paper's Table V: epsilon-greedy from 1.0 to 0.1 in steps of 0.005 per episode,
gamma 0.99, Adam lr 1e-3, batch 32, soft target updates with tau 0.01, up to 5000
episodes, a stopping rule on the min and mean return over a window. The open choices
(replay size, warm-up, training frequency, soft-update period, the window and the
thresholds) are fields of :class:`DQNOptions`, chosen by measurement (docs/lander.md#dqn).

The stopping rule is applied to *greedy* episodes from a fixed set of evaluation starts
(``eval_seed``), every ``eval_every`` training episodes, and looks at the *net return*:
the episode's return plus the shaping of its start state. Measured on training episodes,
the raw return depends on where the episode starts (a miss from a far corner scores more
than a perfect landing from just above the pad) and epsilon's random moves make failures
that the greedy policy does not have; see docs/lander.md#stopping.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import torch
from artuga.model.lander_options import DQNOptions, EnvOptions
from artuga.model.optim import Adam
from torch import nn

HIDDEN = (256, 256, 128)  # paper §II-B: 3 -> 256 -> 256 -> 128 -> 5



class QNetwork(nn.Module):
    """3 -> 256 -> 256 -> 128 -> 5 with ReLU; the input is divided by the grid's half-extents
    (a fixed scale, part of the network) so that every input lies in [-1, 1]."""

    def __init__(self, scale: tuple[float, float, float] = (6.0, 6.0, 8.0), n_actions: int = 5) -> None:
        super().__init__()
        self.register_buffer("scale", torch.tensor(scale, dtype=torch.float32))
        layers: list[nn.Module] = []
        width = 3
        for h in HIDDEN:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers.append(nn.Linear(width, n_actions))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x / self.scale)


class ReplayBuffer:
    """A ring buffer of (obs, action, reward, next_obs, terminated) in preallocated arrays."""

    def __init__(self, capacity: int) -> None:
        self.obs = np.zeros((capacity, 3), np.float32)
        self.next_obs = np.zeros((capacity, 3), np.float32)
        self.actions = np.zeros(capacity, np.int64)
        self.rewards = np.zeros(capacity, np.float32)
        self.dones = np.zeros(capacity, np.float32)
        self.capacity, self.size, self.pos = capacity, 0, 0

    def add(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, terminated: bool) -> None:
        i = self.pos
        self.obs[i], self.actions[i], self.rewards[i], self.next_obs[i], self.dones[i] = (
            obs, action, reward, next_obs, float(terminated))
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, rng: np.random.Generator, batch: int) -> tuple[torch.Tensor, ...]:
        idx = rng.integers(0, self.size, size=batch)
        return (torch.from_numpy(self.obs[idx]), torch.from_numpy(self.actions[idx]),
                torch.from_numpy(self.rewards[idx]), torch.from_numpy(self.next_obs[idx]),
                torch.from_numpy(self.dones[idx]))


def epsilon_at(episode: int, opts: DQNOptions) -> float:
    """The per-episode schedule: ``max(end, start - decay * episode)`` (episode 0-based)."""
    return max(opts.epsilon_end, opts.epsilon_start - opts.epsilon_decay * episode)


@dataclass
class EpisodeLog:
    episode: int
    steps: int
    total_steps: int
    epsilon: float
    ret: float
    net_return: float
    success: bool
    loss: float


@dataclass
class TrainResult:
    q: QNetwork
    history: list[EpisodeLog] = field(default_factory=list)
    evals: list[dict[str, float]] = field(default_factory=list)
    stopped_early: bool = False
    seconds: float = 0.0

    @property
    def total_steps(self) -> int:
        return self.history[-1].total_steps if self.history else 0


def greedy_action(q: QNetwork, obs: np.ndarray) -> tuple[int, np.ndarray]:
    with torch.no_grad():
        values = q(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))[0].numpy()
    return int(values.argmax()), values


def run_greedy(q: QNetwork, env_options: EnvOptions, starts: np.ndarray) -> dict[str, np.ndarray]:
    """Greedy episodes from each start (N, 3 metres): per episode return, net return, success, steps.

    The network is fixed here and greedy episodes revisit the same observations, so each distinct
    observation is passed through it once (the same forward call: the same action, bit for bit).
    """
    from artuga.model.lander import make_env

    env = make_env(env_options)
    rets, nets, succ, steps = [], [], [], []
    chosen: dict[bytes, int] = {}
    for start in starts:
        obs, info = env.reset(options={"start": start})
        total, n, done, ok = 0.0, 0, False, False
        while not done:
            key = np.asarray(obs).tobytes()
            a = chosen.get(key)
            if a is None:
                a = chosen[key] = greedy_action(q, obs)[0]
            obs, r, term, trunc, step_info = env.step(a)
            total, n, done = total + r, n + 1, term or trunc
            ok = bool(step_info.get("is_success", False))
        rets.append(total)
        nets.append(total + info["start_shaping"])
        succ.append(ok)
        steps.append(n)
    env.close()
    return {"return": np.array(rets), "net_return": np.array(nets), "success": np.array(succ),
            "steps": np.array(steps)}


def sample_starts(env_options: EnvOptions, n: int, seed: int) -> np.ndarray:
    """(n, 3) start states (metres) drawn exactly as the environment draws them."""
    from artuga.model.lander import make_env

    env = make_env(env_options)
    out = [env.reset(seed=seed)[0]] + [env.reset()[0] for _ in range(n - 1)]
    env.close()
    return np.array(out, dtype=np.float64)


def train(env_options: EnvOptions, opts: DQNOptions,
          progress: Callable[[Iterator[int], int, str], Iterator[int]] | None = None,
          on_episode: Callable[[int, QNetwork], bool] | None = None) -> TrainResult:
    """Train a Q-network; same options and seed, same weights (CPU).

    ``on_episode(total_steps, q)``, called after every episode, may return True to stop
    (benchmarks use it to trace success against environment steps).
    """
    from artuga.model.lander import make_env

    torch.set_num_threads(opts.threads)
    torch.manual_seed(opts.seed)
    rng = np.random.default_rng(opts.seed)
    env = make_env(env_options)
    env.action_space.seed(opts.seed)
    q, target = QNetwork(), QNetwork()
    target.load_state_dict(q.state_dict())
    optimizer = Adam(q.parameters(), lr=opts.lr)
    loss_fn = nn.SmoothL1Loss() if opts.loss == "huber" else nn.MSELoss()
    buffer = ReplayBuffer(opts.buffer)
    eval_starts = sample_starts(env_options, opts.eval_episodes, opts.eval_seed)
    result = TrainResult(q)
    t0 = time.perf_counter()
    total_steps, updates, last_loss = 0, 0, math.nan
    episodes: Iterator[int] = iter(range(opts.episodes))
    if progress is not None:
        episodes = progress(episodes, opts.episodes, "training the lander")
    obs, info = env.reset(seed=opts.seed)
    for episode in episodes:
        if episode > 0:
            obs, info = env.reset()
        eps = epsilon_at(episode, opts)
        ret, steps, done, success = 0.0, 0, False, False
        while not done:
            if rng.random() < eps:
                action = int(rng.integers(0, 5))
            else:
                action, _ = greedy_action(q, obs)
            next_obs, reward, terminated, truncated, step_info = env.step(action)
            buffer.add(obs, action, reward, next_obs, terminated)  # truncation bootstraps
            obs, ret, steps, total_steps = next_obs, ret + reward, steps + 1, total_steps + 1
            done, success = terminated or truncated, bool(step_info.get("is_success", False))
            if total_steps >= opts.learning_starts and total_steps % opts.train_every == 0:
                b_obs, b_act, b_rew, b_next, b_done = buffer.sample(rng, opts.batch)
                with torch.no_grad():
                    target_q = b_rew + opts.gamma * target(b_next).max(1).values * (1.0 - b_done)
                pred = q(b_obs).gather(1, b_act.unsqueeze(1)).squeeze(1)
                loss = loss_fn(pred, target_q)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                updates += 1
                last_loss = float(loss.detach())
                if updates % opts.target_every == 0:
                    with torch.no_grad():
                        for tp, p in zip(target.parameters(), q.parameters(), strict=True):
                            tp.mul_(1.0 - opts.tau).add_(p, alpha=opts.tau)
        result.history.append(EpisodeLog(episode, steps, total_steps, eps, ret, ret + info["start_shaping"],
                                         success, last_loss))
        if on_episode is not None and on_episode(total_steps, q):
            break
        if (episode + 1) % opts.eval_every == 0 and total_steps >= opts.learning_starts:
            ev = run_greedy(q, env_options, eval_starts)
            record = {"episode": episode, "total_steps": total_steps, "success_rate": float(ev["success"].mean()),
                      "min_net_return": float(ev["net_return"].min()),
                      "mean_net_return": float(ev["net_return"].mean())}
            result.evals.append(record)
            if (record["min_net_return"] >= opts.stop_min_net_return
                    and record["mean_net_return"] >= opts.stop_mean_net_return):
                result.stopped_early = True
                break
    env.close()
    result.seconds = time.perf_counter() - t0
    q.eval()
    return result
