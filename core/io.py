"""Atomic file and folder writes.

Every output goes to a temporary name in the same folder and is renamed into
place only when complete, so an interrupted command never leaves a file that a
later command would trust.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from artuga.core.errors import OutputError

PARTIAL_SUFFIX = ".partial"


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
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f"{PARTIAL_SUFFIX}{target.suffix}",
                                        dir=parent)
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


def prepare_output_dir(out: str | Path, overwrite: bool) -> Path:
    """Check that ``out`` may receive a new output folder and return it.

    An existing non-empty folder is refused unless ``overwrite``; a path whose
    parent cannot be written raises :class:`OutputError` naming it.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError("exists and is not a folder", out)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise OutputError("folder is not empty (use --overwrite to replace it)", out)
    parent = out.parent if not out.exists() else out
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError("is not a folder, so the output cannot be created under it", probe)
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError("folder is not writable", probe)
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
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=PARTIAL_SUFFIX, dir=target.parent))
    except OSError as exc:
        raise OutputError(f"cannot write here ({exc.strerror or exc})", target.parent) from exc
    try:
        yield tmp
        with contextlib.suppress(OSError):  # mkdtemp makes 0700 folders
            os.chmod(tmp, 0o777 & ~_umask())
        if target.exists():
            old = target.with_name(f".{target.name}.old{PARTIAL_SUFFIX}")
            if old.exists():
                shutil.rmtree(old)
            os.replace(target, old)
            os.replace(tmp, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
