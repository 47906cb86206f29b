"""`artuga ingest --bags-from`: many independent recordings -> ONE capture (docs/ingest.md#a-fleet-of-recordings).

Each recording (a ROS 1 ``.bag``, a ROS 2 bag folder, a bare ``.db3`` / ``.mcap``) is ingested on
its own, as ``artuga ingest --bag`` would, in parallel through :func:`artuga.core.workers.worker_pool`
(local processes or Ray tasks: the executor in effect), each into a sub-capture inside the output's
temporary folder. The sub-captures are then merged, in the list's order:

- frame ``NNNNNN`` of recording ``R`` becomes frame ``R_NNNNNN`` (``R``: the recording's file or
  folder name without its suffix, characters outside ``A-Z a-z 0-9 . _ -`` replaced by ``_``);
- frames.csv, left_out.csv (with a leading ``recording`` column) and recordings.csv (one row per
  recording: its bag, frames, visual messages left out) cover every recording;
- calibration.yaml is the recordings' one calibration (every recording must give the same one, or
  ``--calibration`` names it); capture.yaml lists the recordings and what each left out.

The capture appears complete or not at all (core/io.atomic_dir), as a single-recording ingest does.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from artuga.core.errors import DataError, UsageError
from artuga.core.io import atomic_dir, prepare_output_dir
from artuga.ingest.bags import ROS2_SUFFIXES
from artuga.ingest.capture_io import CALIBRATION, CAPTURE_META, FRAME_COLUMNS, FRAMES, LEFT_OUT
from artuga.ingest.options import IngestOptions

RECORDINGS = "recordings.csv"  # fleet captures only: one row per recording
SUBS = ".recordings"  # inside the output's temporary folder: one sub-capture per recording
MODALITIES = (("visual", ".png"), ("thermal", ".png"), ("lidar", ".pcd"))


def is_recording(path: Path) -> bool:
    """A ROS 1 .bag file, a bare ROS 2 .db3 / .mcap file, or a ROS 2 bag folder (with metadata.yaml)."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix in (".bag", *ROS2_SUFFIXES)


