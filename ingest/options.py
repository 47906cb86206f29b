"""The options of one `artuga ingest` run (the command line's defaults come from here).

Imports nothing heavy, so `artuga --help` can read the defaults without loading numpy or rosbags.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from artuga.core.errors import UsageError

THERMAL_UNITS = ("kelvin", "celsius")


@dataclass(frozen=True)
class IngestOptions:
    """Topics to read and how to turn them into frames (docs/ingest.md).

    start / end: seconds after the bags' first message (log time) between which visual messages
    are taken; every: keep every N-th synchronised frame; thermal_units: the unit of float thermal
    images; intensity_field: the PointCloud2 field to store as intensity (None: by name).
    """

    visual_topic: str
    thermal_topic: str
    lidar_topic: str
    calibration: Path | None = None
    max_skew_ms: float = 50.0
    start: float | None = None
    end: float | None = None
    every: int = 1
    thermal_units: str = "kelvin"
    intensity_field: str | None = None

    def check(self) -> None:
        """Raise UsageError (exit 2) for values that make no sense."""
        if not self.max_skew_ms > 0:
            raise UsageError(f"--max-skew-ms must be positive (got {self.max_skew_ms:g})")
        if self.every < 1:
            raise UsageError(f"--every must be at least 1 (got {self.every})")
        if self.start is not None and self.start < 0:
            raise UsageError(f"--start must be >= 0 seconds (got {self.start:g})")
        if self.start is not None and self.end is not None and not self.end > self.start:
            raise UsageError(f"--end ({self.end:g}) must be after --start ({self.start:g})")
        if self.thermal_units not in THERMAL_UNITS:
            raise UsageError(f"--thermal-units must be kelvin or celsius (got {self.thermal_units!r})")
        topics = [self.visual_topic, self.thermal_topic, self.lidar_topic]
        if len(set(topics)) != 3:
            raise UsageError("--visual-topic, --thermal-topic and --lidar-topic must be three different topics")

    @property
    def max_skew_ns(self) -> int:
        return int(round(self.max_skew_ms * 1e6))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["calibration"] = None if self.calibration is None else str(self.calibration)
        return d
