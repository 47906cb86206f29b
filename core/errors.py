"""Typed errors raised by library code; the CLI turns them into one-line messages.

`ArtugaError` and subclasses carry the exit code the CLI uses: 1 for bad data
(a file that is missing, malformed or inconsistent), 2 for bad usage.
"""

from __future__ import annotations

from pathlib import Path


class ArtugaError(Exception):
    """Base class. ``str(err)`` is the one-line message shown to the user."""

    exit_code = 1

    def __init__(self, message: str, path: str | Path | None = None) -> None:
        self.path = None if path is None else Path(path)
        super().__init__(f"{path}: {message}" if path is not None else message)


class DataError(ArtugaError):
    """Input data is missing, unreadable, malformed or inconsistent (exit 1)."""


class OutputError(ArtugaError):
    """An output location cannot be written, or is not empty (exit 1)."""


class UsageError(ArtugaError):
    """The command was called with values that make no sense (exit 2)."""

    exit_code = 2
