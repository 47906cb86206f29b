"""One pipeline stage in a process of its own, forked from a parent that has the heavy imports done.

A stage is an ordinary artuga command line. Started as ``python -m artuga ...`` each one paid for
its own interpreter and imports (torch alone takes 2-4 s on a small machine; a miniature
pipeline runs ten stages that need it). Instead the pipeline imports :data:`PRELOAD` once, before
its first stage, and each stage runs in a child forked from it (``multiprocessing``'s fork
context: the child's ``SystemExit`` becomes its exit code, and it skips the parent's ``atexit``
handlers). The child is what the fresh interpreter was:

- its stdout and stderr are one pipe that the pipeline relays, line by line, to its own stderr
  (so ``pipeline --json`` keeps stdout clean), and new ``sys.stdout``/``sys.stderr`` objects
  write to it (the parent's may be in-memory ones, under a test runner);
- the rich console is set up again, so colours and progress bars follow the pipe (not a
  terminal), as they did in a subprocess;
- it dies with the pipeline (``ARTUGA_DIE_WITH_PARENT``, kill -9 included), is sent SIGTERM when the
  pipeline is interrupted, and holds the folder's lock with it (the descriptor is inherited);
- only the forking thread exists in it, so worker pools that fork (fuse, augment) never inherit
  another stage's threads.

Forking is safe only where the parent has run no OpenMP work: a child forked after a parallel
region can wait forever in libgomp's barrier. So stages are forked only when the pipeline is the
process's own command line (the ``artuga`` console script or ``python -m artuga``, whose entry
point calls ``artuga.core.processes.mark_command_line_process``); that process runs no torch or
OpenCV work before its stages. A process that runs the pipeline in-process (a test runner, a
program calling ``artuga.app.run``) may have trained a model already: there, and where ``fork``
does not exist, each stage runs as ``python -m artuga ...`` in a fresh interpreter.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import locale
import os
import sys

from artuga.core.processes import PARENT_ENV, is_command_line_process

#: Imported by the pipeline before its first stage, so that no stage imports them again
#: (matplotlib's Figure: the figures of train, eval and the lander, and the pipeline's own report).
PRELOAD = ("numpy", "cv2", "pandas", "matplotlib.figure")
#: Imported before the first stage whose command needs it (3-4 s of CPU on a small machine), so a
#: run whose model stages are all kept (or not selected) never pays for it.
PRELOAD_FOR = {"torch": frozenset({"train", "eval", "export", "predict", "land"})}


def _forks() -> bool:
    return is_command_line_process() and hasattr(os, "fork")


def preload(command: str) -> None:
    """Import :data:`PRELOAD`, and what :data:`PRELOAD_FOR` names for ``command`` (the top-level
    artuga command of the stage about to run), into this process, where stages are forked. Those
    that are installed; a module already imported costs a dictionary lookup."""
    if not _forks():
        return
    for name in (*PRELOAD, *(m for m, commands in PRELOAD_FOR.items() if command in commands)):
        with contextlib.suppress(ImportError):
            importlib.import_module(name)


def run_stage(argv: list[str], lock: int) -> int:
    """Run one artuga command line in a child process and return its exit code (negative: the
    signal that ended it). ``lock`` is a descriptor the child must hold with us."""
    if not _forks():
        return _run_in_interpreter(argv, lock)
    import multiprocessing

    read, write = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    child = multiprocessing.get_context("fork").Process(
        target=_stage_main, args=(argv, write, os.getpid()), name="artuga-stage")
    try:
        child.start()
    finally:
        os.close(write)
    try:
        with open(read, encoding=locale.getpreferredencoding(False), errors="replace", newline=None) as lines:
            for line in lines:
                sys.stderr.write(line)
        child.join()
        return int(child.exitcode if child.exitcode is not None else 1)
    except BaseException:  # SIGTERM (Terminated), Ctrl-C: the stage goes too, cleaning up after itself
        child.terminate()
        child.join(30)
        if child.exitcode is None:
            child.kill()
            child.join()
        raise


def _stage_main(argv: list[str], write: int, parent_pid: int) -> None:
    """The forked child: point stdout and stderr at the pipe, then run the command line."""
    os.dup2(write, 1)
    os.dup2(write, 2)
    os.close(write)
    encoding = locale.getpreferredencoding(False)
    sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False), encoding=encoding)
    sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False), encoding=encoding,
                                  errors="backslashreplace", line_buffering=True)
    os.environ[PARENT_ENV] = str(parent_pid)
    from artuga.app import run
    from artuga.core.console import renew_console

    renew_console()
    code = run(argv)
    sys.stdout.flush()
    sys.stderr.flush()
    sys.exit(code)


def _run_in_interpreter(argv: list[str], lock: int) -> int:
    """The stage as ``python -m artuga ...`` (where it is not forked)."""
    import subprocess

    env = {**os.environ, PARENT_ENV: str(os.getpid())}
    proc = subprocess.Popen([sys.executable, "-m", "artuga", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, bufsize=1, env=env, pass_fds=(lock,))
    assert proc.stdout is not None
    try:
        for line in proc.stdout:
            sys.stderr.write(line)
        return proc.wait()
    except BaseException:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        raise
