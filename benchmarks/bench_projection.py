"""Benchmark: project 100k LiDAR points into a 1440x1080 camera on one core.

    .venv/bin/python benchmarks/bench_projection.py [--points 100000] [--runs 200]

Compares, in the same run and on the same points:
  * artuga: transform + cull + full OpenCV distortion + bounds + z-buffer + 8-bit render
    (``project_cloud`` + ``render``), and the projection alone;
  * cv2.projectPoints on the same points (projection only: no culling, no z-buffer),
    with the z-buffer/render of artuga added for a like-for-like total.
Median of many runs after warm-up; prints a table and writes benchmarks/results/projection.json.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, set before numpy / cv2 load their thread pools

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from artuga.fusion.lidar_render import render  # noqa: E402
from artuga.geometry.projection import project_cloud  # noqa: E402

cv2.setNumThreads(1)


def timeit(fn, runs: int, warmup: int = 10) -> dict[str, float]:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    return {"median_ms": statistics.median(times), "p10_ms": times[len(times) // 10],
            "p90_ms": times[(9 * len(times)) // 10]}


def scene(n: int, seed: int = 0) -> np.ndarray:
    """A 360-degree scan: ground and walls around the sensor, ~1/3 of it in front of the camera."""
    rng = np.random.default_rng(seed)
    az = rng.uniform(-np.pi, np.pi, n)
    el = rng.uniform(np.radians(-25), np.radians(3), n)
    r = rng.uniform(2, 60, n)
    return np.c_[r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "projection.json")
    args = ap.parse_args()

    W, H = 1440, 1080
    K = np.array([[1100.0, 0, 719.5], [0, 1100.0, 539.5], [0, 0, 1]])
    dist5 = np.array([-0.12, 0.08, 0.001, -0.0015, -0.01])
    dist14 = np.r_[dist5[:4], dist5[4], 0.01, -0.005, 0.002, 1e-4, -1e-4, 2e-4, -2e-4, 0.002, -0.001]
    # LiDAR x forward, z up -> camera x right, y down, z forward
    T = np.array([[0, -1, 0, 0.05], [0, 0, -1, -0.1], [1, 0, 0, -0.2], [0, 0, 0, 1.0]])
    xyz = scene(args.points)
    inten = np.random.default_rng(1).uniform(0, 255, args.points)
    rvec = cv2.Rodrigues(T[:3, :3])[0]
    tvec = T[:3, 3].copy()

    results: dict[str, object] = {
        "points": args.points, "image": [W, H], "runs": args.runs, "threads": 1,
        "numpy": np.__version__, "opencv": cv2.__version__, "python": platform.python_version(),
        "machine": platform.processor() or platform.machine(),
        "note": "shared machine under load from other agents; rerun for clean figures",
    }
    proj = project_cloud(xyz, T, K, dist5, W, H)
    results["in_image"] = len(proj)

    for name, dist in (("k5", dist5), ("k14", dist14)):
        full = timeit(lambda d=dist: render(project_cloud(xyz, T, K, d, W, H), "intensity", inten),
                      args.runs)
        only = timeit(lambda d=dist: project_cloud(xyz, T, K, d, W, H), args.runs)
        cvp = timeit(lambda d=dist: cv2.projectPoints(xyz, rvec, tvec, K, d), args.runs)
        results[name] = {"artuga_total_ms": full, "artuga_projection_ms": only, "cv2_projectPoints_ms": cvp}
    p = project_cloud(xyz, T, K, dist5, W, H)
    results["zbuffer_render_ms"] = timeit(lambda: render(p, "intensity", inten), args.runs)
    results["densify2_ms"] = timeit(lambda: render(p, "intensity", inten, densify=2), max(20, args.runs // 10))

    print(f"{args.points} points -> {W}x{H}, one thread, median of {args.runs} runs "
          f"({results['in_image']} land in the image)")
    print(f"{'distortion':<11} {'artuga total':>13} {'artuga proj':>12} {'cv2.projectPoints':>18}")
    for name in ("k5", "k14"):
        r = results[name]
        print(f"{name:<11} {r['artuga_total_ms']['median_ms']:>10.2f} ms {r['artuga_projection_ms']['median_ms']:>9.2f}"
              f" ms {r['cv2_projectPoints_ms']['median_ms']:>15.2f} ms")
    print(f"z-buffer + render alone: {results['zbuffer_render_ms']['median_ms']:.2f} ms; "
          f"with --densify 2: {results['densify2_ms']['median_ms']:.2f} ms")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    from artuga.core.io import write_text_atomic

    write_text_atomic(args.out, json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
