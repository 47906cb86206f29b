"""artuga: multimodal landing-marker detection and autonomous landing toolkit."""

from __future__ import annotations

__all__ = ["__version__"]


def __getattr__(name: str) -> str:
    """``artuga.__version__``, read from the installed metadata when first asked for (importing
    importlib.metadata costs a tenth of a second, more than `artuga --help` can spare)."""
    if name != "__version__":
        raise AttributeError(f"module 'artuga' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        value = version("artuga")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        value = "0.0.0+source"
    globals()["__version__"] = value
    return value
