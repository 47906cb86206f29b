"""Figures of the lander: training return with its moving average (the paper's figure),
3-D and top-view trajectories of simulated landings, and the path of a replay."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from artuga.core.io import atomic_path


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    _plt().close(fig)


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """(N,) -> (N,) mean of the last ``window`` values (fewer at the start)."""
    v = np.asarray(values, dtype=np.float64)
    c = np.cumsum(np.concatenate([[0.0], v]))
    idx = np.arange(1, len(v) + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


def training_curve(returns: Sequence[float], path: str | Path, window: int = 50,
                   evals: Sequence[dict] | None = None) -> None:
    """Episode return and its moving average over episodes."""
    plt = _plt()
    r = np.asarray(returns, dtype=np.float64)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(np.arange(len(r)), r, lw=0.6, color="#9bb7d4", label="episode return")
    ax.plot(np.arange(len(r)), moving_average(r, window), lw=2, color="#1f4e79", label=f"moving average ({window})")
    if evals:
        ax2 = ax.twinx()
        ax2.plot([e["episode"] for e in evals], [e["success_rate"] for e in evals], "o-", color="#c0504d", ms=3,
                 lw=1, label="greedy success (stopping window)")
        ax2.set_ylim(-0.02, 1.02)
        ax2.set_ylabel("greedy success")
        ax2.legend(loc="lower right", fontsize=8)
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, path)


def _pad(ax, half: float) -> None:
    ax.add_patch(_plt().Rectangle((-half, -half), 2 * half, 2 * half, color="#8fbc8f", alpha=0.6, lw=0))


def trajectories(paths: Sequence[np.ndarray], path: str | Path, pad_half_m: float, limit: float = 6.0,
                 top: float = 8.0, title: str = "") -> None:
    """3-D view and top view of flown paths ((T, 3) each, pad frame); start o, touch-down x."""
    plt = _plt()
    fig = plt.figure(figsize=(10, 4.6))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    colours = plt.cm.viridis(np.linspace(0, 1, max(1, len(paths))))
    sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * pad_half_m
    ax3.plot(sq[:, 0], sq[:, 1], 0, color="#2e7d32")
    for p, c in zip(paths, colours, strict=False):
        p = np.asarray(p)
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=c, lw=1)
        ax3.scatter(*p[0], color=c, marker="o", s=12)
        ax2.plot(p[:, 0], p[:, 1], color=c, lw=1)
        ax2.plot(p[0, 0], p[0, 1], "o", color=c, ms=3)
        ax2.plot(p[-1, 0], p[-1, 1], "x", color="k", ms=4)
    ax3.set(xlim=(-limit, limit), ylim=(-limit, limit), zlim=(0, top), xlabel="x (m)", ylabel="y (m)",
            zlabel="z (m)")
    _pad(ax2, pad_half_m)
    ax2.set(xlim=(-limit, limit), ylim=(-limit, limit), xlabel="x (m)", ylabel="y (m)", aspect="equal",
            title="top view")
    ax2.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.subplots_adjust(wspace=0.35)
    _save(fig, path)


def replay_path(states: np.ndarray, waypoints: np.ndarray, modes: Sequence[str], path: str | Path,
                pad_half_m: float) -> None:
    """The replayed estimates (N, 3) and next waypoints (N, 3), NaN rows for safe-behaviour frames."""
    plt = _plt()
    fig = plt.figure(figsize=(10, 4.6))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    ok = np.isfinite(states).all(1)
    s, w = states[ok], waypoints[ok]
    ax3.plot(s[:, 0], s[:, 1], s[:, 2], "-o", ms=2, lw=1, label="state from detection")
    ax3.plot(w[:, 0], w[:, 1], w[:, 2], "x", ms=3, color="#c0504d", label="next waypoint")
    ax3.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax3.legend(fontsize=7)
    _pad(ax2, pad_half_m)
    ax2.plot(s[:, 0], s[:, 1], "-o", ms=2, lw=1)
    ax2.plot(w[:, 0], w[:, 1], "x", ms=3, color="#c0504d")
    n_safe = int(sum(m != "policy" for m in modes))
    ax2.set(xlabel="x (m)", ylabel="y (m)", aspect="equal",
            title=f"top view ({ok.sum()} decisions, {n_safe} safe-behaviour frames)")
    ax2.grid(alpha=0.3)
    _save(fig, path)
