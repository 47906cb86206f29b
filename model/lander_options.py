"""The lander's options, one dataclass per stage, with their defaults (docs/lander.md).

They import nothing heavy (no gymnasium, torch or pandas), so the command line takes its
defaults from them without slowing ``artuga --help``; the lander modules re-export them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from artuga.model.lander.grid import Grid

LEAVE_RULES = ("previous", "zero")
RESOLUTIONS = (1.0, 0.5, 0.25)  # grid resolutions of the paper (m)
DEFAULT_BRIDGE = 3  # decisions in a row the state filter's prediction may stand in for a detection (tracker.py)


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


@dataclass(frozen=True)
class EnvOptions:
    """Everything that defines the task; the policy file records it."""

    resolution: float = 1.0
    reward: RewardOptions = field(default_factory=RewardOptions)
    start_min_z_m: float | None = None  # None: one cell above the ground
    start_max_z_m: float | None = None  # None: the top of the grid
    start_xy_m: float | None = None  # half-width of the square of start cells; None: the whole grid
    max_steps: int | None = None  # None: Grid.default_max_steps() (100 at 1 m)

    @property
    def grid(self) -> Grid:
        from artuga.model.lander.grid import Grid

        return Grid(self.resolution)

    def episode_limit(self) -> int:
        return self.grid.default_max_steps() if self.max_steps is None else int(self.max_steps)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["reward"] = self.reward.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EnvOptions:
        d = dict(d)
        d["reward"] = RewardOptions.from_dict(d.get("reward", {}))
        return cls(**d)


@dataclass(frozen=True)
class DQNOptions:
    """The training recipe; defaults are the paper's Table V plus our measured choices."""

    episodes: int = 5000
    seed: int = 0
    epsilon_start: float = 1.0
    epsilon_end: float = 0.1
    epsilon_decay: float = 0.005  # per episode (docs/formats.md: the paper's schedule)
    gamma: float = 0.99
    lr: float = 1e-3
    batch: int = 32
    tau: float = 0.01
    target_every: int = 1  # soft update every N gradient steps
    buffer: int = 50_000
    learning_starts: int = 1000  # environment steps of random warm-up before the first update
    train_every: int = 1  # environment steps per gradient step
    loss: str = "huber"  # huber (smooth L1) or mse
    eval_every: int = 25  # episodes between greedy evaluations of the stopping rule
    eval_episodes: int = 100  # the stopping window: greedy episodes from fixed starts
    eval_seed: int = 7919  # seed of the evaluation starts (never a test seed)
    stop_min_net_return: float = 0.0  # every window episode's net return at least this
    stop_mean_net_return: float = 250.0  # and their mean at least this
    threads: int = 1  # torch CPU threads: 1 is fastest for this network (measured)

    def __post_init__(self) -> None:
        if self.loss not in ("huber", "mse"):
            raise ValueError(f"loss must be huber or mse (got {self.loss!r})")
        for name in ("episodes", "batch", "buffer", "train_every", "target_every", "eval_every",
                     "eval_episodes", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1 (got {getattr(self, name)})")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class FlightOptions:
    dt: float = 0.05  # control period (s)
    max_speed_xy: float = 1.0  # m/s
    max_speed_z: float = 0.5  # m/s
    max_accel: float = 3.0  # m/s^2 (about 17 degrees of tilt)
    kp_pos: float = 1.5  # 1/s
    kp_vel: float = 3.0  # 1/s
    ki_vel: float = 2.0  # 1/s^2
    drag: float = 0.3  # 1/s
    wind_mps: float = 0.0
    gust_ratio: float = 0.3
    gust_tau_s: float = 2.0
    noise_m: float = 0.025
    reach_tol_m: float = 0.15
    decision_timeout_s: float = 8.0
    hold_decisions: int = 2  # decisions to hover before climbing (ReplayOptions too)
    pad_half_m: float | None = None  # success = touch-down within this of the centre; None: the pad's half-size
    max_decisions: int | None = None  # None: the policy's episode step limit

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class ReplayOptions:
    conf: float = 0.5  # a detection is confident at score >= conf (docs/metrics.md: tau)
    hold_decisions: int = 2  # as FlightOptions
