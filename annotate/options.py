"""The options of the annotate commands (one declaration each; the CLI's defaults are these).

Imports nothing heavy, so that the command layer can read the defaults while `artuga --help` stays fast.
"""

from __future__ import annotations

from dataclasses import dataclass

from artuga.core.errors import UsageError

EXPORT_FORMATS = ("coco", "yolo", "voc", "labelstudio")
IMPORT_FORMATS = ("coco", "yolo", "voc")


@dataclass(frozen=True)
class AutoOptions:
    """Options of ``annotate auto``: a positive is auto-accepted at ``min_confidence`` or above."""

    min_confidence: float = 0.9
    workers: int = 1
    overwrite: bool = False

    def check(self) -> None:
        if not 0.0 <= self.min_confidence <= 1.0:
            raise UsageError(f"--min-confidence must be within 0..1 (got {self.min_confidence})")
        if self.workers < 1:
            raise UsageError("--workers must be at least 1")


def check_format(fmt: str, allowed: tuple[str, ...]) -> str:
    if fmt not in allowed:
        raise UsageError(f"--format must be one of {', '.join(allowed)} (got {fmt!r})")
    return fmt
