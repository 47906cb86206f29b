"""A folder of shared test data, built once by whichever process takes its lock first (the xdist
workers of a session, or a background build one of them started): see conftest.built_once."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path


def build_locked(folder: Path, build: Callable[[Path], None]) -> Path:
    """``folder``, filled by ``build(folder)`` unless its ``.done`` mark says it already was.

    The first to take ``folder.lock`` builds; the others wait and reuse. A build that failed (or was
    killed) leaves no ``.done`` mark and is redone by the next that asks.
    """
    from filelock import FileLock

    with FileLock(str(folder) + ".lock"):
        if not (folder / ".done").exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            build(folder)
            (folder / ".done").touch()
    return folder
