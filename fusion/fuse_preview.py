"""`artuga fuse --preview`: a grid like the paper's figures, one row per frame.

Columns: visual, thermal, LiDAR (each channel as grey) and the stack shown as
the paper does (visual in red, thermal in green, LiDAR in blue), each with the
labelled box (green) when the frame is a positive. Up to ``rows`` frames:
positives first, then one negative (or unlabelled image) when there is one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from artuga.core.errors import DataError


def write_preview(dataset: str | Path, out: str | Path, rows: int = 4, scale: int = 2) -> None:
    import cv2
    from artuga.core.io import atomic_path
    from artuga.datasets.fused import CHANNELS
    from artuga.datasets.labels import read_labels

    root = Path(dataset)
    labels = read_labels(root / "labels.csv", root)
    if labels.empty:
        raise DataError("no fused images to preview", root / "labels.csv")
    pos = labels[labels["objectness"] == 1].head(max(1, rows - 1))
    neg = labels[labels["objectness"] != 1].head(rows - len(pos))  # negatives and unlabelled images
    pick = list(pos.itertuples(index=False)) + list(neg.itertuples(index=False))
    tiles_rows = []
    header = None
    for r in pick[:rows]:
        img = cv2.imread(str(root / r.image), cv2.IMREAD_UNCHANGED)
        if img is None:
            continue
        big = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        tiles = [cv2.cvtColor(big[..., c], cv2.COLOR_GRAY2BGR) for c in range(3)]
        tiles.append(np.ascontiguousarray(big[..., ::-1]))  # BGR display of (visual, thermal, lidar) -> R, G, B
        if r.objectness == 1:
            p1 = (int(round(r.xmin * scale)), int(round(r.ymin * scale)))
            p2 = (int(round(r.xmax * scale)) - 1, int(round(r.ymax * scale)) - 1)
            for t in tiles:
                cv2.rectangle(t, p1, p2, (0, 255, 0), 1)
        for t, name in zip(tiles, (*CHANNELS, "stack"), strict=True):
            cv2.putText(t, name, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 255, 255), 1, cv2.LINE_AA)
        cv2.putText(tiles[0], Path(r.image).stem, (4, t.shape[0] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (255, 255, 0), 1, cv2.LINE_AA)
        gap = np.full((tiles[0].shape[0], 4, 3), 255, np.uint8)
        row = np.hstack([x for t in tiles for x in (t, gap)][:-1])
        tiles_rows.append(row)
        header = row.shape[1]
    if not tiles_rows:
        raise DataError("no readable fused image to preview", root)
    sep = np.full((4, header or 1, 3), 255, np.uint8)
    grid = np.vstack([x for row in tiles_rows for x in (row, sep)][:-1])
    with atomic_path(out) as tmp:
        if not cv2.imwrite(str(tmp), grid):
            raise DataError("cannot write the preview", out)
