"""`artuga fuse` on a whole capture (docs/formats.md#dataset): every frame fused, labels, dataset.yaml.

Frames come from the capture listing (:func:`artuga.datasets.capture.list_frames`), each is
fused by :func:`artuga.fusion.frame.fuse_frame` (in worker processes with ``workers`` > 1;
the bytes do not depend on it), and a rerun resumes: a frame is finished when its image decodes
and fused_frames.csv records it (with the scene plane that registered its thermal image), so
fuse_report.json counts what the whole dataset holds, resumed or not; other frames are fused
(again). Labels come from ground_truth.csv, its boxes mapped through the fit
(:mod:`artuga.fusion.fit`); a frame ground_truth.csv does not label (no file, no row, or a
row with empty objectness) is *unlabelled*: its row has empty objectness and box cells, and
dataset.yaml records ``labelled: false`` and ``counts.unlabelled`` (docs/formats.md#labels).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from artuga.core.errors import DataError
from artuga.fusion.fit import make_fit
from artuga.fusion.frame import FrameResult, fuse_frame
from artuga.fusion.options import FuseConfig
from artuga.fusion.thermal import fuse_mapping
from artuga.geometry.calibration import Calibration


def config_fingerprint(config: FuseConfig, capture: Path) -> dict[str, Any]:
    return {"capture": str(Path(capture).resolve()), **config.to_dict()}


def valid_output_image(path: Path, size: int) -> bool:
    """True when ``path`` decodes as a size x size 3-channel 8-bit PNG (a finished frame)."""
    import cv2

    if not path.is_file():
        return False
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    return img is not None and img.dtype == np.uint8 and img.shape == (size, size, 3)


def read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


CONFIG_NAME = "fuse_config.json"
REPORT_NAME = "fuse_report.json"
SKIPPED_NAME = "skipped.csv"
FRAMES_NAME = "fused_frames.csv"  # the finished frames and their thermal plane: what a resume keeps
PLANES = ("lidar", "altitude", "infinity")
CHECKPOINT_EVERY = 16  # fused frames between two rewrites of fused_frames.csv during a run


def read_fused_frames(path: Path) -> dict[str, str]:
    """frame -> thermal plane of the rows of fused_frames.csv ({} when it is missing or unreadable;
    a row that does not end in a known plane is ignored, so its frame is fused again)."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return {}
    out: dict[str, str] = {}
    for line in lines[1:]:
        frame, _, plane = line.rpartition(",")
        if frame and plane in PLANES:
            out[frame] = plane
    return out


def write_fused_frames(path: Path, planes: dict[str, str]) -> None:
    """fused_frames.csv (frame,thermal_plane), written atomically."""
    from artuga.core.io import write_text_atomic

    write_text_atomic(path, "frame,thermal_plane\n" + "".join(f"{f},{p}\n" for f, p in planes.items()))

_WORKER: dict[str, Any] = {}


def _init_worker(calib: Calibration, root: str, out: str, config: FuseConfig) -> None:
    import cv2

    cv2.setNumThreads(1)
    _WORKER.update(calib=calib, root=Path(root), out=Path(out), config=config)


def _work(job: tuple[str, float | None, str | None]) -> FrameResult:
    """Fuse one frame in a worker; never raises for a bad modality (returns status skipped).

    job: (frame, altitude or None, the thermal plane fused_frames.csv records for it or None).
    """
    import cv2
    from artuga.core.io import write_bytes_atomic

    frame, altitude, plane = job
    calib: Calibration = _WORKER["calib"]
    config: FuseConfig = _WORKER["config"]
    target = _WORKER["out"] / "images" / f"{frame}.png"
    if plane is not None and valid_output_image(target, config.size):
        return FrameResult(frame, "done", plane=plane)
    try:
        fused, result = fuse_frame(calib, _WORKER["root"], frame, altitude, config)
    except DataError as exc:
        return FrameResult(frame, "skipped", reason=str(exc))
    ok, buf = cv2.imencode(".png", fused)
    if not ok:
        return FrameResult(frame, "skipped", reason=f"{target}: cannot encode PNG")
    write_bytes_atomic(target, buf.tobytes())
    return result


