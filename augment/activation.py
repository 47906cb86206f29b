"""Modality activation cases (the paper's Fig. 3): augmented copies with only some sensors on.

A case is a non-empty subset of the three modalities left **on**; the others are zeroed
with :func:`artuga.augment.dropout.drop_modalities`, exactly what ``artuga eval
--disable`` feeds a model for a failed sensor. The seven cases are the rows of the
paper's Table II. ``artuga augment`` gives each augmented copy one case; the shares say
which fraction of the copies gets which, and :func:`plan_cases` turns them into exact
counts (largest remainder), spread over the copies by a seeded permutation, so the
output still depends only on the inputs and the options.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from artuga.augment.channels import CHANNELS
from artuga.core.errors import UsageError

#: The seven cases in Table II's order: key -> modalities left on.
CASES: dict[str, tuple[str, ...]] = {
    "L": ("lidar",),
    "T": ("thermal",),
    "V": ("visual",),
    "LT": ("thermal", "lidar"),
    "TV": ("visual", "thermal"),
    "LV": ("visual", "lidar"),
    "all": ("visual", "thermal", "lidar"),
}

#: ``artuga augment``'s default shares of the copies (docs/augment.md#activation-cases says
#: how they were chosen). Thermal alone, the weakest sensor, gets the largest single share.
DEFAULT_SHARES: dict[str, float] = {"L": 0.05, "T": 0.25, "V": 0.15, "LT": 0.10, "TV": 0.10, "LV": 0.05,
                                    "all": 0.30}

_LETTERS = {"l": "lidar", "t": "thermal", "v": "visual"}


def case_key(active: Sequence[str]) -> str:
    """The key of the case with ``active`` modalities on ('thermal', 'lidar' -> 'LT')."""
    want = set(active)
    for key, on in CASES.items():
        if set(on) == want:
            return key
    raise ValueError(f"no activation case has exactly {sorted(want)} on")


def disabled_of(key: str, channels: Sequence[str] = CHANNELS) -> tuple[str, ...]:
    """Modalities a case switches off, in ``channels`` order."""
    return tuple(c for c in channels if c not in CASES[key])


def parse_shares(text: str) -> dict[str, float] | None:
    """``--activation``: 'default', 'off' (None), or 'KEY=SHARE,...' (e.g. 'T=0.3,all=0.7').

    Keys are the cases' letters (L, T, V, LT, TV, LV, all; any order and case: 'tl' is LT);
    shares are non-negative and normalised to sum 1; cases left out get 0.
    """
    t = str(text).strip()
    if t.lower() == "default":
        return dict(DEFAULT_SHARES)
    if t.lower() in ("off", "none"):
        return None
    shares = {k: 0.0 for k in CASES}
    for part in (p.strip() for p in t.split(",") if p.strip()):
        key_text, _, value = part.partition("=")
        key = _key_of(key_text.strip())
        try:
            share = float(value)
        except ValueError as exc:
            raise UsageError(f"--activation: {part!r} must be CASE=SHARE, e.g. T=0.3") from exc
        if not share >= 0 or not np.isfinite(share):
            raise UsageError(f"--activation: share of {key} must be a number >= 0 (got {value!r})")
        shares[key] += share
    total = sum(shares.values())
    if total <= 0:
        raise UsageError(f"--activation needs at least one positive share (got {text!r}); "
                         "'off' turns the cases off")
    return {k: v / total for k, v in shares.items()}


def _key_of(text: str) -> str:
    if text.lower() == "all":
        return "all"
    names = {_LETTERS.get(ch) for ch in text.lower()}
    if not text or None in names:
        raise UsageError(f"--activation: unknown case {text!r} (choose from {', '.join(CASES)})")
    return case_key(tuple(n for n in names if n is not None))


def shares_tuple(shares: Mapping[str, float]) -> tuple[tuple[str, float], ...]:
    """Shares as a hashable tuple in CASES order (for the frozen AugmentConfig)."""
    return tuple((k, float(shares.get(k, 0.0))) for k in CASES)


def case_counts(n: int, shares: Mapping[str, float]) -> dict[str, int]:
    """Exact copies per case for ``n`` copies: floor of n * share, remainders to the largest fractions."""
    keys = list(CASES)
    raw = np.array([n * float(shares.get(k, 0.0)) for k in keys])
    counts = np.floor(raw).astype(int)
    left = n - int(counts.sum())
    order = np.argsort(-(raw - counts), kind="stable")
    counts[order[:left]] += 1
    return dict(zip(keys, counts.tolist(), strict=True))


def plan_cases(n: int, shares: Mapping[str, float], seed: int) -> list[str]:
    """One case key per copy ``(n,)``: the counts of :func:`case_counts`, in a seeded random order."""
    counts = case_counts(n, shares)
    keys = np.array([k for k, c in counts.items() for _ in range(c)], dtype=object)
    order = np.random.default_rng([seed, 0x616374]).permutation(n)
    return [str(k) for k in keys[order]]
