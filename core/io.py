"""Atomic file and folder writes.

Every output goes to a temporary name in the same folder and is renamed into
place only when complete, so an interrupted command never leaves a file that a
later command would trust. Temporary names carry the writer's pid
(``.NAME.<pid>-<random>.partial``): one left by a killed run (its pid is gone) is
removed by the next write of the same target.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path

from artuga.core.errors import OutputError

PARTIAL_SUFFIX = ".partial"


def _pid_alive(pid: int) -> bool:
    """True while process ``pid`` runs (a zombie, dead but not yet reaped, counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat[stat.rfind(")") + 2: stat.rfind(")") + 3] not in ("Z", "X")


def remove_stale_partials(folder: Path, name: str, suffix: str = "") -> list[Path]:
    """Remove ``folder/.NAME.*.partialSUFFIX`` left by writers that no longer run; return them.

    A temporary name without a pid (written by an older artuga) counts as stale.
    """
    # tempfile's random part is 8 characters of [a-z0-9_]; "old" is atomic_dir's previous folder
    pattern = re.compile(rf"^\.{re.escape(name)}\.(?:(\d+)-)?(?:[a-z0-9_]{{8}}|old)"
                         rf"{re.escape(PARTIAL_SUFFIX + suffix)}$")
    removed: list[Path] = []
    if not folder.is_dir():
        return removed
    with contextlib.suppress(OSError):
        for entry in folder.iterdir():
            m = pattern.match(entry.name)
            if m is None or (m.group(1) is not None and _pid_alive(int(m.group(1)))):
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    entry.unlink()
            removed.append(entry)
    return removed


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGTERM and SIGINT back while a multi-step rename runs (they are delivered after it)."""
    held = {signal.SIGTERM, signal.SIGINT}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    except (AttributeError, OSError, ValueError):  # pragma: no cover - not POSIX
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` on success.

    The temporary name keeps the target's suffix (so writers that look at the
    extension, like ``cv2.imwrite``, still work). On an exception it is removed.
    """
    target = Path(target)
    parent = target.parent
    if target.is_dir():
        raise OutputError("is a folder; give a file name", target)
    try:
        parent.mkdir(parents=True, exist_ok=True)
        remove_stale_partials(parent, target.stem, target.suffix)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.stem}.{os.getpid()}-",
                                        suffix=f"{PARTIAL_SUFFIX}{target.suffix}", dir=parent)
    except OSError as exc:
        raise OutputError(f"cannot write here ({exc.strerror or exc})", parent) from exc
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with contextlib.suppress(OSError):  # mkstemp makes 0600 files; give outputs the usual mode
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_text_atomic(target: str | Path, text: str) -> None:
    """Write ``text`` to ``target`` atomically (UTF-8)."""
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes_atomic(target: str | Path, data: bytes) -> None:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def _check_can_create_in(folder: Path) -> None:
    """OutputError unless entries can be made in ``folder`` (or in the folders that would be made)."""
    probe = folder
    while not probe.exists() and probe != probe.parent:
        if probe.is_symlink():  # a dangling link
            raise OutputError("is a broken symbolic link", probe)
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError("is not a folder, so the output cannot be created under it", probe)
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError("folder is not writable", probe)


def check_output_dir(out: str | Path, beside: bool = True) -> Path:
    """Check, before any work, that the output folder ``out`` can be written; return it.

    ``beside``: the folder is built under a temporary name next to it (atomic_dir), so its
    parent must be writable too; otherwise only ``out`` itself (written in place).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError("exists and is not a folder", out)
    if out.is_dir():
        _check_can_create_in(out)
    if beside or not out.is_dir():
        _check_can_create_in(out.parent)
    return out


def check_output_file(path: str | Path) -> Path:
    """Check, before any work, that the file ``path`` can be written (atomically); return it."""
    path = Path(path)
    if path.is_dir():
        raise OutputError("is a folder; give a file name", path)
    _check_can_create_in(path.parent)
    return path


def prepare_output_dir(out: str | Path, overwrite: bool) -> Path:
    """Check that ``out`` may receive a new output folder and return it.

    An existing non-empty folder is refused unless ``overwrite``; a path whose
    parent cannot be written raises :class:`OutputError` naming it.
    """
    out = check_output_dir(out)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise OutputError("folder is not empty (use --overwrite to replace it)", out)
    return out


@contextlib.contextmanager
def atomic_dir(target: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """Build a folder under a temporary name beside ``target``, then move it into place.

    On success an existing ``target`` (allowed only with ``overwrite``) is
    replaced; on failure the temporary folder is removed and ``target`` is left
    as it was.
    """
    target = prepare_output_dir(target, overwrite)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_partials(target.parent, target.name)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.{os.getpid()}-", suffix=PARTIAL_SUFFIX,
                                    dir=target.parent))
    except OSError as exc:
        raise OutputError(f"cannot write here ({exc.strerror or exc})", target.parent) from exc
    try:
        yield tmp
        with contextlib.suppress(OSError):  # mkdtemp makes 0700 folders
            os.chmod(tmp, 0o777 & ~_umask())
        with _signals_held():
            if target.exists():
                old = target.with_name(f".{target.name}.{os.getpid()}-old{PARTIAL_SUFFIX}")
                os.replace(target, old)
                os.replace(tmp, target)
            else:
                old = None
                os.replace(tmp, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