def read_recordings(source: Path) -> list[Path]:
    """The recordings of ``--bags-from``: a folder's recordings (sorted by name), or a text file's
    lines (one path a line, relative to the file; blank lines and lines starting with # skipped).
    Errors name the file (and line) or folder."""
    source = Path(source)
    if source.is_dir():
        found = sorted(p for p in source.iterdir() if not p.name.startswith(".") and is_recording(p))
        if not found:
            raise DataError("no recording in this folder (.bag, .db3, .mcap or a ROS 2 bag folder)", source)
        return found
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError("recording list not found", source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read the recording list ({exc})", source) from None
    paths: list[Path] = []
    for n, line in enumerate(text.splitlines(), start=1):
        entry = line.strip()
        if not entry or entry.startswith("#"):
            continue
        path = Path(entry) if Path(entry).is_absolute() else source.parent / entry
        if not path.exists():
            raise DataError(f"line {n}: recording {entry} not found", source)
        paths.append(path)
    if not paths:
        raise DataError("the recording list names no recording", source)
    return paths


def recording_name(path: Path) -> str:
    """The frame-name prefix of a recording: its name without suffix, file-name safe."""
    stem = path.name if path.is_dir() else path.stem
    return re.sub(r"[^A-Za-z0-9._-]", "_", stem) or "recording"


def recording_names(paths: list[Path], source: Path) -> list[str]:
    """One prefix per recording; two recordings with the same one are a DataError naming ``source``."""
    names = [recording_name(p) for p in paths]
    seen: dict[str, Path] = {}
    for name, path in zip(names, paths, strict=True):
        if name in seen:
            raise DataError(f"recordings {seen[name]} and {path} would both name their frames {name}_NNNNNN "
                            "(rename one)", source)
        seen[name] = path
    return names


def _ingest_one(job: tuple[str, str, str, IngestOptions]) -> dict[str, Any]:
    """Ingest one recording into its sub-capture (in a worker); return its summary."""
    from artuga.ingest.convert import ingest

    _, bag, sub, options = job
    return ingest([Path(bag)], Path(sub), options, workers=1)


def _run(jobs: list[tuple[str, str, str, IngestOptions]], workers: int,
         bar: Callable[[Iterable[Any], int], Iterable[Any]]) -> list[dict[str, Any]]:
    from artuga.core.workers import FRESH, runs_in_process, worker_pool

    if not jobs or runs_in_process(min(workers, len(jobs))):
        return [_ingest_one(j) for j in bar(jobs, len(jobs))]

    with worker_pool(min(workers, len(jobs)), start_method=FRESH, single_threaded=True) as pool:
        return list(bar(pool.map(_ingest_one, jobs), len(jobs)))


def _merge(tmp: Path, names: list[str], paths: list[Path], summaries: list[dict[str, Any]]) -> dict[str, Any]:
    """Move every sub-capture's files into ``tmp`` under their fleet names; write the tables."""
    frames = [",".join(FRAME_COLUMNS)]
    left_out: list[str] = []
    recordings = ["recording,bag,frames,left_out,first_frame"]
    calib_text = None
    for name, path, summary in zip(names, paths, summaries, strict=True):
        sub = tmp / SUBS / name
        text = (sub / CALIBRATION).read_text(encoding="utf-8")
        if calib_text is None:
            calib_text, first = text, path
        elif text != calib_text:
            raise DataError(f"its calibration differs from {first}'s: one capture has one rig (ingest it on "
                            "its own, or give --calibration)", path)
        rows = (sub / FRAMES).read_text(encoding="utf-8").splitlines()[1:]
        for row in rows:
            frame, rest = row.split(",", 1)
            for modality, suffix in MODALITIES:
                (sub / modality / f"{frame}{suffix}").rename(tmp / modality / f"{name}_{frame}{suffix}")
            frames.append(f"{name}_{frame},{rest}")
        lines = (sub / LEFT_OUT).read_text(encoding="utf-8").splitlines()
        header = lines[0]
        left_out.extend(f"{name},{line}" for line in lines[1:])
        first_frame = f"{name}_{rows[0].split(',', 1)[0]}" if rows else ""
        recordings.append(f"{name},{path},{len(rows)},{summary['left_out']},{first_frame}")
    (tmp / CALIBRATION).write_text(calib_text or "", encoding="utf-8")
    (tmp / FRAMES).write_text("\n".join(frames) + "\n", encoding="utf-8")
    (tmp / LEFT_OUT).write_text("\n".join([f"recording,{header}", *left_out]) + "\n", encoding="utf-8")
    (tmp / RECORDINGS).write_text("\n".join(recordings) + "\n", encoding="utf-8")
    return {"frames": len(frames) - 1, "left_out": len(left_out)}


def _recording_report(name: str, summary: dict[str, Any]) -> dict[str, Any]:
    keys = ("storage", "frames", "messages", "visual_in_window", "left_out", "left_out_reasons", "every_skipped",
            "unused", "skew_ms", "zero_stamps", "points_dropped", "warnings", "first_stamp", "last_stamp")
    return {"recording": name, "bag": summary["bags"][0], **{k: summary[k] for k in keys}}


def ingest_fleet(source: Path, out: Path, options: IngestOptions, workers: int = 1, overwrite: bool = False,
                 progress: Callable[[Iterable[Any], int, str], Iterable[Any]] | None = None) -> dict[str, Any]:
    """Ingest every recording of ``source`` (a list file or a folder) into the one capture ``out``;
    return the summary: the fleet's totals and ``recordings``, one report per recording."""
    import yaml

    options.check()
    if workers < 1:
        raise UsageError(f"--workers must be at least 1 (got {workers})")
    t0 = time.perf_counter()
    paths = read_recordings(source)
    names = recording_names(paths, source)
    prepare_output_dir(out, overwrite)  # before any recording is read

    def bar(items: Iterable[Any], total: int) -> Iterable[Any]:
        return items if progress is None else progress(items, total, "ingest: recordings")

    with atomic_dir(out, overwrite=overwrite) as tmp:
        for modality, _ in MODALITIES:
            (tmp / modality).mkdir()
        (tmp / SUBS).mkdir()
        jobs = [(name, str(path), str(tmp / SUBS / name), options) for name, path in zip(names, paths, strict=True)]
        summaries = _run(jobs, workers, bar)
        totals = _merge(tmp, names, paths, summaries)
        reports = [_recording_report(n, s) for n, s in zip(names, summaries, strict=True)]
        import shutil

        shutil.rmtree(tmp / SUBS)
        from artuga import __version__

        reasons: dict[str, int] = {}
        for s in summaries:
            for k, v in s["left_out_reasons"].items():
                reasons[k] = reasons.get(k, 0) + v
        meta = {"generator": "artuga ingest", "artuga_version": __version__, "bags_from": str(Path(source).resolve()),
                "recordings": [{**r, "bag": str(Path(r["bag"]).resolve())} for r in reports],
                "calibration": summaries[0]["calibration"], "options": options.to_dict(), "frames": totals["frames"],
                "left_out": totals["left_out"], "left_out_reasons": dict(sorted(reasons.items()))}
        (tmp / CAPTURE_META).write_text(yaml.safe_dump(meta, sort_keys=False), encoding="utf-8")
    seconds = time.perf_counter() - t0
    return {"out": str(out), "bags_from": str(source), "recordings": reports, "frames": totals["frames"],
            "left_out": totals["left_out"], "left_out_reasons": meta["left_out_reasons"],
            "calibration": summaries[0]["calibration"],
            "warnings": [f"{r['recording']}: {w}" for r in reports for w in r["warnings"]],
            "seconds": round(seconds, 3), "fps": round(totals["frames"] / seconds, 2) if seconds > 0 else None,
            "workers": int(workers)}
