"""The raw capture folder (docs/formats.md#capture): where each modality of each frame lives.

    capture/
      calibration.yaml      the rig (artuga.geometry.calibration reads and writes it)
      frames.csv            frame,timestamp,altitude_m[,x_m,y_m,yaw_deg]
      visual/<frame>.png    8-bit gray or BGR
      thermal/<frame>.png   16-bit, centi-kelvin
      lidar/<frame>.pcd     x y z intensity (float32), LiDAR frame (.ply, KITTI .bin too)
      ground_truth.csv      frame,xmin,ymin,xmax,ymax,objectness (optional: without it the
                            capture is unlabelled; so is a frame it has no row for, or a row
                            with empty objectness)

The one owner of this layout: :class:`CaptureLayout` (paths), :func:`list_frames` (the
frame listing every reader uses: frames.csv in order, else visual/*.png sorted),
:func:`read_ground_truth` and :func:`write_table` (the CSV tables, as ``artuga synth``
and ``artuga ingest`` write them).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError
from artuga.core.io import write_text_atomic
from artuga.datasets.clouds import CLOUD_SUFFIXES
from artuga.datasets.labels import BOX_COLUMNS

CALIBRATION = "calibration.yaml"
FRAMES = "frames.csv"
GROUND_TRUTH = "ground_truth.csv"
CAPTURE_INFO = "capture.yaml"
FRAMES_COLUMNS = ["frame", "timestamp", "altitude_m", "x_m", "y_m", "yaw_deg"]
GT_COLUMNS = ["frame", *BOX_COLUMNS, "objectness"]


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

    @property
    def info(self) -> Path:
        """capture.yaml: who wrote the capture (generator and seed, or bags and topics)."""
        return self.root / CAPTURE_INFO

    def visual(self, frame: str) -> Path:
        return self.root / "visual" / f"{frame}.png"

    def thermal(self, frame: str) -> Path:
        return self.root / "thermal" / f"{frame}.png"

    def make_folders(self) -> None:
        """Create the per-modality folders (visual/, thermal/, lidar/) of a new capture."""
        for folder in (self.visual("x").parent, self.thermal("x").parent, self.lidar_path("x").parent):
            folder.mkdir(parents=True, exist_ok=True)

    def lidar_path(self, frame: str, suffix: str = ".pcd") -> Path:
        """Where the frame's cloud in this format lives (a writer's target)."""
        return self.root / "lidar" / f"{frame}{suffix}"

    def lidar(self, frame: str) -> Path:
        """The frame's cloud: the first of .pcd, .ply, .bin that exists (else the .pcd path)."""
        for suffix in CLOUD_SUFFIXES:
            candidate = self.lidar_path(frame, suffix)
            if candidate.exists():
                return candidate
        return self.lidar_path(frame)


def frame_name(index: int) -> str:
    """Zero-padded frame stem shared by the three modalities, e.g. ``000123``."""
    return f"{index:06d}"


def _read_csv(path: Path):
    import pandas as pd

    try:
        return pd.read_csv(path, dtype={"frame": str})
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot parse CSV ({str(exc).splitlines()[0]})", path) from exc


@dataclass(frozen=True)
class FramesTable:
    """A capture's frames.csv, checked: ``frame`` (n,) stems in file order, ``timestamp`` and
    ``altitude_m`` (n,) float64 (NaN where a cell is empty or the column absent)."""

    frame: list[str]
    timestamp: np.ndarray
    altitude_m: np.ndarray

    def altitudes(self) -> dict[str, float]:
        """frame -> altitude_m, for the frames whose altitude is known."""
        return {f: float(a) for f, a in zip(self.frame, self.altitude_m, strict=True) if np.isfinite(a)}


