"""A constant-position Kalman filter of the state between decisions (docs/lander.md#state-filter).

The filtered quantity is the lander's state, the UAV relative to the pad ``(dx, dy, dz)`` in
metres (the pad does not move, so the state changes only by the UAV's own motion). Per
decision ``k``:

- **predict** with the UAV's motion since the last decision as its odometry measures it:
  ``x = x + (odo_k - odo_{k-1})``, ``P = P + Q`` with ``Q = 2 noise_m^2 + drift_m^2`` per axis
  (two odometry readings, each with the simulator's position-sensor noise, and a drift term
  for what odometry misses);
- **correct** with a detection's state (the box centre through the camera model,
  :func:`artuga.model.lander.grid.pixel_to_state`): ``K = P / (P + R)``, ``x = x + K (z - x)``,
  ``P = (1 - K) P`` with ``R = measurement_m^2`` per axis; the first detection initialises
  ``x = z``, ``P = R``;
- **bridge**: a decision without a detection uses the prediction, for at most ``bridge``
  decisions in a row; after that the filter gives no state and the flight's safe behaviour
  (hold, then climb) applies, until a detection corrects it again.

The axes are independent (diagonal covariance), so the filter is three scalar filters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from artuga.model.lander_options import DEFAULT_BRIDGE, FlightOptions

__all__ = ["DEFAULT_BRIDGE", "FilterOptions", "StateFilter"]


@dataclass(frozen=True)
class FilterOptions:
    bridge: int = DEFAULT_BRIDGE  # decisions in a row a prediction may stand in for a detection
    measurement_m: float = 0.1  # std of a detection's state (m), per axis
    drift_m: float = 0.05  # std of the motion odometry misses between decisions (m), per axis
    noise_m: float = FlightOptions.noise_m  # std of one odometry reading (m): the simulator's position-sensor noise


class StateFilter:
    """The filter of the module docstring; :meth:`step` once per decision."""

    def __init__(self, opts: FilterOptions | None = None) -> None:
        self.opts = opts or FilterOptions()
        self.x: np.ndarray | None = None  # (3,) state estimate
        self.P = np.zeros(3)  # (3,) per-axis variance
        self.odo: np.ndarray | None = None  # (3,) odometry at the last decision
        self.gap = 0  # decisions in a row without a detection

    @property
    def q(self) -> float:
        o = self.opts
        return 2.0 * o.noise_m ** 2 + o.drift_m ** 2

    def predict(self, odo: np.ndarray) -> None:
        """Move the estimate by the odometry's (3,) displacement since the last call."""
        odo = np.asarray(odo, dtype=np.float64)
        if self.x is not None and self.odo is not None:
            self.x = self.x + (odo - self.odo)
            self.P = self.P + self.q
        self.odo = odo.copy()

    def correct(self, z: np.ndarray) -> np.ndarray:
        """Fuse a (3,) detection state; returns the (3,) estimate."""
        z = np.asarray(z, dtype=np.float64)
        r = self.opts.measurement_m ** 2
        if self.x is None:
            self.x, self.P = z.copy(), np.full(3, r)
        else:
            k = self.P / (self.P + r)
            self.x = self.x + k * (z - self.x)
            self.P = (1.0 - k) * self.P
        self.gap = 0
        return self.x.copy()

    def step(self, detection: np.ndarray | None, odo: np.ndarray) -> tuple[np.ndarray | None, bool]:
        """One decision: (3,) detection state or None, (3,) odometry -> (estimate or None, bridged).

        ``bridged`` is True when the estimate is a prediction standing in for a missing detection.
        """
        self.predict(odo)
        if detection is not None and np.all(np.isfinite(detection)):
            return self.correct(detection), False
        self.gap += 1
        if self.x is None or self.gap > self.opts.bridge:
            return None, False
        return self.x.copy(), True
