"""Parsing of the CLI's ``A-B`` percent ranges and modality lists (pure, no I/O)."""

from __future__ import annotations

import re
from collections.abc import Sequence

from artuga.core.errors import UsageError

_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)"
_RANGE = re.compile(rf"^\s*({_NUMBER})\s*(?:-\s*({_NUMBER})\s*)?$")


def parse_percent_range(text: str, option: str, low: float, high: float,
                        unit: str = "percent", example: str = "50-90") -> tuple[float, float]:
    """Parse ``'A-B'`` (or a single ``'A'``) in percent (or ``unit``) into ``(A, B)``.

    Signed values are allowed (``'-90--10'``, ``'-50-50'``). Raises UsageError
    naming ``option`` when the text is not a range, ``A > B``, or a bound lies
    outside ``[low, high]``.
    """
    m = _RANGE.match(str(text))
    if m is None:
        raise UsageError(f"{option} must be a range A-B in {unit}, e.g. {example} (got {text!r})")
    a = float(m.group(1))
    b = float(m.group(2)) if m.group(2) is not None else a
    if a > b:
        raise UsageError(f"{option} range must have A <= B (got {text!r}; "
                         f"did you mean {m.group(2)}-{m.group(1)}?)")
    if a < low or b > high:
        raise UsageError(f"{option} must lie within {low:g}..{high:g} {unit} (got {text!r})")
    return a, b


def parse_modalities(text: str | None, channels: Sequence[str], option: str = "--drop") -> tuple[str, ...]:
    """Parse a comma list of modality names (``'lidar,thermal'``) checked against ``channels``."""
    if text is None or str(text).strip() == "":
        return ()
    names = tuple(dict.fromkeys(s.strip().lower() for s in str(text).split(",") if s.strip()))
    unknown = [n for n in names if n not in channels]
    if unknown or not names:
        raise UsageError(f"{option}: unknown modality {', '.join(unknown) or repr(text)} "
                         f"(choose from {','.join(channels)})")
    return names


def parse_probability(text: str | float, option: str) -> float:
    """A number in [0, 1]; UsageError naming ``option`` otherwise."""
    try:
        value = float(text)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{option} must be a number in [0, 1] (got {text!r})") from exc
    if not 0.0 <= value <= 1.0:
        raise UsageError(f"{option} must be in [0, 1] (got {text!r})")
    return value


def parse_int(text: str | int, option: str, minimum: int) -> int:
    """An integer >= ``minimum``; UsageError naming ``option`` otherwise."""
    try:
        value = int(str(text).strip())
    except ValueError as exc:
        raise UsageError(f"{option} must be an integer (got {text!r})") from exc
    if value < minimum:
        raise UsageError(f"{option} must be >= {minimum} (got {text!r})")
    return value
