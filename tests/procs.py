"""Real processes for the interruption tests: start artuga tagged, kill it, find what is left.

Every process a test starts carries ``ARTUGA_TEST_TAG=<tag>`` in its environment, and so does
everything it starts (worker pools, the pipeline's stage processes): scanning /proc for the tag
finds every process of ours, even after its parent died and it was re-parented.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path

TAG_ENV = "ARTUGA_TEST_TAG"


def new_tag() -> str:
    return uuid.uuid4().hex


def start(args: list[str], cwd: Path, tag: str) -> subprocess.Popen:
    """``python -m artuga --quiet ARGS`` in ``cwd``, tagged; stderr goes to ``cwd/stderr-<tag>.txt``."""
    env = {**os.environ, TAG_ENV: tag}
    err = open(cwd / f".stderr-{tag}.txt", "w")  # noqa: SIM115 - closed by the child's exit
    return subprocess.Popen([sys.executable, "-m", "artuga", "--quiet", *[str(a) for a in args]], cwd=cwd,
                            env=env, stdout=subprocess.DEVNULL, stderr=err)


def run(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``artuga ARGS`` to the end (not tagged: nothing is killed)."""
    return subprocess.run([sys.executable, "-m", "artuga", "--quiet", *[str(a) for a in args]], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def tagged(tag: str) -> list[int]:
    """Live (not zombie) processes whose environment carries ``tag``."""
    needle = f"{TAG_ENV}={tag}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if needle not in (entry / "environ").read_bytes().split(b"\0"):
                continue
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        if stat[stat.rfind(")") + 2] not in "ZX":
            found.append(int(entry.name))
    return found


def wait_gone(tag: str, timeout: float = 30.0) -> list[int]:
    """Wait until no process carries ``tag``; return those still there after ``timeout`` (then killed)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = tagged(tag)
        if not left:
            return []
        time.sleep(0.1)
    left = tagged(tag)
    for pid in left:  # do not leave them to the rest of the suite
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return left


def wait_for(tag: str, count: int, proc: subprocess.Popen, timeout: float = 60.0) -> bool:
    """Wait until at least ``count`` tagged processes exist (the command and its workers)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if len(tagged(tag)) >= count:
            return True
        time.sleep(0.02)
    return False


def interrupt(args: list[str], cwd: Path, sig: int, ready: Callable[[], bool], workers: int = 0,
              timeout: float = 120.0) -> int:
    """Start ``artuga ARGS``, send ``sig`` once ``ready()`` is true, wait for it to end; return its exit code.

    ``ready`` looks at the command's progress (files written so far), so the signal lands while work
    is left. With ``workers``, it also waits until that many helper processes run. Asserts that every
    process it started is gone afterwards.
    """
    tag = new_tag()
    proc = start(args, cwd, tag)
    try:
        wait_for(tag, 1 + workers, proc)
        deadline = time.monotonic() + timeout
        while proc.poll() is None and not ready() and time.monotonic() < deadline:
            time.sleep(0.01)
        if proc.poll() is None:
            proc.send_signal(sig)
        code = proc.wait(timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    left = wait_gone(tag)
    assert not left, f"processes left after signal {sig}: {left}"
    return code


def count(pattern: str, root: Path) -> Callable[[], int]:
    """How many files match ``root.glob(pattern)`` now (a command's progress)."""
    return lambda: sum(1 for _ in root.glob(pattern))


def partials(root: Path) -> list[Path]:
    """Temporary names (``.NAME.*.partial*``) anywhere under ``root``."""
    return [p for p in root.rglob("*.partial*")]
