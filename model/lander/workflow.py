"""What ``artuga land train / sim / --replay`` do, as library calls that write their files.

train: the policy file, ``<stem>_episodes.csv`` (one row per training episode) and
``<stem>_return.png`` (episode return and moving average) beside it, written as one set
(artuga.core.fileset: a kill leaves the old three or the new three); same seed, same bytes.
sim: ``DIR/sim.json`` (the summary), ``DIR/trials.csv`` (one row per flight) and
``DIR/trajectories.png`` (3-D and top views of the first flights), written as one folder.
replay: actions.csv and, beside it, ``<stem>_path.png``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from artuga.core.fileset import atomic_files
from artuga.core.io import atomic_dir
from artuga.model.lander.dqn import DQNOptions, TrainResult, run_greedy, sample_starts, train
from artuga.model.lander.env import EnvOptions
from artuga.model.lander.flight import FlightOptions, Trial, simulate, summarise
from artuga.model.lander.policy import Policy, load_policy, save_policy

Progress = Callable[[Iterator[int], int, str], Iterator[int]]
EPISODE_COLUMNS = ["episode", "steps", "total_steps", "epsilon", "return", "net_return", "success", "loss"]
TRAJECTORY_FIGURE_TRIALS = 12


def sibling(path: Path, suffix: str) -> Path:
    return path.with_name(f"{path.stem}{suffix}")


def episodes_frame(result: TrainResult) -> pd.DataFrame:
    rows = [[h.episode, h.steps, h.total_steps, h.epsilon, h.ret, h.net_return, int(h.success), h.loss]
            for h in result.history]
    return pd.DataFrame(rows, columns=EPISODE_COLUMNS)


def train_to_files(out: str | Path, env: EnvOptions, opts: DQNOptions, progress: Progress | None = None,
                   eval_starts: int = 0, eval_seed: int | None = None) -> dict[str, Any]:
    """Train, write the policy, its episode CSV and figure as one set; return the summary (``--json``).

    The summary has the training's wall time (``seconds``); the files do not (same seed, same bytes).
    """
    from artuga.model.lander.figures import training_curve

    out = Path(out)
    with atomic_files([sibling(out, "_episodes.csv"), sibling(out, "_return.png"), out]) as (csv, png, pt):
        result = train(env, opts, progress)
        training = {"episodes": len(result.history), "total_steps": result.total_steps,
                    "stopped_early": result.stopped_early}
        frame = episodes_frame(result)
        frame.to_csv(csv, index=False, float_format="%.6g")
        training_curve(frame["return"].to_numpy(), png, evals=result.evals)
        save_policy(pt, Policy(result.q, env, opts), training)
    summary: dict[str, Any] = {"policy": str(out), **training, "seconds": round(result.seconds, 3),
                               "resolution": env.resolution, "seed": opts.seed}
    if result.evals:
        summary["last_eval_success_rate"] = result.evals[-1]["success_rate"]
    if eval_starts > 0:
        seed = eval_seed if eval_seed is not None else opts.seed + 1_000_003
        ev = run_greedy(result.q, env, sample_starts(env, eval_starts, seed))
        summary["grid_success_rate"] = float(ev["success"].mean())
    return summary


def trials_frame(trials: list[Trial]) -> pd.DataFrame:
    rows = []
    for i, t in enumerate(trials):
        td = t.touchdown if t.touchdown is not None else np.full(3, np.nan)
        rows.append([i, *t.start, t.outcome, int(t.success), t.deviation_m, td[0], td[1], t.decisions,
                     t.flight_time_s, sum(1 for e in t.log if "safe" in e)])
    return pd.DataFrame(rows, columns=["trial", "start_x_m", "start_y_m", "start_z_m", "outcome", "success",
                                       "deviation_m", "touchdown_x_m", "touchdown_y_m", "decisions",
                                       "flight_time_s", "safe_decisions"])


def sim_to_files(policy: Policy, trials: int, opts: FlightOptions, seed: int, out: str | Path | None,
                 starts: np.ndarray | None = None, observer=None, progress: Progress | None = None,
                 overwrite: bool = True, extra: dict[str, Any] | None = None,
                 filter_opts=None, on_flown: Callable[[list[Trial]], None] | None = None) -> dict[str, Any]:
    """Fly ``trials`` landings; with ``out`` write sim.json, trials.csv and trajectories.png there
    (``filter_opts``: the state filter's, model/lander/tracker.py; ``on_flown`` gets the flights)."""
    from artuga.model.lander.figures import trajectories

    flown = simulate(policy, trials, opts, seed, starts=starts, observer=observer, progress=progress,
                     filter_opts=filter_opts)
    if on_flown is not None:
        on_flown(flown)
    summary = {**summarise(flown), "wind_mps": opts.wind_mps, "noise_m": opts.noise_m, "seed": seed,
               **(extra or {})}
    if out is not None:
        with atomic_dir(out, overwrite=overwrite) as tmp:
            trials_frame(flown).to_csv(tmp / "trials.csv", index=False, float_format="%.6f")
            paths = [np.array(t.path) for t in flown[:TRAJECTORY_FIGURE_TRIALS] if len(t.path) > 1]
            if paths:
                from artuga.model.lander.flight import PAD_HALF_M

                half = PAD_HALF_M if opts.pad_half_m is None else opts.pad_half_m
                trajectories(paths, tmp / "trajectories.png", half, policy.grid.xy_limit,
                             policy.grid.z_limit,
                             title=f"{len(paths)} landings, wind {opts.wind_mps:g} m/s, noise {opts.noise_m:g} m")
            (tmp / "sim.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def replay_to_files(policy_path: str | Path, detections: str | Path, K: np.ndarray, dist: np.ndarray | None,
                    image_size: tuple[int, int], out: str | Path, conf: float,
                    resolution: float | None = None, filter_opts=None) -> dict[str, Any]:
    """Replay, write actions.csv and its figure (``filter_opts``: the state filter's, None: none); the summary."""
    from artuga.model.lander.figures import replay_path
    from artuga.model.lander.flight import PAD_HALF_M
    from artuga.model.lander.replay import ReplayOptions, read_detections, replay, replay_summary, write_actions

    policy = load_policy(policy_path, resolution)
    det = read_detections(detections, image_size)
    actions = replay(policy, det, K, dist, ReplayOptions(conf=conf), filter_opts=filter_opts)
    out = Path(out)
    states = actions[["dx_m", "dy_m", "dz_m"]].to_numpy(np.float64)
    wps = actions[["wp_x_m", "wp_y_m", "wp_z_m"]].to_numpy(np.float64)
    write_actions(out, actions)
    figure = sibling(out, "_path.png")
    replay_path(states, wps, actions["mode"].tolist(), figure, PAD_HALF_M)
    return {"out": str(out), "frames": len(actions), "figure": str(figure), **replay_summary(actions)}
