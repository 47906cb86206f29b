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
- :func:`use_executor`: which backend runs the pools opened inside a block: ``local`` (the process
  pool above) or ``ray`` (artuga.core.ray_pool: Ray tasks, on a cluster or a local one this process
  starts). The per-frame code does not know which: it opens :func:`worker_pool` and calls ``map``,
  unless :func:`runs_in_process` says one local worker does the work in this process (under Ray
  the work always goes through the pool, one worker included).
- :func:`raise_on_sigterm`: turn SIGTERM into :class:`Terminated` in the main thread, so
  ``finally`` blocks (temporary folders, pools) run before the process exits with 143.
- :func:`interruptible`: a block (a forward or backward pass) that SIGTERM ends at once, with
  143, also in the middle of a long C call, where the Python handler would only run after it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from artuga.core.processes import (  # noqa: F401  (their home; imported from here by many modules)
    PARENT_ENV,
    THREAD_VARS,
    Terminated,
    available_cores,
    die_with_parent,
    die_with_parent_from_env,
    resolve_workers,
)

if TYPE_CHECKING:  # the pool machinery loads only when a pool is made (`artuga --help` stays fast)
    from concurrent.futures import ProcessPoolExecutor

EXECUTORS = ("local", "ray")  # --executor

#: ``worker_pool(start_method=FRESH)``: workers that inherit nothing of this process (its threads, the
#: locks they hold, its BLAS state): forked from a fresh server process (multiprocessing's
#: forkserver) where the platform has one, else spawned. See :func:`worker_pool`.
FRESH = "fresh"


def _fresh_method() -> str:
    import multiprocessing

    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


def _let_the_server_exit_with_its_owner() -> None:
    """Close this worker's copy of the pipe end that keeps the forkserver running. The server hands
    each child a copy (for grandchildren of its own, which our workers never start); held by the
    workers, it would keep the server, and so the workers (whose death signal follows the server),
    alive after the owner died."""
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    fd = getattr(server, "_forkserver_alive_fd", None)
    if fd is not None:
        with contextlib.suppress(OSError):
            os.close(fd)
        server._forkserver_alive_fd = None  # type: ignore[union-attr]


