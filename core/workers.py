"""Worker processes that never outlive the process that started them.

- :func:`available_cores`: how many CPUs this process may run on (``os.sched_getaffinity``, so
  ``taskset``, cgroups' cpusets and containers are respected), the default of every
  ``--workers``.
- :func:`die_with_parent`: ask the kernel to kill the calling process when its parent dies
  (Linux ``prctl(PR_SET_PDEATHSIG)``; a no-op elsewhere), then check the parent did not
  already die while we were starting.
- :func:`worker_pool`: a ``ProcessPoolExecutor`` whose workers call :func:`die_with_parent`
  before anything else (kill -9 of the parent takes them down too), ignore Ctrl-C (the parent
  handles it) and are terminated, not waited for, when the ``with`` block is left by an
  exception (SIGTERM, Ctrl-C, a failed frame).
- :func:`raise_on_sigterm`: turn SIGTERM into :class:`Terminated` in the main thread, so
  ``finally`` blocks (temporary folders, pools) run before the process exits with 143.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the pool machinery loads only when a pool is made (`artuga --help` stays fast)
    from concurrent.futures import ProcessPoolExecutor

PR_SET_PDEATHSIG = 1  # linux/prctl.h
PARENT_ENV = "ARTUGA_DIE_WITH_PARENT"  # set to a pid: the artuga process started there dies with it
#: BLAS/OpenMP thread counts that numpy/OpenCV read when a (spawned) worker imports them.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class Terminated(BaseException):
    """SIGTERM arrived (a BaseException, like KeyboardInterrupt, so ordinary handlers let it pass)."""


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


def _worker_start(parent_pid: int, initializer: Callable[..., Any] | None, initargs: tuple[Any, ...]) -> None:
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the whole group: the parent handles it
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked worker would inherit raise_on_sigterm's handler
    if initializer is not None:
        initializer(*initargs)


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and kill the workers (no waiting for running tasks)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())  # pid -> Process; no public kill in 3.11
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.kill()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(5)


@contextlib.contextmanager
def worker_pool(workers: int, initializer: Callable[..., Any] | None = None, initargs: tuple[Any, ...] = (),
                start_method: str | None = None, single_threaded: bool = False) -> Iterator[ProcessPoolExecutor]:
    """A process pool whose workers die with this process; killed (not drained) on an exception.

    ``start_method``: 'spawn', 'fork' or None (the platform default). Submit work from the
    thread that entered the ``with`` (the death signal follows the thread that started a worker).
    ``single_threaded``: workers run one BLAS/OpenMP thread each (:data:`THREAD_VARS` are set to
    1 while the pool lives, since workers start on demand): the workers already use every core,
    and nested thread pools would oversubscribe them.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    saved = {k: os.environ.get(k) for k in THREAD_VARS}
    if single_threaded:
        os.environ.update({k: "1" for k in THREAD_VARS})
    try:
        ctx = multiprocessing.get_context(start_method)
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_start,
                                   initargs=(os.getpid(), initializer, initargs))
        try:
            yield pool
        except BaseException:
            stop_pool(pool)
            raise
        pool.shutdown(wait=True)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def raise_on_sigterm() -> None:
    """Make SIGTERM raise :class:`Terminated` in the main thread (call from the main thread)."""
    with contextlib.suppress(ValueError):  # not the main thread: leave the default
        signal.signal(signal.SIGTERM, _on_sigterm)
