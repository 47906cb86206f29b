"""artuga: multimodal landing-marker detection and autonomous landing toolkit."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("artuga")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+source"

__all__ = ["__version__"]
