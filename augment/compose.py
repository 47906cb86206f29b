"""A configured pipeline of transforms applied with probabilities.

Order (fixed, by what each op models): geometry first (hflip, vflip, zoom), then
the scene and the atmosphere (brightness, fog), then the sensors (salt-and-
pepper dead/saturated pixels), then sensor failure (modality dropout, which
leaves a dead channel at exactly zero, with no noise on it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from artuga.augment.activation import DEFAULT_SHARES, shares_tuple
from artuga.augment.channels import CHANNELS
from artuga.augment.dropout import drop_modalities, random_drop
from artuga.augment.fog import fog
from artuga.augment.geometric import hflip, vflip, zoom
from artuga.augment.noise import salt_pepper
from artuga.augment.photometric import brightness

OpResult = tuple[np.ndarray, np.ndarray, str]
WEATHER_OPS = ("brightness", "fog")  # what --weather-on restricts
WEATHER_ON = ("any", "all")  # weather on any copy, or only on copies with every sensor on
OpFn = Callable[..., OpResult]

# name -> (function, whether it takes the channel order)
OPS: dict[str, tuple[OpFn, bool]] = {
    "hflip": (hflip, False),
    "vflip": (vflip, False),
    "zoom": (zoom, False),
    "salt_pepper": (salt_pepper, False),
    "brightness": (brightness, True),
    "fog": (fog, True),
    "drop_modalities": (drop_modalities, True),
}


@dataclass(frozen=True)
class Step:
    """One op of a pipeline: applied with probability ``p``.

    ``params`` are passed as they are; ``ranges`` maps a parameter to a
    ``(low, high)`` interval it is drawn from uniformly for each image.
    """

    name: str
    p: float = 1.0
    params: dict[str, Any] = field(default_factory=dict)
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class Pipeline:
    """Apply ``steps`` in order; ``channels`` is dataset.yaml's channel order."""

    steps: tuple[Step, ...] = ()
    channels: tuple[str, ...] = CHANNELS
    weather_on: str = "any"  # "all": WEATHER_OPS skipped where an activation case switches a sensor off

    def __call__(self, image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator,
                 disabled: Sequence[str] = ()) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """image ``(H, W, 3)`` uint8, boxes ``(N, 4)`` -> new image, boxes, names of the ops applied.

        ``disabled``: modalities switched off after every step (an activation case,
        artuga.augment.activation), zeroed as ``artuga eval --disable`` does. With
        ``weather_on="all"`` a copy with ``disabled`` gets no WEATHER_OPS (drawn before the
        step's probability, so the other copies keep their random numbers).
        """
        out = image
        b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
        applied: list[str] = []
        for step in self.steps:
            if step.name == "drop":
                out, b, desc = random_drop(out, b, rng, step.params["drop"], step.p, self.channels)
                if desc is not None:
                    applied.append(desc)
                continue
            if disabled and self.weather_on == "all" and step.name in WEATHER_OPS:
                continue
            if step.p <= 0.0 or (step.p < 1.0 and rng.random() >= step.p):
                continue
            kwargs = dict(step.params)
            for key, (lo, hi) in step.ranges.items():
                kwargs[key] = float(lo) if lo == hi else float(rng.uniform(lo, hi))
            out, b, desc = apply_op(step.name, out, b, rng, channels=self.channels, **kwargs)
            applied.append(desc)
        if disabled:
            out, b, desc = drop_modalities(out, b, rng, tuple(disabled), self.channels)
            applied.append(desc)
        if out is image:
            out = image.copy()
        return out, b, applied


def apply_op(name: str, image: np.ndarray, boxes: np.ndarray, rng: np.random.Generator,
             channels: Sequence[str] = CHANNELS, **kwargs: Any) -> OpResult:
    """Run the op called ``name`` (see OPS) on one image."""
    fn, takes_channels = OPS[name]
    if takes_channels:
        kwargs["channels"] = channels
    return fn(image, boxes, rng, **kwargs)


