"""A small synthetic fused dataset (docs/formats.md#dataset) for tests, benchmarks and the docs figure.

Not a simulator (that is `artuga synth`): just enough structure to see what
each transform does. Visual: textured ground and a black-and-white square
marker; thermal: cool ground and the marker's warm elements; LiDAR: sparse
scan lines (zero = no return) rendering intensity, bright on the
retro-reflective marker.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from artuga.augment.fog import smooth_noise
from artuga.core.io import atomic_dir
from artuga.datasets.fused import CHANNELS, DatasetInfo, write_dataset_info
from artuga.datasets.labels import write_labels


def demo_image(rng: np.random.Generator, size: int = 160, positive: bool = True
               ) -> tuple[np.ndarray, tuple[float, float, float, float] | None]:
    """One ``(size, size, 3)`` uint8 image (visual, thermal, lidar) and its marker box (or None)."""
    s = size
    ground = smooth_noise(s, s, rng)
    visual = (60 + 110 * ground + rng.normal(0, 2, (s, s))).clip(0, 255).astype(np.uint8)
    thermal = (70 + 40 * smooth_noise(s, s, rng)).astype(np.uint8)
    lidar = np.zeros((s, s), np.uint8)
    rows = np.arange(int(rng.integers(0, 4)), s, 4)
    scan = 30 + 50 * ground[rows, :] + rng.normal(0, 5, (rows.size, s))
    lidar[rows, :] = scan.clip(1, 255).astype(np.uint8)
    lidar[:, rng.random(s) < 0.3] = 0
    box = None
    if positive:
        side = int(rng.integers(s // 5, s // 2))
        x0, y0 = (int(v) for v in rng.integers(2, s - side - 2, size=2))
        cell = side / 6
        bits = rng.random((4, 4)) < 0.5
        visual[y0:y0 + side, x0:x0 + side] = 20
        for (r, c), on in np.ndenumerate(bits):
            if on:
                ya, xa = int(y0 + (r + 1) * cell), int(x0 + (c + 1) * cell)
                visual[ya:int(ya + cell), xa:int(xa + cell)] = 235
        thermal[y0:y0 + side, x0:x0 + side] = np.maximum(thermal[y0:y0 + side, x0:x0 + side], 120)
        cx, cy, r = x0 + side // 2, y0 + side // 2, max(2, side // 3)
        cv2.circle(thermal, (cx, cy), r, 215, thickness=max(2, side // 10))
        cv2.line(thermal, (cx - r, cy), (cx + r, cy), 200, max(1, side // 14))
        patch = lidar[y0:y0 + side, x0:x0 + side]
        patch[patch > 0] = rng.integers(220, 256, size=int((patch > 0).sum()), dtype=np.uint8)
        box = (float(x0), float(y0), float(x0 + side), float(y0 + side))
    return cv2.merge([visual, thermal, lidar]), box


def make_demo_dataset(out: str | Path, n: int = 12, size: int = 160, seed: int = 0, negatives: float = 0.15,
                      overwrite: bool = False) -> Path:
    """Write a dataset of ``n`` images (80/10/10 split, about ``negatives`` without a marker) to ``out``."""
    rng = np.random.default_rng(seed)
    out = Path(out)
    records = []
    n_val = max(1, n // 10) if n >= 3 else 0
    splits = ["val"] * n_val + ["test"] * n_val + ["train"] * (n - 2 * n_val)
    splits = [splits[i] for i in rng.permutation(n)]
    with atomic_dir(out, overwrite=overwrite) as tmp:
        (tmp / "images").mkdir()
        for i in range(n):
            positive = i == 0 or rng.random() >= negatives
            image, box = demo_image(rng, size, positive)
            name = f"images/{i:06d}.png"
            cv2.imwrite(str(tmp / name), image)
            b = box if box is not None else (np.nan,) * 4
            records.append({"image": name, "xmin": b[0], "ymin": b[1], "xmax": b[2], "ymax": b[3],
                            "objectness": int(box is not None), "split": splits[i]})
        write_labels(tmp / "labels.csv", pd.DataFrame.from_records(records))
        write_dataset_info(tmp, DatasetInfo("demo", (size, size), list(CHANNELS),
                                            {"source": "artuga.augment.demo", "seed": seed,
                                             "lidar_encoding": "intensity"}))
    return out
