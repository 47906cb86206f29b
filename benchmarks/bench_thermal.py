"""What each `artuga fuse --thermal` mode leaves of the marker's heat signature (docs/fusion.md#thermal).

    python benchmarks/bench_thermal.py [--work DIR] [--frames 200] [--seed 42]

Simulates a capture (``artuga synth``), fuses it with ``--thermal fixed``, ``ambient`` and
``percentile`` and measures, over the positive frames, on the fused 160 px thermal channel:

- ``background``: the frame's median grey level (mean and standard deviation over frames;
  a small spread means a given temperature rise looks the same in every frame);
- ``marker_peak_above_background``: the hottest pixel inside the marker box minus the median
  (the heated elements), mean and 10th percentile over frames;
- ``saturated_frames``: frames whose marker box reaches 255;
- ``decoy_as_hot``: frames where a pixel outside the box is as hot as the hottest in it.

Writes benchmarks/results/thermal.json and docs/figures/thermal_modes.png (one row per mode,
the same frames: day, overcast, dusk, night, a frame with a heated decoy).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from machine import machine_info, write_result  # noqa: E402

MODES = ("fixed", "ambient", "percentile")


def artuga(*args: object) -> None:
    print("+ artuga", " ".join(map(str, args)), flush=True)
    subprocess.run([sys.executable, "-m", "artuga", "--quiet", *map(str, args)], check=True)


def frame_stats(ds: Path) -> pd.DataFrame:
    lab = pd.read_csv(ds / "labels.csv")
    rows = []
    for r in lab[lab["objectness"] == 1].itertuples():
        t = cv2.imread(str(ds / r.image), cv2.IMREAD_UNCHANGED)[..., 1].astype(float)
        content = t[20:140]  # letterbox 720x540 -> rows 20..139
        x0, y0, x1, y1 = int(r.xmin), int(r.ymin), int(np.ceil(r.xmax)), int(np.ceil(r.ymax))
        inside = t[y0:y1, x0:x1]
        mask = np.zeros_like(t, bool)
        mask[y0:y1, x0:x1] = True
        mask[:20] = mask[140:] = True
        med = float(np.median(content))
        rows.append({"image": r.image, "background": med, "peak": float(inside.max()) - med,
                     "saturated": inside.max() >= 255, "decoy": bool((t[~mask] >= inside.max()).any())})
    return pd.DataFrame(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=ROOT / "benchmarks" / "out" / "thermal")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" / "thermal_modes.png")
    a = ap.parse_args()
    cap = a.work / "capture"
    if not (cap / "frames.csv").is_file():
        artuga("synth", "--out", cap, "--frames", a.frames, "--seed", a.seed, "--workers", 2, "--overwrite")
    out: dict[str, object] = {"frames": a.frames, "seed": a.seed, "size": 160}
    for mode in MODES:
        ds = a.work / mode
        if not (ds / "labels.csv").is_file():
            artuga("fuse", "--capture", cap, "--out", ds, "--thermal", mode, "--workers", 2, "--overwrite")
        s = frame_stats(ds)
        out[mode] = {"background_mean": round(s["background"].mean(), 1),
                     "background_std": round(s["background"].std(), 1),
                     "marker_peak_above_background_mean": round(s["peak"].mean(), 1),
                     "marker_peak_above_background_p10": round(float(np.percentile(s["peak"], 10)), 1),
                     "saturated_frames": round(float(s["saturated"].mean()), 3),
                     "decoy_as_hot_frames": round(float(s["decoy"].mean()), 3), "positives": len(s)}
    scene = pd.read_csv(cap / "scene.csv", dtype={"frame": str})
    picks = []
    for light in ("day", "overcast", "dusk", "night"):
        f = scene[(scene["lighting"] == light) & (scene["intent"] == "positive")]
        if len(f):
            picks.append((light, f["frame"].iloc[0]))
    hot = scene[scene["decoys"].fillna("").str.contains("hot_plate") & (scene["intent"] == "positive")
                & ~scene["frame"].isin([f for _, f in picks])]
    if len(hot):
        picks.append(("heated decoys", hot["frame"].iloc[0]))
    _figure(a.work, picks, a.figure)
    out["figure"] = str(a.figure.relative_to(ROOT)) if a.figure.is_relative_to(ROOT) else str(a.figure)
    out["figure_frames"] = picks
    out["machine"] = machine_info()
    path = write_result("thermal", out)
    print(json.dumps({k: v for k, v in out.items() if k in MODES}, indent=1))
    print("wrote", path, "and", a.figure)


def _figure(work: Path, picks: list[tuple[str, str]], path: Path) -> None:
    cell, rows, left, top = 160, 120, 90, 22  # the letterboxed content: rows 20..139 of 160
    grid = np.full((top + rows * len(MODES), left + cell * len(picks)), 255, np.uint8)
    for j, (label, frame) in enumerate(picks):
        cv2.putText(grid, label, (left + j * cell + 4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, 0, 1, cv2.LINE_AA)
        for i, mode in enumerate(MODES):
            t = cv2.imread(str(work / mode / "images" / f"{frame}.png"), cv2.IMREAD_UNCHANGED)[20:140, :, 1]
            grid[top + i * rows: top + (i + 1) * rows, left + j * cell: left + (j + 1) * cell] = t
    for i, mode in enumerate(MODES):
        cv2.putText(grid, mode, (4, top + i * rows + rows // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.5, 0, 1, cv2.LINE_AA)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), grid)


if __name__ == "__main__":
    main()
