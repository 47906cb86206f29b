"""Channel names and lookup shared by the transforms."""

from __future__ import annotations

from collections.abc import Sequence

CHANNELS: tuple[str, ...] = ("visual", "thermal", "lidar")


def channel_index(channels: Sequence[str], name: str) -> int:
    """Index of modality ``name`` in ``channels`` (dataset.yaml order); ValueError if absent."""
    try:
        return list(channels).index(name)
    except ValueError as exc:
        raise ValueError(f"modality {name!r} is not one of the channels {list(channels)}") from exc
