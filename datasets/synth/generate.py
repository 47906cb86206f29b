"""`artuga synth`: generate a raw capture (docs/formats.md#capture) from the simulated rig.

Each frame draws everything from its own generator seeded by (seed, frame), and
the positive/negative plan is fixed by the seed up front, so the bytes written do
not depend on the number of workers. The capture is built in a temporary folder
beside ``out`` and renamed into place when complete.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from artuga.core.errors import UsageError
from artuga.core.io import atomic_dir, write_text_atomic
from artuga.core.workers import FRESH, runs_in_process, worker_pool
from artuga.datasets.capture import FRAMES_COLUMNS, GT_COLUMNS, CaptureLayout, frame_name, write_table
from artuga.datasets.pcd import pcd_bytes
from artuga.datasets.synth.calibration import TRUTH_FILE, nominal_calibration, sample_calibration_scene
from artuga.datasets.synth.options import SynthConfig
from artuga.datasets.synth.raycast import PAD_TOP
from artuga.datasets.synth.render import render_lidar, render_thermal, render_visual
from artuga.datasets.synth.rig import Rig, default_rig
from artuga.datasets.synth.scene import Scene, project_points, sample_scene, sensor_pose
from artuga.geometry import marker, se3
from artuga.geometry.projection import pixel_box, project_cloud

FRAME_RATE_HZ = 10.0
SCENE_COLUMNS = ["frame", "roll_deg", "pitch_deg", "surface", "lighting", "t_air_k", "heater_dk", "intent",
                 "visible_fraction", "clutter", "decoys", "heaters_in_view", "lidar_pad_points"]
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY]


def marker_box(scene_pose, rig: Rig) -> tuple[np.ndarray, float] | None:
    """Visual-pixel xyxy box of the pad top (continuous pixel coordinates, docs/formats.md#conventions,
    clipped to the image) and the full projected area (px^2)."""
    uv, z = project_points(scene_pose, rig, marker.marker_outline())
    if (z <= 0.05).any():
        return None
    box = pixel_box(uv, rig.visual.width, rig.visual.height)
    if box is None:
        return None
    return box, abs(cv2.contourArea((uv + 0.5).astype(np.float32)))


def heaters_in_view(scene_pose, rig: Rig) -> int:
    """How many of the marker's five heated elements have their centre inside both the visual and
    the thermal image (artuga.geometry.projection's rule): what the fused thermal channel can show."""
    pts = marker.heater_object_points()
    seen = np.ones(len(pts), bool)
    for cam, T_visual_cam in ((rig.visual, np.eye(4)), (rig.thermal, rig.T_visual_thermal)):
        T_cam_world = se3.invert(se3.rigid(*sensor_pose(scene_pose, T_visual_cam)))
        inside = np.zeros(len(pts), bool)
        inside[project_cloud(pts, T_cam_world, cam.K, cam.dist, cam.width, cam.height).index] = True
        seen &= inside
    return int(seen.sum())


def frame_scene(rng: np.random.Generator, rig: Rig, intent: str) -> Scene:
    """The scene of a frame of this intent ('calibration': a calibration view, see calibration.py)."""
    if intent == "calibration":
        return sample_calibration_scene(rng, rig)
    return sample_scene(rng, rig, intent)


def render_frame(index: int, intent: str, seed: int, rig: Rig) -> dict[str, Any]:
    """Render one frame; returns its rows and the encoded files (PNG/PCD bytes)."""
    rng = np.random.default_rng([seed, index])
    scene = frame_scene(rng, rig, intent)
    heater_dk = float(rng.uniform(15.0, 45.0))
    visual, hits = render_visual(scene, rig, rng)
    thermal = render_thermal(scene, rig, rng, heater_dk)
    xyz, intensity, on_pad = render_lidar(scene, rig, rng)

    box = marker_box(scene.pose, rig)
    visible_px = int(np.count_nonzero(hits.sid == PAD_TOP))
    img_area = rig.visual.width * rig.visual.height
    frac = 0.0 if box is None else visible_px / max(box[1], 1.0)
    least = marker.POSITIVE_MIN_FRACTION
    positive = box is not None and (frac >= least or visible_px >= least * img_area)
    name = frame_name(index)
    p = scene.pose
    gt: list[Any] = [name, "", "", "", "", 0]
    if positive and box is not None:
        gt = [name, *(round(float(v), 3) for v in box[0]), 1]
    ok_v, png_v = cv2.imencode(".png", visual, PNG_PARAMS)
    ok_t, png_t = cv2.imencode(".png", thermal, PNG_PARAMS)
    assert ok_v and ok_t
    return {
        "name": name,
        "frames": [name, f"{index / FRAME_RATE_HZ:.3f}", round(p.alt, 4), round(p.x, 4), round(p.y, 4),
                   round(p.yaw_deg % 360.0, 3)],
        "gt": gt,
        "scene": [name, round(p.roll_deg, 3), round(p.pitch_deg, 3), scene.surface, scene.lighting.mode,
                  round(scene.lighting.t_air, 2), round(heater_dk, 2), intent, round(min(frac, 1.0), 4),
                  "|".join(c.name for c in scene.clutter), "|".join(scene.decoys),
                  heaters_in_view(p, rig), int(on_pad.sum())],
        "visual": png_v.tobytes(),
        "thermal": png_t.tobytes(),
        "lidar": pcd_bytes(xyz, intensity),
    }


def _write_frame(root: Path, result: dict[str, Any]) -> None:
    layout = CaptureLayout(root)
    name = result["name"]
    for key, path in (("visual", layout.visual(name)), ("thermal", layout.thermal(name)),
                      ("lidar", layout.lidar_path(name, ".pcd"))):
        path.write_bytes(result[key])



# Worker state for process pools (set by the initializer).
_WORKER: dict[str, Any] = {}


def _init_worker(seed: int, visual_size: tuple[int, int], root: str) -> None:
    cv2.setNumThreads(1)
    _WORKER.update(seed=seed, rig=default_rig(visual_size), root=Path(root))


def _work(task: tuple[int, str]) -> dict[str, Any]:
    index, intent = task
    result = render_frame(index, intent, _WORKER["seed"], _WORKER["rig"])
    _write_frame(_WORKER["root"], result)
    return {k: result[k] for k in ("frames", "gt", "scene")}


def _run(tasks: list[tuple[int, str]], workers: int, config: SynthConfig, root: Path) -> Iterator[dict[str, Any]]:
    if runs_in_process(workers):
        _init_worker(config.seed, config.visual_size, str(root))
        for t in tasks:
            yield _work(t)
        return
    # one BLAS/OpenMP thread per worker: the workers already use every core
    with worker_pool(workers, _init_worker, (config.seed, config.visual_size, str(root)), FRESH,
                     single_threaded=True) as pool:
        yield from pool.map(_work, tasks, chunksize=4)


def generate_capture(out: str | Path, config: SynthConfig, workers: int = 1, overwrite: bool = False,
                     progress: Callable[[Iterable[Any], int], Iterable[Any]] | None = None) -> dict[str, Any]:
    """Write a capture folder; returns a summary (frames, positives, negatives, seconds, ...)."""
    if config.frames < 1:
        raise UsageError("--frames must be at least 1")
    start = time.perf_counter()
    rig = default_rig(config.visual_size)
    tasks = list(enumerate(config.plan()))
    with atomic_dir(out, overwrite=overwrite) as tmp:
        CaptureLayout(tmp).make_folders()
        if config.calibration:  # nominal extrinsics for the solver, the truth beside them
            nominal_calibration(rig).save(CaptureLayout(tmp).calibration)
            rig.calibration().save(tmp / TRUTH_FILE)
        else:
            rig.calibration().save(CaptureLayout(tmp).calibration)
        stream: Iterable[dict[str, Any]] = _run(tasks, workers, config, tmp)
        if progress is not None:
            stream = progress(stream, len(tasks))
        rows = list(stream)
        layout = CaptureLayout(tmp)
        write_table(layout.frames, FRAMES_COLUMNS, (r["frames"] for r in rows))
        write_table(layout.ground_truth, GT_COLUMNS, (r["gt"] for r in rows))
        write_table(tmp / "scene.csv", SCENE_COLUMNS, (r["scene"] for r in rows))
        positives = sum(int(r["gt"][5]) for r in rows)
        meta = {"generator": "artuga synth", "seed": config.seed, "frames": config.frames,
                "visual_size": list(config.visual_size), "positives": positives,
                "marker": {"dictionary": marker.DICTIONARY_NAME, "ids": list(marker.MARKER_IDS),
                           "pad_size_m": marker.PAD_SIZE, "pad_height_m": marker.PAD_HEIGHT},
                "config": asdict(config)}
        if not config.calibration:  # keep the normal mode's capture.yaml as it was
            del meta["config"]["calibration"]
        import yaml

        write_text_atomic(layout.info, yaml.safe_dump(meta, sort_keys=False))
    return {"out": str(out), "frames": config.frames, "positives": positives,
            "negatives": config.frames - positives, "workers": workers,
            "seconds": round(time.perf_counter() - start, 3), "cpu_count": os.cpu_count()}
