"""How `artuga fuse` maps temperatures (kelvin) onto the 8-bit thermal channel (docs/fusion.md#thermal).

Three modes, each a pure function of one frame's apparent temperatures ``(H, W)`` kelvin
-> ``(H, W)`` float32 in [0, 1] (clipped):

- ``ambient`` (default): relative to the frame's ambient level, the median temperature of
  the thermal frame: ``(T - median - lo) / (hi - lo)`` with the span ``(lo, hi)`` in kelvin
  (default -10..+30 K). A heated element 20 K above its surroundings has the same grey level
  on a 272 K night and on a 306 K afternoon, and a 40 K span gives 6.4 grey levels per
  kelvin (the fixed range: 4.25).
- ``fixed``: one range for every frame, ``(T - lo) / (hi - lo)`` (default 273.15-333.15 K,
  0-60 degC): a temperature always has the same grey level.
- ``percentile``: each frame's 1st-99th percentile stretched onto 0..1 (the most contrast,
  no common scale; ``--thermal-range auto``).

The mode and its parameters are written to dataset.yaml (``fuse``) and stored in every
checkpoint trained on that dataset, so ``artuga predict --capture`` fuses a capture the way
the model's training data was fused, and ``predict``/``eval`` refuse a dataset fused another
way (:func:`check_same_mapping`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError
from artuga.fusion.options import THERMAL_MODES, FuseConfig

DEFAULT_RANGE_K: tuple[float, float] = FuseConfig.thermal_range_k or (273.15, 333.15)
DEFAULT_SPAN_K: tuple[float, float] = FuseConfig.thermal_span_k
PERCENTILES = (1.0, 99.0)
MIN_PERCENTILE_SPAN_K = 0.5  # a flat frame is not stretched beyond 0.5 K over the 8 bits


@dataclass(frozen=True)
class ThermalMapping:
    """One thermal mode with its parameters (``range_k`` for fixed, ``span_k`` for ambient)."""

    mode: str = "ambient"
    range_k: tuple[float, float] = DEFAULT_RANGE_K
    span_k: tuple[float, float] = DEFAULT_SPAN_K

    def __post_init__(self) -> None:
        if self.mode not in THERMAL_MODES:
            raise ValueError(f"thermal mode must be one of {', '.join(THERMAL_MODES)} (got {self.mode!r})")
        if not self.range_k[1] > self.range_k[0] > 0:
            raise ValueError(f"thermal range must be LO-HI kelvin with 0 < LO < HI (got {self.range_k})")
        if not self.span_k[1] > self.span_k[0]:
            raise ValueError(f"thermal span must be LO < HI kelvin (got {self.span_k})")
        # the parameters another mode would use are not part of this mapping: equal mappings compare equal
        if self.mode != "fixed":
            object.__setattr__(self, "range_k", DEFAULT_RANGE_K)
        if self.mode != "ambient":
            object.__setattr__(self, "span_k", DEFAULT_SPAN_K)

    def to_dict(self) -> dict[str, Any]:
        """The mapping as a ``fuse`` block's keys (what :func:`mapping_from_fuse` reads back)."""
        return {"thermal_mode": self.mode,
                "thermal_range_k": None if self.mode == "percentile" else [float(v) for v in self.range_k],
                "thermal_span_k": [float(v) for v in self.span_k]}

    def fuse_options(self) -> dict[str, Any]:
        """FuseConfig keyword arguments that select this mapping."""
        return {"thermal_mode": self.mode,
                "thermal_range_k": None if self.mode == "percentile" else self.range_k, "thermal_span_k": self.span_k}

    @property
    def units(self) -> str:
        """What 0..255 of the channel means (dataset.yaml ``fuse.thermal_units``)."""
        return {"ambient": "kelvin above the frame median", "fixed": "kelvin", "percentile": "auto"}[self.mode]

    def describe(self) -> str:
        if self.mode == "ambient":
            return f"ambient (median {self.span_k[0]:+g}..{self.span_k[1]:+g} K)"
        if self.mode == "percentile":
            return "percentile (1-99 % per frame)"
        return f"fixed ({self.range_k[0]:g}-{self.range_k[1]:g} K)"


def normalize_kelvin(kelvin: np.ndarray, mapping: ThermalMapping) -> np.ndarray:
    """Apparent temperatures ``(H, W)`` kelvin -> ``(H, W)`` float32 in [0, 1] under ``mapping``."""
    k = np.asarray(kelvin, dtype=np.float32)
    if mapping.mode == "fixed":
        lo, hi = mapping.range_k
    elif mapping.mode == "percentile":
        lo, hi = np.percentile(k, PERCENTILES)  # float32 scalars: the arithmetic stays in float32
        hi = max(hi, lo + MIN_PERCENTILE_SPAN_K)
    else:
        ref = float(np.median(k))
        lo, hi = ref + mapping.span_k[0], ref + mapping.span_k[1]
    return np.clip((k - lo) / (hi - lo), 0.0, 1.0)


def mapping_from_fuse(block: Mapping[str, Any] | None) -> ThermalMapping:
    """The mapping a dataset.yaml ``fuse`` block (or a checkpoint's copy) describes.

    A block written before the modes existed has no ``thermal_mode``: a ``thermal_range_k``
    list means fixed, null means percentile. No block at all (a dataset that was not fused
    by artuga) reads as the fixed default.
    """
    block = dict(block or {})
    mode = block.get("thermal_mode")
    try:
        if mode is None:  # written before the modes: a range list is fixed, null is percentile
            mode = "percentile" if "thermal_range_k" in block and block["thermal_range_k"] is None else "fixed"
        rng = block.get("thermal_range_k") or DEFAULT_RANGE_K
        span = block.get("thermal_span_k") or DEFAULT_SPAN_K
        return ThermalMapping(str(mode), (float(rng[0]), float(rng[1])), (float(span[0]), float(span[1])))
    except (TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"fuse block has an unreadable thermal mapping ({exc})") from exc


def fuse_mapping(config: FuseConfig) -> ThermalMapping:
    """The mapping `artuga fuse`'s options select (``thermal_mode`` fixed with no range: percentile)."""
    mode, range_k = config.thermal_mode, config.thermal_range_k
    if mode == "fixed" and range_k is None:  # the spelling from before the modes
        mode = "percentile"
    return ThermalMapping(mode, DEFAULT_RANGE_K if range_k is None else tuple(range_k), tuple(config.thermal_span_k))


def dataset_mapping(extra: Mapping[str, Any], where: Path | None = None) -> ThermalMapping:
    """The mapping of a dataset from dataset.yaml's extra keys; DataError naming ``where`` if unreadable."""
    try:
        return mapping_from_fuse(extra.get("fuse") if isinstance(extra.get("fuse"), Mapping) else None)
    except ValueError as exc:
        raise DataError(str(exc), where) from exc


def model_mapping(meta: Mapping[str, Any]) -> ThermalMapping | None:
    """The mapping a checkpoint (or an ONNX model's metadata) was trained on; None when not recorded."""
    block = meta.get("thermal")
    if not isinstance(block, Mapping):
        return None
    try:
        return mapping_from_fuse(block)
    except ValueError:
        return None


def check_same_mapping(model: ThermalMapping | None, data: ThermalMapping, where: Path | None) -> None:
    """DataError when a model trained on one thermal mapping is given data fused with another.

    ``model`` None (a checkpoint from before the modes were recorded) accepts any data.
    """
    if model is not None and model != data:
        raise DataError(f"the thermal channel was fused as {data.describe()}, the model was trained on "
                        f"{model.describe()}; fuse again with the model's mode (artuga fuse --thermal ...)",
                        where)