def _prepare_output(out: Path, root: Path, fingerprint: dict[str, Any], overwrite: bool) -> None:
    """Check the output folder (new, empty, or a fuse output of the same capture and options) and
    start it: images/, the options fingerprint, no stale partial files."""
    import shutil

    from artuga.core.errors import OutputError
    from artuga.core.io import check_output_dir, write_text_atomic

    r_out, r_root = out.resolve(), root.resolve()
    if r_out == r_root or r_out in r_root.parents or r_root in r_out.parents:
        raise OutputError("the output folder must not contain, or be inside, the capture", out)
    check_output_dir(out, beside=False)  # before any frame is fused: unwritable, under a regular file
    if out.is_dir() and any(out.iterdir()):
        previous = read_json(out / CONFIG_NAME)
        if previous is None:
            # never delete a folder we did not write, even with --overwrite
            raise OutputError("folder is not empty and is not an artuga fuse output (choose another --out)", out)
        if previous != fingerprint:
            if not overwrite:
                raise OutputError("folder was fused from another capture or with other options (use --overwrite "
                                  "to replace it)", out)
            shutil.rmtree(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / CONFIG_NAME, json.dumps(fingerprint, indent=2) + "\n")
    _remove_partials(out / "images")  # left by an interrupted run: never trusted


def _remove_partials(folder: Path) -> None:
    for stale in folder.glob(".*.partial*"):
        stale.unlink(missing_ok=True)


def _fuse_frames(calib: Calibration, root: Path, out: Path, config: FuseConfig, jobs: list, workers: int,
                 strict: bool, progress, warn) -> list[FrameResult]:
    """Fuse every job (frame, altitude, recorded plane) in order, in ``workers`` processes; warn about
    skipped frames. fused_frames.csv is rewritten every CHECKPOINT_EVERY fused frames, so a run
    that is killed keeps what it finished.

    The workers die with this process (kill -9 included) and are killed when this fails or is
    interrupted; what they were writing is removed then.
    """
    import contextlib

    from artuga.core.workers import FRESH, runs_in_process, worker_pool

    results: list[FrameResult] = []
    finished = {frame: plane for frame, _, plane in jobs if plane is not None}
    since = 0
    with contextlib.ExitStack() as stack:
        stack.callback(_remove_partials, out / "images")  # runs after the pool is gone
        if runs_in_process(workers):
            _init_worker(calib, str(root), str(out), config)
            stream: Any = map(_work, jobs)
        else:
            # fresh workers, not forked from here: a fork copies the locks other threads of this process
            # hold (torch, BLAS, a pytest session's), and a worker forked while one is held waits forever
            pool = stack.enter_context(worker_pool(workers, _init_worker, (calib, str(root), str(out), config),
                                                   FRESH, single_threaded=True))
            stream = pool.map(_work, jobs, chunksize=4)
        for result in (progress(stream, len(jobs)) if progress else stream):
            results.append(result)
            if result.status == "fused":
                finished[result.frame] = result.plane
                since += 1
                if since >= CHECKPOINT_EVERY:
                    write_fused_frames(out / FRAMES_NAME, finished)
                    since = 0
            elif result.status == "skipped":
                finished.pop(result.frame, None)
            for w in result.warnings:
                warn(f"frame {result.frame}: {w}")
            if result.status == "skipped":
                if strict:
                    raise DataError(f"frame {result.frame}: {result.reason} (--strict)")
                warn(f"frame {result.frame} skipped: {result.reason}")
    return results


def label_rows(results: list[FrameResult], truth: dict[str, tuple[np.ndarray, int]] | None, fit,
               ) -> tuple[list[dict[str, Any]], int, int]:
    """labels.csv rows of the fused frames: (rows, frames ground_truth.csv does not label, boxes cut away).

    A frame that ground truth does not label (no ground_truth.csv, no row, or a row with empty
    objectness: a frame left for review) is unlabelled (objectness and box cells empty, NaN here);
    a labelled positive whose box the fit cuts away is negative (objectness 0).
    """
    from artuga.datasets.labels import BOX_COLUMNS

    empty = dict.fromkeys(BOX_COLUMNS, np.nan)
    rows: list[dict[str, Any]] = []
    unlabelled = emptied = 0
    for r in results:
        if r.status == "skipped":
            continue
        rel = f"images/{r.frame}.png"
        if truth is None or r.frame not in truth:
            unlabelled += 1
            rows.append({"image": rel, **empty, "objectness": np.nan})
            continue
        box, obj = truth[r.frame]
        if obj == 1:
            b = fit.boxes(box[None])[0]
            if (b[2] - b[0]) * (b[3] - b[1]) <= 0:
                obj = 0
                emptied += 1
        if obj == 1:
            rows.append({"image": rel, **dict(zip(BOX_COLUMNS, b, strict=True)), "objectness": 1})
        else:
            rows.append({"image": rel, **empty, "objectness": 0})
    return rows, unlabelled, emptied


def _keep_previous_split(labels, path: Path) -> None:
    """A resumed run keeps the split `artuga split` assigned (labels: the new labels frame, in place)."""
    import pandas as pd

    if not path.is_file():
        return
    try:
        old = pd.read_csv(path, dtype={"image": str, "split": str})
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError):
        return
    if "split" in old.columns and "image" in old.columns:
        split = dict(zip(old["image"], old["split"], strict=True))
        labels["split"] = [split.get(i, "train") if isinstance(split.get(i), str) else "train"
                           for i in labels["image"]]


