"""The raw capture folder (docs/formats.md#capture): where each modality of each frame lives.

    capture/
      calibration.yaml
      frames.csv            frame,timestamp,altitude_m[,x_m,y_m,yaw_deg]
      visual/<frame>.png    8-bit gray or BGR
      thermal/<frame>.png   16-bit, centi-kelvin
      lidar/<frame>.pcd     x y z intensity (float32), LiDAR frame
      ground_truth.csv      frame,xmin,ymin,xmax,ymax,objectness (synth only)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

CALIBRATION = "calibration.yaml"
FRAMES = "frames.csv"
GROUND_TRUTH = "ground_truth.csv"
FRAMES_COLUMNS = ["frame", "timestamp", "altitude_m", "x_m", "y_m", "yaw_deg"]
GT_COLUMNS = ["frame", "xmin", "ymin", "xmax", "ymax", "objectness"]
LIDAR_SUFFIXES = (".pcd", ".ply", ".bin")


@dataclass(frozen=True)
class CaptureLayout:
    """Paths inside a capture folder."""

    root: Path

    @property
    def calibration(self) -> Path:
        return self.root / CALIBRATION

    @property
    def frames(self) -> Path:
        return self.root / FRAMES

    @property
    def ground_truth(self) -> Path:
        return self.root / GROUND_TRUTH

    def visual(self, frame: str) -> Path:
        return self.root / "visual" / f"{frame}.png"

    def thermal(self, frame: str) -> Path:
        return self.root / "thermal" / f"{frame}.png"

    def lidar(self, frame: str) -> Path:
        """The frame's cloud: the first of .pcd, .ply, .bin that exists (else the .pcd path)."""
        for suffix in LIDAR_SUFFIXES:
            candidate = self.root / "lidar" / f"{frame}{suffix}"
            if candidate.exists():
                return candidate
        return self.root / "lidar" / f"{frame}.pcd"


def frame_name(index: int) -> str:
    """Zero-padded frame stem shared by the three modalities, e.g. ``000123``."""
    return f"{index:06d}"
