"""`--preview`: one image under each op and strength, like the paper's weather figure.

Columns are the ops (original, flips, salt-and-pepper, bright/dark 10/50/90 %,
fog 10-50/50-90/90-100 %, then the activation cases with sensors off, or the
modality dropout of ``--drop``); rows are the stack shown as
colour (R = visual, G = thermal, B = LiDAR, named, not guessed from a viewer's
channel order) and then each channel on its own in grey. The marker box is
drawn on the stack row.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from artuga.augment.activation import disabled_of
from artuga.augment.channels import CHANNELS
from artuga.augment.compose import AugmentConfig, Pipeline, Step
from artuga.augment.conditions import CONDITIONS, WEATHER_CONDITIONS
from artuga.core.io import atomic_path

HEADER = 30
LEFT = 64
MIN_CELL = 96
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def preview_columns(config: AugmentConfig) -> list[tuple[str, tuple[Step, ...]]]:
    """(label, steps) of each preview column for ``config``."""
    cols: list[tuple[str, tuple[Step, ...]]] = [("original", ()), ("hflip", (Step("hflip"),)),
                                                 ("vflip", (Step("vflip"),))]
    amount = config.salt_pepper if config.salt_pepper > 0 else 0.002
    cols.append((f"s&p {amount:g}", (Step("salt_pepper", params={"amount": amount}),)))
    for key in WEATHER_CONDITIONS:
        label, steps = CONDITIONS[key]
        if key.startswith("fog"):
            steps = tuple(Step(s.name, s.p, {**s.params, "lidar_encoding": config.lidar_encoding}, s.ranges)
                          for s in steps)
        cols.append((label.replace("Fog ", "fog ").replace("Bright ", "bright ").replace("Dark ", "dark "),
                     steps))
    if config.activation is not None and not config.drop:  # the activation cases other than 'all'
        for key in (k for k, share in config.activation if k != "all" and share > 0):
            cols.append((f"on {key}", (Step("drop_modalities", params={"drop": disabled_of(key)}),)))
        return cols
    for name in config.drop or ("lidar",):
        cols.append((f"drop {name}", (Step("drop_modalities", params={"drop": (name,)}),)))
    return cols


def _label(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.38) -> None:
    cv2.putText(img, text, org, _FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)


def render_preview(image: np.ndarray, boxes: np.ndarray, config: AugmentConfig | None = None,
                   channels: Sequence[str] = CHANNELS, seed: int = 0, cell: int | None = None) -> np.ndarray:
    """The preview grid as a BGR uint8 image ``(HEADER + 4*cell, LEFT + ncols*cell, 3)``.

    ``cell`` defaults to the image width, at least MIN_CELL (small images are
    enlarged without interpolation).
    """
    config = config or AugmentConfig()
    cell = cell or max(MIN_CELL, int(image.shape[1]))
    cols = preview_columns(config)
    names = list(channels)
    grid = np.full((HEADER + 4 * cell, LEFT + len(cols) * cell, 3), 255, np.uint8)
    for r, text in enumerate(["stack", *names]):
        _label(grid, text, (4, HEADER + r * cell + cell // 2))
    order = [names.index(n) if n in names else i for i, n in enumerate(("lidar", "thermal", "visual"))]
    for c, (label, steps) in enumerate(cols):
        rng = np.random.default_rng([seed, c])
        out, nb, _ = Pipeline(steps, tuple(names))(image, boxes, rng)
        x = LEFT + c * cell
        _label(grid, label, (x + 4, HEADER - 10))
        stack = cv2.resize(np.ascontiguousarray(out[..., order]), (cell, cell),
                           interpolation=cv2.INTER_NEAREST)
        sx, sy = cell / image.shape[1], cell / image.shape[0]
        for b in np.asarray(nb, dtype=float).reshape(-1, 4):
            if np.isfinite(b).all():
                cv2.rectangle(stack, (int(round(b[0] * sx)), int(round(b[1] * sy))),
                              (int(round(b[2] * sx)) - 1, int(round(b[3] * sy)) - 1), (0, 255, 255), 1)
        grid[HEADER:HEADER + cell, x:x + cell] = stack
        for r in range(3):
            plane = cv2.resize(np.ascontiguousarray(out[..., r]), (cell, cell),
                               interpolation=cv2.INTER_NEAREST)
            grid[HEADER + (r + 1) * cell:HEADER + (r + 2) * cell, x:x + cell] = plane[..., None]
        grid[HEADER:, x] = 255
    return grid


def write_preview(path: str | Path, image: np.ndarray, boxes: np.ndarray, config: AugmentConfig | None = None,
                  channels: Sequence[str] = CHANNELS, seed: int = 0) -> Path:
    """Render the preview grid of one image and write it atomically as PNG to ``path``."""
    path = Path(path)
    grid = render_preview(image, boxes, config, channels, seed)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), grid, [cv2.IMWRITE_PNG_COMPRESSION, 6]):
            from artuga.core.errors import OutputError

            raise OutputError("cannot write PNG", path)
    return path
