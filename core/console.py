"""Rich output on stderr and progress bars that hide themselves when not wanted.

stdout is reserved for machine-readable output (``--json``); everything meant
for a person goes to stderr.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

from rich.console import Console

T = TypeVar("T")

_CONSOLE_ARGS: dict[str, Any] = {"stderr": True, "highlight": False}
err_console = Console(**_CONSOLE_ARGS)

_state = {"quiet": False, "debug": False}


def renew_console() -> None:
    """Set :data:`err_console` up again, in place (modules hold it by name), for this process's
    stderr: a forked pipeline stage writes to a pipe where its parent may have had a terminal."""
    err_console.__init__(**_CONSOLE_ARGS)


def set_flags(*, quiet: bool | None = None, debug: bool | None = None) -> None:
    if quiet is not None:
        _state["quiet"] = quiet
    if debug is not None:
        _state["debug"] = debug


def is_quiet() -> bool:
    return _state["quiet"]


def is_debug() -> bool:
    return _state["debug"] or os.environ.get("ARTUGA_DEBUG", "") not in ("", "0")


def info(message: str) -> None:
    """A line for the person at the terminal (stderr), suppressed by --quiet."""
    if not _state["quiet"]:
        err_console.print(message)


def warn(message: str) -> None:
    """A one-line warning on stderr (always shown)."""
    err_console.print(f"[yellow]warning:[/yellow] {message}", soft_wrap=True)


def emit_json(obj: Any) -> None:
    """Print one JSON object on stdout and nothing else."""
    sys.stdout.write(json.dumps(obj, sort_keys=False) + "\n")
    sys.stdout.flush()


def progress(items: Iterable[T], total: int | None, description: str) -> Iterator[T]:
    """Iterate ``items`` with a rich progress bar on stderr.

    The bar is hidden with --quiet or when stderr is not a terminal.
    """
    if _state["quiet"] or not err_console.is_terminal:
        yield from items
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=err_console, transient=True) as bar:
        task = bar.add_task(description, total=total)
        for item in items:
            yield item
            bar.advance(task)
