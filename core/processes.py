"""Process-level rules every worker backend shares: how many cores, the thread variables a worker
sets, SIGTERM as :class:`Terminated`, and a child that dies with its parent (artuga.core.workers'
local pool and artuga.core.ray_pool's Ray workers both use them)."""

from __future__ import annotations

import contextlib
import os
import signal
import sys

PR_SET_PDEATHSIG = 1  # linux/prctl.h
PARENT_ENV = "ARTUGA_DIE_WITH_PARENT"  # set to a pid: the artuga process started there dies with it
#: BLAS/OpenMP thread counts that numpy/OpenCV read when a (spawned) worker imports them.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class Terminated(BaseException):
    """SIGTERM arrived (a BaseException, like KeyboardInterrupt, so ordinary handlers let it pass)."""


_OWN_PROCESS = {"command_line": False}


def mark_command_line_process() -> None:
    """This process is an artuga command line of its own (the console entry point, which calls this),
    not a caller of ``artuga.app.run`` inside another program: it runs no OpenMP work before a
    pipeline forks its stages (artuga.stage_process)."""
    _OWN_PROCESS["command_line"] = True


def is_command_line_process() -> bool:
    return _OWN_PROCESS["command_line"]


def available_cores() -> int:
    """CPUs this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def resolve_workers(workers: int | None) -> int:
    """``--workers`` as given, or :func:`available_cores` when it was not."""
    return available_cores() if workers is None else int(workers)


def die_with_parent(parent_pid: int, sig: int = signal.SIGKILL) -> None:
    """Have the kernel send ``sig`` to this process when its parent exits (Linux only).

    ``parent_pid`` is the pid the parent had when it started us: if the parent already died
    before the request was made, we have been re-parented and exit at once.
    """
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)


def die_with_parent_from_env() -> None:
    """Called at start-up of the command line: honour ARTUGA_DIE_WITH_PARENT=<pid> (set by a parent
    artuga process for its child, e.g. the pipeline's stage), then forget it (our own children
    get their own)."""
    pid = os.environ.pop(PARENT_ENV, "")
    if pid.isdigit():
        die_with_parent(int(pid), signal.SIGTERM)
