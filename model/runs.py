"""Run folders: runs/train/exp, exp2, ... for `artuga train`, runs/eval/... for `artuga eval`.

Only pathlib: the command line imports the default roots from here without loading torch.
"""

from __future__ import annotations

from pathlib import Path

from artuga.core.errors import DataError, OutputError, UsageError
from artuga.core.io import check_output_dir

TRAIN_ROOT = Path("runs/train")
EVAL_ROOT = Path("runs/eval")


def next_run_dir(root: Path, stem: str = "exp") -> Path:
    """root/exp, exp2, exp3, ... : the first name that does not exist yet."""
    i = 1
    while True:
        cand = root / (stem if i == 1 else f"{stem}{i}")
        if not cand.exists():
            return cand
        i += 1


def latest_run_dir(root: Path) -> Path | None:
    """The most recently modified run under ``root`` that has a last.pt."""
    if not root.is_dir():
        return None
    runs = [p for p in root.iterdir() if (p / "last.pt").is_file()]
    return max(runs, key=lambda p: (p / "last.pt").stat().st_mtime) if runs else None


def latest_checkpoint(root: Path = TRAIN_ROOT) -> Path:
    """best.pt (else last.pt) of the most recent run under ``root``; UsageError when there is none."""
    run = latest_run_dir(root)
    if run is None:
        raise UsageError(f"no --model given and no run with a checkpoint under {root} (train one with "
                         "`artuga train`, or give --model CKPT)")
    return run / "best.pt" if (run / "best.pt").is_file() else run / "last.pt"


def train_run_dir(out: Path | None, resume: bool, root: Path = TRAIN_ROOT) -> Path:
    """The run folder of `artuga train`.

    resume: ``out`` (else the latest run under ``root``), which must hold a last.pt;
    otherwise ``out`` (missing or empty) or the next free name under ``root``.
    """
    if resume:
        if out is not None:
            run = out
        else:
            found = latest_run_dir(root)
            if found is None:
                raise DataError("nothing to resume: no run with a last.pt here (give --out RUNDIR)", root)
            run = found
        if not (run / "last.pt").is_file():
            raise DataError("nothing to resume: last.pt not found", run / "last.pt")
        return run
    if out is not None:
        check_output_dir(out)
        if out.is_dir() and not _unfinished_first_epoch(out):
            raise OutputError("run folder is not empty (use --resume to continue it, or another --out)", out)
        return out
    return next_run_dir(root)


RUN_FILES = ("best.pt", "results.csv", "results.png")  # what an epoch writes before last.pt


def _unfinished_first_epoch(run: Path) -> bool:
    """True when ``run`` is empty or holds only what a run killed in its first epoch leaves
    (no last.pt: nothing to resume, so training starts over)."""
    return all(p.name in RUN_FILES or p.name.startswith(".") and ".partial" in p.name for p in run.iterdir())
