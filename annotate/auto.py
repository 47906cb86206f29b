"""`artuga annotate auto`: label every frame of a capture from the marker's three signatures.

Per frame: find the marker in each sensor and carry the findings into the visual camera
(``frame``), decide box, confidence and status (``evidence``); then write the capture's
ground_truth.csv (the decided frames) and annotations.csv (every frame, with its evidence)
(``records``). Frames are independent, so ``workers`` processes give the same files.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from artuga.annotate.evidence import decide
from artuga.annotate.frame import FrameData, find_marker, missing_error, read_frame
from artuga.annotate.options import AutoOptions
from artuga.annotate.records import ANNOTATIONS, VIEWS, write_outputs
from artuga.annotate.views import render_strip
from artuga.core.errors import DataError, OutputError
from artuga.core.io import atomic_dir
from artuga.datasets.capture import CaptureLayout
from artuga.geometry.calibration import Calibration, load_calibration

AUTO_JSON_KEYS = ("capture", "frames", "positives", "negatives", "auto_accepted", "needs_review", "empty",
                  "found_by", "seconds", "seconds_per_frame", "workers")


def capture_frames(root: Path) -> list[str]:
    """The capture's frames in order (frames.csv, else visual/*.png), through the capture reader."""
    from artuga.datasets.capture import list_frames

    frames, _ = list_frames(root)
    return frames


def check_capture(root: Path) -> tuple[CaptureLayout, Calibration, list[str]]:
    """The capture's layout, calibration and frames; DataError naming what is missing."""
    if not root.is_dir():
        raise DataError("capture folder not found", root)
    layout = CaptureLayout(root)
    if not layout.calibration.is_file():
        raise DataError("calibration.yaml not found (annotation maps every sensor into the visual camera through "
                        "it; see `artuga calibrate`)", root)
    calib = load_calibration(layout.calibration)
    frames = capture_frames(root)
    if not frames:
        raise DataError("no frames in the capture", root)
    listed = layout.frames.is_file()
    for i, frame in enumerate(frames):
        where = f"{layout.frames.name} row {i + 2}: " if listed else ""
        paths = [("visual image", layout.visual(frame)), ("LiDAR cloud", layout.lidar(frame))]
        if calib.thermal is not None:
            paths.insert(1, ("thermal image", layout.thermal(frame)))
        for what, path in paths:
            if not path.is_file():
                raise missing_error(path, what, f"{where}frame {frame}: ")
    return layout, calib, frames


def frame_row(data: FrameData, calib: Calibration, min_confidence: float,
              views: Path | None = None) -> dict[str, Any]:
    """One annotations.csv row for a frame's data (and its review strip written into ``views``)."""
    search = find_marker(data, calib)
    d = decide(search.findings, calib.visual, min_confidence)
    if views is not None:
        strip = render_strip(data.visual, data.thermal, data.xyz, data.intensity, calib, d.pose, data.frame)
        (views / f"{data.frame}.jpg").write_bytes(strip)
    box = d.box if d.box is not None else np.full(4, np.nan)
    return {"frame": data.frame, "status": d.status, "objectness": d.objectness,
            **dict(zip(("xmin", "ymin", "xmax", "ymax"), (float(v) for v in box), strict=True)),
            "confidence": round(d.confidence, 4), "sensors": "|".join(d.sensors), "spread_px": d.spread_px,
            "visible": round(d.visible, 4), "visual": search.notes.get("visual", ""),
            "thermal": search.notes.get("thermal", ""), "lidar": search.notes.get("lidar", ""),
            "reason": "; ".join(d.reasons), "decision": ""}


_WORKER: dict[str, Any] = {}


def _init_worker(root: str, calib: Calibration, min_confidence: float, listed: bool, views: str) -> None:
    import cv2

    cv2.setNumThreads(1)
    _WORKER.update(layout=CaptureLayout(Path(root)), calib=calib, min_confidence=min_confidence, listed=listed,
                   views=Path(views))


def _work(job: tuple[int, str]) -> dict[str, Any]:
    i, frame = job
    layout: CaptureLayout = _WORKER["layout"]
    where = f"{layout.frames.name} row {i + 2}: frame {frame}: " if _WORKER["listed"] else f"frame {frame}: "
    data = read_frame(layout, frame, _WORKER["calib"], where)
    return frame_row(data, _WORKER["calib"], _WORKER["min_confidence"], _WORKER["views"])


def _rows(jobs: list[tuple[int, str]], root: Path, calib: Calibration, options: AutoOptions,
          listed: bool, views: Path) -> Iterator[dict[str, Any]]:
    """Annotate the frames in ``options.workers`` fresh processes with one BLAS/OpenMP thread each (no
    oversubscription, and a multi-threaded BLAS would sum in another order: a LiDAR return on a threshold
    could fall either side). The LiDAR detector's plane RANSAC is seeded with the frame's key, so the
    files are the same bytes with any number of workers and in every run."""
    from artuga.core.workers import FRESH, worker_pool

    init = (str(root), calib, options.min_confidence, listed, str(views))
    # the workers die with this process (kill -9 included) and are killed when this fails
    with worker_pool(options.workers, _init_worker, init, FRESH, single_threaded=True) as pool:
        yield from pool.map(_work, jobs, chunksize=2)


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts of an annotation run (the --json keys besides timing)."""
    count = {s: sum(r["status"] == s for r in rows) for s in ("auto-accepted", "needs-review", "empty")}
    decided_pos = sum(r["status"] == "auto-accepted" for r in rows)
    found = {s: sum(s in r["sensors"].split("|") for r in rows) for s in ("visual", "thermal", "lidar")}
    return {"frames": len(rows), "positives": decided_pos, "negatives": count["empty"],
            "auto_accepted": count["auto-accepted"], "needs_review": count["needs-review"], "empty": count["empty"],
            "found_by": found}


def annotate_capture(capture: str | Path, options: AutoOptions = AutoOptions(),
                     progress: Callable[[Iterable[Any], int], Iterable[Any]] | None = None) -> dict[str, Any]:
    """Auto-annotate ``capture``: write its ground_truth.csv and annotations.csv; return the summary."""
    options.check()
    t0 = time.perf_counter()
    root = Path(capture)
    layout, calib, frames = check_capture(root)
    for path in (layout.ground_truth, root / ANNOTATIONS, root / VIEWS):
        if path.exists() and not options.overwrite:
            raise OutputError("exists (use --overwrite to replace it)", path)
    jobs = list(enumerate(frames))
    with atomic_dir(root / VIEWS, overwrite=True) as views:
        stream: Iterable[dict[str, Any]] = _rows(jobs, root, calib, options, layout.frames.is_file(), views)
        if progress is not None:
            stream = progress(stream, len(jobs))
        rows = list(stream)
        write_outputs(root, rows)
    seconds = time.perf_counter() - t0
    return {"capture": str(root), **summarize(rows), "seconds": round(seconds, 3),
            "seconds_per_frame": round(seconds / len(rows), 4), "workers": options.workers,
            "ground_truth": str(layout.ground_truth), "annotations": str(root / ANNOTATIONS),
            "views": str(root / VIEWS)}
