"""A small real fused dataset (PNG files + labels.csv + dataset.yaml) for the model tests."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import yaml


def make_fused_dataset(root: Path, n: int = 40, size: int = 64, seed: int = 0, negatives: float = 0.2,
                       splits: tuple[float, float] = (0.7, 0.15), positives: bool = True) -> Path:
    """Write ``n`` 3-channel PNGs with a bright square 'marker' (per-channel contrast) and labels.csv.

    Splits: the first fraction train, the next val, the rest test.
    """
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    (root / "images").mkdir(exist_ok=True)
    rows = []
    n_train = int(round(n * splits[0]))
    n_val = int(round(n * splits[1]))
    for i in range(n):
        img = rng.integers(0, 60, size=(size, size, 3), dtype=np.uint8)
        name = f"images/{i:04d}.png"
        positive = positives and rng.random() >= negatives
        split = "train" if i < n_train else ("val" if i < n_train + n_val else "test")
        if positive:
            s = int(rng.integers(size // 6, size // 2))
            x0 = int(rng.integers(0, size - s))
            y0 = int(rng.integers(0, size - s))
            img[y0:y0 + s, x0:x0 + s, 0] = 220
            img[y0:y0 + s, x0:x0 + s, 1] = 180
            img[y0 + s // 4:y0 + s - s // 4, x0 + s // 4:x0 + s - s // 4, 2] = 250
            rows.append([name, x0, y0, x0 + s, y0 + s, 1, split])
        else:
            rows.append([name, None, None, None, None, 0, split])
        cv2.imwrite(str(root / name), img)
    df = pd.DataFrame(rows, columns=["image", "xmin", "ymin", "xmax", "ymax", "objectness", "split"])
    df.to_csv(root / "labels.csv", index=False)
    (root / "dataset.yaml").write_text(yaml.safe_dump({"name": "toy", "image_size": [size, size],
                                                       "channels": ["visual", "thermal", "lidar"]}))
    return root