def fuse_capture(capture: str | Path, out: str | Path, config: FuseConfig, workers: int = 1,
                 strict: bool = False, overwrite: bool = False, progress=None, warn=None) -> dict[str, Any]:
    """Fuse every frame of ``capture`` into the dataset folder ``out`` (resumable); return a summary.

    progress(iterable, total) wraps the result stream (a progress bar); warn(msg) reports one line.
    """
    import time

    import pandas as pd
    from artuga.core.io import write_text_atomic
    from artuga.datasets.capture import CaptureLayout, list_frames, read_ground_truth
    from artuga.datasets.fused import CHANNELS, DatasetInfo, write_dataset_info
    from artuga.datasets.labels import LABEL_COLUMNS, write_labels
    from artuga.geometry.calibration import load_calibration

    t0 = time.perf_counter()
    root = Path(capture)
    out = Path(out)
    warn = warn or (lambda _m: None)
    if not root.is_dir():
        raise DataError("capture folder not found", root)
    layout = CaptureLayout(root)
    calib = load_calibration(layout.calibration)
    if calib.thermal is None:
        raise DataError("thermal camera is missing (fuse registers thermal into the visual camera)",
                        layout.calibration)
    frames, altitude = list_frames(root)
    if not frames:
        raise DataError("no frames to fuse", root)
    truth = read_ground_truth(root)
    _prepare_output(out, root, config_fingerprint(config, root), overwrite)
    recorded = read_fused_frames(out / FRAMES_NAME)
    jobs = [(f, altitude.get(f), recorded.get(f)) for f in frames]
    results = _fuse_frames(calib, root, out, config, jobs, workers, strict, progress, warn)
    write_fused_frames(out / FRAMES_NAME, {r.frame: r.plane for r in results if r.status != "skipped"})

    fit = make_fit(calib.visual.width, calib.visual.height, config.size, config.fit)
    rows, unlabelled, emptied = label_rows(results, truth, fit)
    if truth is None:
        warn(f"{layout.ground_truth} not found: the {len(rows)} images are unlabelled (empty objectness) "
             "until annotated (artuga annotate)")
    elif unlabelled:
        warn(f"{unlabelled} frames are not labelled in {layout.ground_truth} (no row, or empty objectness: left "
             "for review): their images are unlabelled until decided (artuga annotate review, artuga annotate "
             "apply) and fused again")
    if emptied:
        warn(f"{emptied} boxes fall outside the {config.fit} raster: labelled negative")
    skipped = [r for r in results if r.status == "skipped"]
    write_text_atomic(out / SKIPPED_NAME, "frame,reason\n" + "".join(
        f"{r.frame},\"{r.reason.replace(chr(34), chr(39))}\"\n" for r in skipped))
    labels = pd.DataFrame(rows, columns=LABEL_COLUMNS)
    _keep_previous_split(labels, out / "labels.csv")
    write_labels(out / "labels.csv", labels)
    positives = sum(r["objectness"] == 1 for r in rows)
    counts = {"images": len(rows), "positives": int(positives),
              "negatives": int(sum(r["objectness"] == 0 for r in rows)), "skipped": len(skipped)}
    extra: dict[str, Any] = {"source": str(root.resolve()), "counts": counts, "lidar_encoding": config.lidar_render,
                             "fuse": {**config.to_dict(),
                                      "thermal_units": fuse_mapping(config).units,
                                      "labels": "ground_truth.csv" if truth is not None else "none",
                                      "content": [int(v) for v in fit.content]}}
    if unlabelled:
        counts["unlabelled"] = unlabelled
        extra["labelled"] = False
    write_dataset_info(out, DatasetInfo(out.name, (config.size, config.size), list(CHANNELS), extra))
    seconds = time.perf_counter() - t0
    # the dataset's frames, whichever run fused them; resumed, seconds and fps describe this run
    kept = [r for r in results if r.status != "skipped"]
    fused_now = sum(1 for r in kept if r.status == "fused")
    report = {"capture": str(root), "out": str(out), "frames": len(frames), "fused": len(kept),
              "resumed": len(kept) - fused_now, "skipped": len(skipped),
              "skipped_frames": [{"frame": r.frame, "reason": r.reason} for r in skipped],
              "thermal_plane": {k: sum(1 for r in kept if r.plane == k) for k in PLANES}, "counts": counts,
              "workers": workers, "seconds": round(seconds, 3),
              "fps": round(fused_now / seconds, 3) if seconds > 0 else None}
    write_text_atomic(out / REPORT_NAME, json.dumps(report, indent=2) + "\n")
    return report
