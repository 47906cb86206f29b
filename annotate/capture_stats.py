"""The statistics of a raw capture (see artuga.annotate.stats for the dataset's and the key layout)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from artuga.annotate.distributions import box_stats, counts_of, summary
from artuga.core.errors import DataError

SAMPLE_FRAMES = 200


def _sensor_samples(layout, frames: list[str]) -> dict[str, Any]:
    """Per-sensor statistics over up to SAMPLE_FRAMES evenly spaced frames that have the file."""
    import cv2
    from artuga.datasets.clouds import read_cloud

    pick = frames if len(frames) <= SAMPLE_FRAMES else [frames[int(i)] for i in
                                                        np.linspace(0, len(frames) - 1, SAMPLE_FRAMES)]
    grey, temp, points, inten = [], [], [], []
    units = "kelvin"
    for f in pick:
        if layout.visual(f).is_file():
            img = cv2.imread(str(layout.visual(f)), cv2.IMREAD_GRAYSCALE)
            if img is not None:
                grey.append(img[::4, ::4].ravel())
        if layout.thermal(f).is_file():
            t = cv2.imread(str(layout.thermal(f)), cv2.IMREAD_UNCHANGED)
            if t is not None:
                units = "kelvin" if t.dtype == np.uint16 else "8-bit"
                temp.append((t[::4, ::4].astype(float) / (100.0 if t.dtype == np.uint16 else 1.0)).ravel())
        if layout.lidar(f).is_file():
            try:
                c = read_cloud(layout.lidar(f))
            except DataError:
                continue
            points.append(len(c.xyz))
            if c.intensity is not None:
                inten.append(np.asarray(c.intensity, float)[::8])
    cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0)  # noqa: E731
    return {"sampled_frames": len(pick), "visual": {"grey": summary(cat(grey))},
            "thermal": {"units": units, "temperature": summary(cat(temp))},
            "lidar": {"points_per_frame": summary(np.array(points, float)), "intensity": summary(cat(inten))}}


def capture_stats(capture: str | Path) -> dict[str, Any]:
    from artuga.annotate.records import ANNOTATIONS, read_annotations
    from artuga.datasets.capture import CaptureLayout, list_frames, read_ground_truth
    from artuga.geometry.calibration import load_calibration

    root = Path(capture)
    if not root.is_dir():
        raise DataError("capture folder not found", root)
    layout = CaptureLayout(root)
    frames, alt = list_frames(root)
    if not frames:
        raise DataError("no frames in the capture", root)
    truth = read_ground_truth(root) or {}
    obj = np.array([truth[f][1] if f in truth else -1 for f in frames])
    counts: dict[str, Any] = counts_of(obj)
    counts["frames"] = counts.pop("images")
    if (root / ANNOTATIONS).is_file():
        statuses = [r["status"] for r in read_annotations(root / ANNOTATIONS)]
        counts["annotation_status"] = {s: statuses.count(s) for s in sorted(set(statuses))}
    if layout.calibration.is_file():
        cam = load_calibration(layout.calibration).visual
        W, H = cam.width, cam.height
    else:
        W, H = 0, 0
    boxes = np.array([truth[f][0] for f in frames if f in truth and truth[f][1] == 1]).reshape(-1, 4)
    present = {s: np.array([p(f).is_file() and p(f).stat().st_size > 0 for f in frames])
               for s, p in (("visual", layout.visual), ("thermal", layout.thermal), ("lidar", layout.lidar))}
    combos: dict[str, float] = {}
    for i in range(len(frames)):
        key = "+".join(s for s in present if present[s][i]) or "none"
        combos[key] = combos.get(key, 0) + 1
    modalities = {"frames": len(frames), "active": {s: round(float(v.mean()), 4) for s, v in present.items()},
                  "combinations": {c: round(v / len(frames), 4) for c, v in sorted(combos.items(),
                                                                                   key=lambda kv: -kv[1])}}
    alts = np.array([alt.get(f, np.nan) for f in frames], float)
    return {"kind": "capture", "path": str(root), "counts": counts,
            "boxes": box_stats(boxes, W, H) if W else {"count": len(boxes)},
            "altitude_m": summary(alts) if np.isfinite(alts).any() else None,
            "modalities": modalities, "channels": _sensor_samples(layout, frames)}