@dataclass(frozen=True)
class AugmentConfig:
    """What `artuga augment` applies to each copy; the defaults are the CLI's (docs/augment.md)."""

    hflip: float = 0.5
    vflip: float = 0.5
    salt_pepper: float = 0.002
    # weather only on the copies with every sensor on (docs/augment.md#choosing-the-defaults): the
    # paper's Table III brightness span (bright/dark 10-90 %) on a share of them, fog 50-100 % on all
    brightness: tuple[float, float] | None = (-90.0, 90.0)  # signed percent
    fog: tuple[float, float] | None = (50.0, 100.0)  # percent
    drop: tuple[str, ...] = ()
    drop_p: float = 0.0
    lidar_encoding: str = "intensity"
    # modality activation cases (artuga.augment.activation): (case, share) per case, None = off
    activation: tuple[tuple[str, float], ...] | None = shares_tuple(DEFAULT_SHARES)
    brightness_p: float = 0.3  # share of the copies that get a brightness change (when brightness is set)
    fog_p: float = 1.0  # share of the copies that get fog (when fog is set)
    zoom: tuple[float, float] | None = None  # magnification range (>= 1), as if flown lower
    zoom_p: float = 0.3  # share of the copies that are zoomed (when zoom is set)
    weather_on: str = "all"  # WEATHER_ON: "all" keeps weather to the copies with every sensor on

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"hflip": self.hflip, "vflip": self.vflip, "salt_pepper": self.salt_pepper,
                             "brightness": None if self.brightness is None else list(self.brightness),
                             "fog": None if self.fog is None else list(self.fog),
                             "drop": list(self.drop), "drop_p": self.drop_p, "lidar_encoding": self.lidar_encoding}
        # keys added later are written only when they change something, so a dataset augmented
        # without them reads (and hashes) exactly as before they existed
        if self.brightness is not None and self.brightness_p != 1.0:
            d["brightness_p"] = self.brightness_p
        if self.fog is not None and self.fog_p != 1.0:
            d["fog_p"] = self.fog_p
        if self.activation is not None:
            d["activation"] = dict(self.activation)
        if self.zoom is not None:
            d["zoom"], d["zoom_p"] = list(self.zoom), self.zoom_p
        if self.weather_on != "any":  # absent means "any", the rule of every dataset made before it
            d["weather_on"] = self.weather_on
        return d


def build_pipeline(config: AugmentConfig, channels: Sequence[str] = CHANNELS) -> Pipeline:
    """The pipeline of ``config`` in the fixed op order (see the module docstring)."""
    steps: list[Step] = []
    if config.hflip > 0:
        steps.append(Step("hflip", config.hflip))
    if config.vflip > 0:
        steps.append(Step("vflip", config.vflip))
    if config.zoom is not None and config.zoom_p > 0:
        steps.append(Step("zoom", config.zoom_p, ranges={"factor": config.zoom}))
    if config.brightness is not None:
        steps.append(Step("brightness", config.brightness_p, ranges={"percent": config.brightness}))
    if config.fog is not None:
        steps.append(Step("fog", config.fog_p, params={"lidar_encoding": config.lidar_encoding},
                          ranges={"percent": config.fog}))
    if config.salt_pepper > 0:
        steps.append(Step("salt_pepper", 1.0, params={"amount": config.salt_pepper}))
    if config.drop and config.drop_p > 0:
        steps.append(Step("drop", config.drop_p, params={"drop": tuple(config.drop)}))
    if config.weather_on not in WEATHER_ON:
        raise ValueError(f"weather_on must be one of {WEATHER_ON}, got {config.weather_on!r}")
    if config.weather_on == "all" and config.drop and config.drop_p > 0:
        # drop is drawn after the weather, so it cannot keep weather off the copies it zeroes
        raise ValueError("weather_on 'all' works with the activation cases, not with drop: give weather_on 'any'")
    return Pipeline(tuple(steps), tuple(channels), config.weather_on)

