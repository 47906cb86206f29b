"""Option types and value parsers shared by several commands (bad values are exit 2).

``seed_option`` and ``workers_option`` are the one declaration of ``--seed`` and ``--workers``
for every command that has them, so they are validated the same way everywhere.
"""

from __future__ import annotations

from typing import Any

import typer
from artuga.core.errors import UsageError

SEED_MAX = 2**32 - 1  # numpy, torch and Python's random all accept 0..2^32-1


def seed_option(default: int | None = 0, help: str = "Random seed: same seed, same bytes.") -> Any:
    """``--seed S``: an integer 0..2^32-1 (anything else: one-line usage error, exit 2)."""
    return typer.Option(default, "--seed", min=0, max=SEED_MAX, metavar="S", help=help)


def workers_option(help: str = "Worker processes (output does not depend on it).") -> Any:
    """``--workers W``: an integer >= 1; not given: the cores this process may use."""
    return typer.Option(None, "--workers", min=1, max=256, metavar="W",
                        help=f"{help} Default: the CPU cores this process may use.")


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
