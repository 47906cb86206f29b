"""`artuga augment` on a fused dataset folder (docs/formats.md#dataset).

Writes the originals plus augmented copies of each training image; val and
test images are copied byte for byte. Copy ``k`` (1-based) of the image in
labels.csv row ``i`` (0-based, data rows) is drawn with
``numpy.random.default_rng([seed, i, k])``, so the output bytes depend only on
the inputs and the options, never on ``--workers``. The output folder is built
under a temporary name and renamed into place at the end (artuga.core.io.atomic_dir):
a failure leaves nothing behind.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import cv2
import numpy as np
import pandas as pd
from artuga.augment.activation import CASES, disabled_of, plan_cases
from artuga.augment.channels import CHANNELS
from artuga.augment.compose import AugmentConfig, Pipeline, build_pipeline
from artuga.augment.fog import LIDAR_ENCODINGS
from artuga.core.errors import DataError, UsageError
from artuga.core.io import atomic_dir
from artuga.core.workers import FRESH, available_cores, runs_in_process, worker_pool
from artuga.datasets.fused import DatasetInfo, read_dataset_info, read_image, write_dataset_info
from artuga.datasets.labels import BOX_COLUMNS, LABELS, read_labels, resolve_image, write_labels

# The paper grows 914 images to 6,890 (about 7.54x); ``copies=None`` matches that ratio.
PAPER_GROWTH = 6890 / 914
PNG_PARAMS: list[int] = []  # OpenCV's default PNG settings: the fastest here, and as small as level 3

Progress = Callable[[Iterable[Any], int], Iterator[Any]]


@dataclass(frozen=True)
class _Task:
    index: int  # data row of labels.csv, 0-based
    rel: str  # image path relative to the dataset folder (POSIX)
    src: str
    boxes: tuple[float, float, float, float]
    copies: tuple[str, ...]  # relative output names of the augmented copies
    row: int  # CSV line, for messages
    size: tuple[int, int]  # dataset.yaml image_size (W, H): every image must have it
    disabled: tuple[tuple[str, ...], ...] = ()  # per copy: modalities its activation case switches off


def plan_copies(n_images: int, train_index: np.ndarray, copies: int | None, seed: int) -> np.ndarray:
    """Copies per training image ``(len(train_index),)`` int.

    With ``copies=None`` the whole dataset grows by PAPER_GROWTH: the extra
    images are spread evenly over the training images, the remainder going to
    a seeded random subset (914 images with 731 for training -> 6,890).
    """
    n_train = len(train_index)
    if copies is not None:
        return np.full(n_train, int(copies), dtype=int)
    if n_train == 0:
        return np.zeros(0, dtype=int)
    extra = max(0, round(n_images * PAPER_GROWTH) - n_images)
    per = np.full(n_train, extra // n_train, dtype=int)
    order = np.random.default_rng([seed, 0x636F70]).permutation(n_train)
    per[order[: extra % n_train]] += 1
    return per


def lidar_encoding_of(info: DatasetInfo) -> str:
    """How the LiDAR channel is rendered, from dataset.yaml (default intensity).

    Looks at ``lidar_encoding``, ``lidar_render`` or ``lidar`` (a string, or a
    mapping with ``render``/``encoding``); 'range' and 'depth' mean a larger
    value is farther.
    """
    for key in ("lidar_encoding", "lidar_render", "lidar"):
        value = info.extra.get(key)
        if isinstance(value, dict):
            value = value.get("encoding", value.get("render"))
        if isinstance(value, str):
            for enc in LIDAR_ENCODINGS:
                if enc in value.lower():
                    return enc
    return "intensity"


def _copy_name(rel: str, k: int) -> str:
    p = PurePosixPath(rel)
    return str(p.with_name(f"{p.stem}_aug{k}.png"))


def _process(task: _Task, root: str, pipeline: Pipeline, seed: int) -> list[tuple[str, list[float], str]]:
    """Write one original and its copies under ``root``; return (name, box, ops) per copy."""
    data, image = read_image(Path(task.src), task.size, task.row)
    dest = Path(root) / task.rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_bytes(data)
    boxes = np.array([task.boxes], dtype=np.float64)
    rows = []
    for k, name in enumerate(task.copies, start=1):
        rng = np.random.default_rng([seed, task.index, k])
        out, nb, ops = pipeline(image, boxes, rng, task.disabled[k - 1] if task.disabled else ())
        ok, buf = cv2.imencode(".png", out, PNG_PARAMS)
        if not ok:
            raise DataError("cannot encode PNG", Path(root) / name)
        (Path(root) / name).write_bytes(buf.tobytes())
        rows.append((name, nb[0].tolist(), ";".join(ops) if ops else "none"))
    return rows


def _process_chunk(args: tuple[list[_Task], str, Pipeline, int]) -> list[list[tuple[str, list[float], str]]]:
    tasks, root, pipeline, seed = args
    return [_process(t, root, pipeline, seed) for t in tasks]


def augment_dataset(data: str | Path, out: str | Path, config: AugmentConfig, copies: int | None = None,
                    seed: int = 0, workers: int = 1, overwrite: bool = False,
                    progress: Progress | None = None) -> dict[str, Any]:
    """Augment the dataset at ``data`` into the new folder ``out``; return a summary dict."""
    t0 = time.perf_counter()
    data, out = Path(data), Path(out)
    if copies is not None and copies < 0:
        raise UsageError(f"--copies must be >= 0 (got {copies})")
    if workers < 1:
        raise UsageError(f"--workers must be >= 1 (got {workers})")
    if out.resolve() == data.resolve():
        raise UsageError(f"--out must differ from --data (both are {out})")
    info = read_dataset_info(data)
    labels_path = data / LABELS
    df = read_labels(labels_path, data).reset_index(drop=True)
    channels = tuple(info.channels)
    if config.brightness is not None and "visual" not in channels:
        raise DataError(f"--brightness needs a 'visual' channel, channels are {list(channels)}",
                        data / "dataset.yaml")
    unknown = [d for d in config.drop if d not in channels]
    if unknown:
        raise UsageError(f"--drop: unknown modality {','.join(unknown)} (channels are {','.join(channels)})")
    if config.activation is not None and sorted(channels) != sorted(CHANNELS):
        raise DataError(f"activation cases need the channels {list(CHANNELS)}, channels are {list(channels)} "
                        "(--activation off)", data / "dataset.yaml")
    enc = config.lidar_encoding if config.lidar_encoding != "auto" else lidar_encoding_of(info)
    config = AugmentConfig(**{**config.__dict__, "lidar_encoding": enc})
    pipeline = build_pipeline(config, channels)

    rels = [str(PurePosixPath(str(r).replace("\\", "/"))) for r in df["image"]]
    srcs = []
    for i, rel in enumerate(rels):
        path = resolve_image(data, rel, labels_path, i + 2)
        if not path.is_file():
            raise DataError(f"row {i + 2}: image {rel!r} not found", path)
        srcs.append(path)
    train_index = np.flatnonzero(df["split"].to_numpy() == "train")
    per = np.zeros(len(df), dtype=int)
    per[train_index] = plan_copies(len(df), train_index, copies, seed)
    plan = plan_cases(int(per.sum()), dict(config.activation), seed) if config.activation else None
    cases = iter(plan) if plan is not None else None
    taken = set(rels)
    tasks: list[_Task] = []
    boxes = df[BOX_COLUMNS].to_numpy(dtype=np.float64)
    for i, rel in enumerate(rels):
        names = tuple(_copy_name(rel, k) for k in range(1, per[i] + 1))
        clash = [n for n in names if n in taken]
        if clash:
            raise DataError(f"row {i + 2}: augmented copy name {clash[0]!r} is already an image of the "
                            "dataset", labels_path)
        taken.update(names)
        b = boxes[i]
        off = tuple(disabled_of(next(cases), channels) for _ in names) if cases is not None else ()
        tasks.append(_Task(i, rel, str(srcs[i]), (float(b[0]), float(b[1]), float(b[2]), float(b[3])),
                           names, i + 2, (int(info.image_size[0]), int(info.image_size[1])), off))

    with atomic_dir(out, overwrite=overwrite) as tmp:
        results = _run(tasks, str(tmp), pipeline, seed, workers, progress)
        frame = _labels_frame(df, rels, results)
        write_labels(tmp / LABELS, frame)
        counts = _counts(frame)
        extra = {k: v for k, v in info.extra.items() if k not in ("counts", "augment")}
        extra["counts"] = counts
        extra["augment"] = {"from": str(data), "seed": int(seed),
                            "copies": "auto" if copies is None else int(copies), **config.to_dict()}
        write_dataset_info(tmp, DatasetInfo(info.name, info.image_size, list(channels), extra))
    n_copies = int(per.sum())
    activation = {k: plan.count(k) for k in CASES} if plan is not None else None
    return {"data": str(data), "out": str(out), "originals": len(df), "copies": n_copies,
            "images": len(df) + n_copies, "counts": counts, "activation": activation, "seed": int(seed),
            "workers": int(workers), "lidar_encoding": enc, "seconds": round(time.perf_counter() - t0, 3)}


def _run(tasks: list[_Task], root: str, pipeline: Pipeline, seed: int, workers: int,
         progress: Progress | None) -> list[list[tuple[str, list[float], str]]]:
    bar: Progress = progress if progress is not None else (lambda it, total: iter(it))
    if not tasks or runs_in_process(min(workers, len(tasks))):
        return [_process(t, root, pipeline, seed) for t in bar(tasks, len(tasks))]
    size = max(1, min(32, len(tasks) // (workers * 4) or 1))
    chunks = [tasks[i:i + size] for i in range(0, len(tasks), size)]
    results: list[list[tuple[str, list[float], str]]] = []
    # fresh workers (one forked from here can inherit a lock another thread held), one BLAS thread each
    with worker_pool(min(workers, available_cores(), len(chunks)), start_method=FRESH, single_threaded=True) as pool:
        jobs = pool.map(_process_chunk, [(c, root, pipeline, seed) for c in chunks])
        for chunk_result in bar(jobs, len(chunks)):
            results.extend(chunk_result)
    return results


def _labels_frame(df: pd.DataFrame, rels: list[str],
                  results: list[list[tuple[str, list[float], str]]]) -> pd.DataFrame:
    base = df.copy()
    base["image"] = rels
    for col in ("source", "ops"):
        if col not in base.columns:
            base[col] = pd.Series([None] * len(base), dtype=object)
    records: list[dict[str, Any]] = []
    cols = list(base.columns)
    for i, row in enumerate(base.itertuples(index=False)):
        orig = dict(zip(cols, row, strict=True))
        records.append(orig)
        for name, box, ops in results[i]:
            copy = dict(orig)
            copy.update({"image": name, "xmin": box[0], "ymin": box[1], "xmax": box[2], "ymax": box[3],
                         "split": "train", "source": rels[i], "ops": ops})
            if not np.isfinite(box).all():  # a negative, or a zoom that left too little of the marker
                copy["objectness"] = 0
            records.append(copy)
    return pd.DataFrame.from_records(records, columns=cols)


def _counts(frame: pd.DataFrame) -> dict[str, int]:
    split = frame["split"]
    pos = int((frame["objectness"] == 1).sum())
    return {"images": len(frame), "positive": pos, "negative": len(frame) - pos,
            "train": int((split == "train").sum()), "val": int((split == "val").sum()),
            "test": int((split == "test").sum()),
            "augmented": int(frame["source"].notna().sum() if "source" in frame else 0)}
