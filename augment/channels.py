"""Channel names and lookup shared by the transforms (their home is artuga.datasets.fused)."""

from __future__ import annotations

from artuga.datasets.fused import CHANNELS, channel_index

__all__ = ["CHANNELS", "channel_index"]