def _worker_start(owner_pid: int, initializer: Callable[..., Any] | None, initargs: tuple[Any, ...]) -> None:
    if os.getppid() == owner_pid:
        die_with_parent(owner_pid)
    else:  # forked by the forkserver, which exits when the owner does (its end of a pipe closes)
        _let_the_server_exit_with_its_owner()
        die_with_parent(os.getppid())
        try:
            os.kill(owner_pid, 0)
        except ProcessLookupError:  # the owner died before this worker started
            os._exit(1)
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

    ``start_method``: :data:`FRESH`, 'spawn', 'fork' or None (the platform default). Submit work
    from the thread that entered the ``with`` (the death signal follows the thread that started a
    worker). ``single_threaded``: workers run one BLAS/OpenMP thread each (:data:`THREAD_VARS` are
    set to 1 while the pool lives, since workers start on demand): the workers already use every
    core, and nested thread pools would oversubscribe them.

    :data:`FRESH` pools must be single-threaded. Their workers are forked from one server process
    per process (started by the first such pool, with :data:`THREAD_VARS` at 1, importing numpy,
    OpenCV and the initializer's module once): a spawned worker imported them itself, about a
    second of CPU each on a small machine, and a process that opens many pools (a test session, a
    program that calls ``artuga.app.run`` again and again) paid it for every worker of every
    pool. Like a spawned worker, a forked one shares no thread or lock with this process. It dies
    with the server, which exits when this process does. Inside a :func:`use_executor` block for
    Ray it is an ``artuga.core.ray_pool.RayPool`` instead (the same ``map``, ordered, over Ray tasks).
    """
    if _EXECUTOR["session"] is not None:
        yield from _ray_pool(workers, initializer, initargs)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    saved = {k: os.environ.get(k) for k in THREAD_VARS}
    if single_threaded:
        os.environ.update({k: "1" for k in THREAD_VARS})
    try:
        if start_method == FRESH:
            if not single_threaded:
                raise ValueError("worker_pool: FRESH workers are single-threaded (the server's settings are shared)")
            start_method = _fresh_method()
        ctx = multiprocessing.get_context(start_method)
        if start_method == "forkserver":  # read when the server starts (the first FRESH pool's first worker)
            ctx.set_forkserver_preload(["numpy", "cv2", *([initializer.__module__] if initializer else [])])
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


_EXECUTOR: dict[str, Any] = {"session": None}  # the RaySession of the use_executor block in effect


def runs_in_process(workers: int) -> bool:
    """Whether work for ``workers`` workers runs in this process, with no :func:`worker_pool`: one
    local worker or none. Never inside a :func:`use_executor` block for Ray: there the work always
    goes through a Ray pool, one worker's too (so a one-worker Ray run measures Ray)."""
    return workers <= 1 and _EXECUTOR["session"] is None


def _ray_pool(workers: int, initializer: Callable[..., Any] | None, initargs: tuple[Any, ...]) -> Iterator[Any]:
    from artuga.core.ray_pool import RayPool

    pool = RayPool(_EXECUTOR["session"], workers, initializer, initargs)
    try:
        yield pool
    finally:  # left early (an exception, or a consumer that stopped): nothing keeps running
        pool.stop()


@contextlib.contextmanager
def use_executor(executor: str = "local", address: str | None = None, workers: int | None = None) -> Iterator[None]:
    """Run the :func:`worker_pool` pools opened inside the block on ``executor`` ('local' or 'ray').

    Ray: on the cluster at ``address`` (else the ``RAY_ADDRESS`` environment variable), else on a
    local cluster of ``workers`` CPUs (default :func:`available_cores`) started when the first pool
    opens and stopped when the block ends. Without Ray installed, 'ray' is an ExecutorError (exit 1)
    naming the extra, raised on entry.
    """
    if executor not in EXECUTORS:
        from artuga.core.errors import UsageError

        raise UsageError(f"--executor must be one of {', '.join(EXECUTORS)} (got {executor!r})")
    if executor == "local" or _EXECUTOR["session"] is not None:  # a nested block keeps the outer session
        yield
        return
    from artuga.core.ray_pool import RaySession

    session = RaySession(address or os.environ.get("RAY_ADDRESS") or None, resolve_workers(workers))
    _EXECUTOR["session"] = session
    try:
        yield
    finally:
        _EXECUTOR["session"] = None
        session.close()


def _on_sigterm(signum: int, frame: Any) -> None:
    if _watch["depth"]:  # inside an interruptible block: nothing to clean up, and finishing is slow
        _exit_terminated()
    raise Terminated()


def raise_on_sigterm() -> None:
    """Make SIGTERM raise :class:`Terminated` in the main thread (call from the main thread)."""
    with contextlib.suppress(ValueError):  # not the main thread: leave the default
        signal.signal(signal.SIGTERM, _on_sigterm)


_watch: dict[str, Any] = {"fd": None, "depth": 0}  # the wakeup pipe's read end, interruptible blocks open
_watch_lock = threading.Lock()
_exit_lock = threading.Lock()  # the watcher thread and the handler may both get there: one message


def _exit_terminated() -> None:
    """End the process now, as the command line ends on SIGTERM (exit 143), without unwinding.
    A second caller (the other thread, same signal) waits for the first one's exit."""
    if not _exit_lock.acquire(blocking=False):
        while True:
            time.sleep(1.0)
    with contextlib.suppress(OSError):
        os.write(2, b"artuga: terminated\n")
    os._exit(143)


def _watch_signals(fd: int) -> None:
    """The watcher thread: exit at once when SIGTERM arrives inside an interruptible block."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})  # delivered to other threads
    while True:
        try:
            data = os.read(fd, 64)
        except OSError:
            return
        if not data:
            return
        if signal.SIGTERM in data and signal.getsignal(signal.SIGTERM) is _on_sigterm:
            with _watch_lock:  # held: the main thread cannot leave the block meanwhile
                if _watch["depth"]:
                    _exit_terminated()


def _forget_watch_in_child() -> None:
    """A forked child has no watcher thread; its signals must not reach its parent's pipe."""
    global _watch_lock, _exit_lock
    _watch_lock = threading.Lock()  # the parent's may have been held at the fork
    _exit_lock = threading.Lock()
    if _watch["fd"] is not None:
        with contextlib.suppress(ValueError, OSError):
            os.close(signal.set_wakeup_fd(-1))
        with contextlib.suppress(OSError):
            os.close(_watch["fd"])
        _watch["fd"], _watch["depth"] = None, 0


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_watch_in_child)


def _start_watch() -> None:
    """Have signals written to a pipe (``signal.set_wakeup_fd``) that a daemon thread reads, where
    that can be done (the main thread, the wakeup descriptor not in use by an event loop)."""
    if _watch["fd"] is not None or threading.current_thread() is not threading.main_thread():
        return
    r, w = os.pipe()
    os.set_blocking(w, False)
    try:
        previous = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    except (ValueError, OSError):
        previous = None
    if previous != -1:  # refused, or someone else's (an event loop): leave it to them
        if previous is not None:
            signal.set_wakeup_fd(previous)
        os.close(r)
        os.close(w)
        return
    _watch["fd"] = r
    threading.Thread(target=_watch_signals, args=(r,), name="artuga-sigterm", daemon=True).start()


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Inside the block, SIGTERM ends the process at once with exit code 143 (where
    :func:`raise_on_sigterm` is in effect), even during a long C call (a backward pass), which
    the Python-level handler would wait for. ``finally`` blocks do not run: use it only around
    work that writes nothing (outputs are written atomically outside it). Elsewhere SIGTERM
    raises :class:`Terminated` as before.
    """
    _start_watch()  # where it cannot, the Python-level handler still exits at once between two C calls
    with _watch_lock:
        _watch["depth"] += 1
    try:
        yield
    finally:
        with _watch_lock:
            _watch["depth"] -= 1