def read_frames(path: str | Path) -> FramesTable:
    """Read and check frames.csv (the one reader; numpy only).

    Raises DataError naming the file (and the CSV line) for a missing ``frame`` column, an
    empty, repeated or path-like frame, or a timestamp/altitude_m cell that is not a number.
    """
    from artuga.datasets.csvfast import read_table, to_float

    path = Path(path)
    header, t = read_table(path)
    if "frame" not in header:
        raise DataError("missing column frame", path)
    frames = t["frame"]
    seen: set[str] = set()
    for i, name in enumerate(frames):
        if name.strip() == "":
            raise DataError(f"row {i + 2}: frame is empty", path)
        if name in seen:
            raise DataError(f"row {i + 2}: frame {name!r} is listed twice", path)
        if "/" in name or "\\" in name or name in (".", ".."):
            raise DataError(f"row {i + 2}: frame {name!r} is not a file stem", path)
        seen.add(name)
    cols = {}
    for col in ("timestamp", "altitude_m"):
        if col not in header:
            cols[col] = np.full(len(frames), np.nan)
            continue
        values, bad = to_float(t[col])
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DataError(f"row {i + 2}: {col} is not a number ({t[col][i]!r})", path)
        cols[col] = values
    return FramesTable(list(frames), cols["timestamp"], cols["altitude_m"])


def list_frames(root: str | Path) -> tuple[list[str], dict[str, float]]:
    """Frame stems (frames.csv order, else visual/*.png sorted) and their altitude_m where known.

    Raises DataError naming frames.csv (and the CSV line) on a bad table (:func:`read_frames`),
    or naming the folder when it is not a capture.
    """
    root = Path(root)
    layout = CaptureLayout(root)
    if layout.frames.is_file():
        table = read_frames(layout.frames)
        return table.frame, table.altitudes()
    visual = root / "visual"
    if not visual.is_dir():
        raise DataError("neither frames.csv nor visual/ found (not a capture folder, docs/formats.md#capture)", root)
    return sorted(p.stem for p in visual.glob("*.png")), {}


def read_ground_truth(root: str | Path) -> dict[str, tuple[np.ndarray, int]] | None:
    """frame -> (box (4,) float64 xyxy visual pixels, objectness) of the frames ground_truth.csv labels;
    None without the file (an unlabelled capture).

    A row with empty objectness (and empty box cells) is an *unlabelled* frame (``annotate auto``
    writes one for a frame left for review) and is not in the dict, like a frame without a row.
    Raises DataError naming the file and row on a bad row (a frame twice, objectness other than
    0/1, a positive without a valid box, an unlabelled row with a box).
    """
    path = CaptureLayout(Path(root)).ground_truth
    if not path.is_file():
        return None
    df = _read_csv(path)
    missing = [c for c in GT_COLUMNS if c not in df.columns]
    if missing:
        raise DataError(f"missing columns {missing}", path)
    out: dict[str, tuple[np.ndarray, int]] = {}
    seen: set[str] = set()
    for i, row in enumerate(df.itertuples(index=False)):
        frame = str(row.frame)
        if frame in seen:
            raise DataError(f"row {i + 2}: frame {frame!r} is listed twice", path)
        seen.add(frame)
        try:
            value = float(row.objectness)
            box = np.array([getattr(row, c) for c in BOX_COLUMNS], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DataError(f"row {i + 2}: objectness/box is not a number", path) from exc
        if np.isnan(value):
            if not np.isnan(box).all():
                raise DataError(f"row {i + 2}: objectness is empty (an unlabelled frame) but the box is not; "
                                "give objectness 1 for a positive", path)
            continue
        if value not in (0.0, 1.0):
            raise DataError(f"row {i + 2}: objectness must be 0 or 1 (or empty: unlabelled)", path)
        obj = int(value)
        if obj == 1 and (not np.all(np.isfinite(box)) or box[2] < box[0] or box[3] < box[1]):
            raise DataError(f"row {i + 2}: a positive needs a finite box with xmin <= xmax, ymin <= ymax", path)
        out[frame] = (box, obj)
    return out


def table_text(columns: list[str], rows: Iterable[list[Any]]) -> str:
    """CSV text of a capture table (frames.csv, ground_truth.csv, ...): a header, then one line per row.

    Values are written as ``str`` gives them (round them first); "" is an empty cell.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows(rows)
    return buf.getvalue()


def write_table(path: str | Path, columns: list[str], rows: Iterable[list[Any]]) -> None:
    """Write a capture table atomically (see :func:`table_text`)."""
    write_text_atomic(path, table_text(columns, rows))
