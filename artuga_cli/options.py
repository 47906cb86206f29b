"""Parsers for option values shared by several commands (they raise UsageError: exit 2)."""

from __future__ import annotations

from artuga.core.errors import UsageError


def parse_size(text: str | None, option: str = "--image-size") -> tuple[int, int] | None:
    """'WxH' -> (W, H); raises UsageError (exit 2) on anything else."""
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise UsageError(f"{option} must look like WxH, e.g. 1920x1200 (got {text!r})") from exc
    if w <= 0 or h <= 0:
        raise UsageError(f"{option} must be positive (got {text!r})")
    return w, h
