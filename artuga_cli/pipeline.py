"""`artuga pipeline`: run every stage of the toolkit in order, resumably, ending in report.html.

Each stage is an ordinary artuga command line, run in its own process (forked from the pipeline
after the heavy imports: artuga_cli.stage_process), which dies with the pipeline (kill -9
included). Before a stage runs, ``OUT/.pipeline/<stage>.started.json``
records its settings (its command line, with the output folder as ``{OUT}``, old option
spellings renamed and without ``--workers``, ``--executor``, ``--ray-address`` and ``--overwrite``,
which never change outputs);
when it has finished, ``<stage>.json`` does (written atomically, after its outputs are in
place). The stage table is artuga.pipeline_stages. On a rerun a stage is

- kept when its marker exists and records the same settings (``--overwrite`` redoes it anyway);
- resumed when it was interrupted with the same settings and its command can continue
  (fuse keeps the frames it fused, train continues last.pt with ``--resume``);
- otherwise redone from scratch: its outputs (``Stage.outputs``) are removed first.

A finished marker lists the files the stage wrote; one that lists a missing file is dropped.
Running a stage, or dropping its marker, removes the markers of every stage that reads its
outputs (``Stage.needs``, followed transitively), so that stage and those after it are redone,
also when they are not selected now (``--only``): a later run redoes them.

One run at a time per folder: it holds a flock on ``OUT/.pipeline/lock`` (artuga.core.locks),
shared with its stage processes, until report.html is written; a second run is refused.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml
from artuga.core.errors import DataError, UsageError
from artuga.core.io import PARTIAL_SUFFIX, check_output_dir, write_text_atomic
from artuga.core.locks import exclusive_lock
from artuga.core.workers import EXECUTORS
from artuga.dialect import rename_deprecated
from artuga.options import SEED_MAX
from artuga.pipeline_stages import STAGE_NAMES, Stage, stage_table
from artuga.report import write_report
from artuga.stage_process import preload, run_stage

MARKERS = ".pipeline"
LOCK = "lock"  # MARKERS/LOCK: held while a pipeline runs on the folder
OUT_TOKEN = "{OUT}"  # the output folder in recorded settings (the same run however --out is spelled)
# options that never change a stage's outputs (same seed, same bytes)
NO_EFFECT = ("--workers", "--executor", "--ray-address")
NO_EFFECT_FLAGS = ("--overwrite",)  # flags that never do (a redone stage's old outputs are removed first)

PRESETS = ("tiny", "paper", "auto")


@dataclass
class PipelineConfig:
    """Knobs of the default pipeline; a YAML file may set any of them (checked whole by ``validate``)."""

    frames: int = 300
    test_frames: int = 100
    seed: int = 0
    workers: int | None = None  # None: each command's default, the cores this process may use
    executor: str = "local"  # what runs the workers of synth, fuse and augment: local or ray (docs/scale.md)
    ray_address: str | None = None  # --executor ray's cluster (None: RAY_ADDRESS, else a local one per stage)
    size: int = 160
    copies: int | None = 3  # None: augment's default (the paper's 7.5x growth)
    preset: str = "tiny"
    epochs: int | None = 15  # None: train's default for the preset
    patience: int = 30
    ablation: bool = True
    weather: bool = True
    lander_episodes: int = 600  # at most; the stopping rule usually ends training much earlier
    lander_trials: int = 1000  # flights of each lander simulation (no wind; 4 m/s wind)
    lander_perception_trials: int = 20  # flights through rendering + fusion + the pipeline's ViTAL (0: off)
    lander_condition_trials: int = 1  # flights per condition of land_conditions (0: off; needs perception)
    lander_conditions: str = "all"  # land_conditions' rows: land sim --conditions (groups or row names)
    extra: dict[str, list[str]] = field(default_factory=dict)  # stage -> extra CLI arguments

    @classmethod
    def from_yaml(cls, path: Path) -> PipelineConfig:
        """Read and validate a config file; every problem is a DataError naming the file and the key."""
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        except FileNotFoundError as exc:
            raise DataError("config file not found", path) from exc
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise DataError(f"cannot read config ({str(exc).splitlines()[0]})", path) from exc
        if not isinstance(data, dict):
            raise DataError("config must be a mapping of option: value", path)
        known = {f.name for f in fields(cls)}
        unknown = sorted(str(k) for k in set(data) - known)
        if unknown:
            raise DataError(f"unknown config keys {unknown} (known: {sorted(known)})", path)
        cfg = cls(**data)
        cfg.validate(path)
        return cfg

    def validate(self, path: Path | None = None) -> None:
        """DataError naming ``path`` and the key for the first value of the wrong type or range."""
        def bad(key: str, want: str) -> DataError:
            return DataError(f"{key}: must be {want} (got {getattr(self, key)!r})", path)

        def integer(key: str, low: int, high: int | None = None, optional: bool = False) -> None:
            v = getattr(self, key)
            if v is None and optional:
                return
            want = f"an integer >= {low}" + (f" and <= {high}" if high is not None else "") + \
                (" or null" if optional else "")
            if isinstance(v, bool) or not isinstance(v, int) or v < low or (high is not None and v > high):
                raise bad(key, want)

        for key in ("frames", "test_frames", "patience", "lander_episodes", "lander_trials"):
            integer(key, 1)
        integer("lander_perception_trials", 0)
        integer("lander_condition_trials", 0)
        if not isinstance(self.lander_conditions, str):
            raise bad("lander_conditions", "a text: ablation, weather, all or row names, comma-separated")
        from artuga.model.lander.conditions import condition_group

        try:
            condition_group(self.lander_conditions)
        except ValueError as exc:
            raise DataError(f"lander_conditions: {exc}", path) from exc
        integer("seed", 0, SEED_MAX - 1000)  # the held-out capture uses seed + 1000
        integer("size", 16, 4096)
        integer("workers", 1, 256, optional=True)
        integer("copies", 0, optional=True)
        if self.executor not in EXECUTORS:
            raise bad("executor", " or ".join(EXECUTORS))
        if self.ray_address is not None and not isinstance(self.ray_address, str):
            raise bad("ray_address", "a host:port text or null")
        integer("epochs", 1, optional=True)
        if self.preset not in PRESETS:
            raise bad("preset", " or ".join(PRESETS))
        for key in ("ablation", "weather"):
            if not isinstance(getattr(self, key), bool):
                raise bad(key, "true or false")
        if not isinstance(self.extra, dict):
            raise bad("extra", "a mapping of stage: [arguments]")
        for stage, args in self.extra.items():
            if stage not in STAGE_NAMES:
                raise DataError(f"extra: unknown stage {stage!r} (stages: {', '.join(STAGE_NAMES)})", path)
            if not isinstance(args, list) or any(isinstance(a, bool) or not isinstance(a, str | int | float)
                                                 for a in args):
                raise DataError(f"extra.{stage}: must be a list of command-line arguments (got {args!r})", path)
            self.extra[stage] = [str(a) for a in args]


def _settings(stage: Stage, cfg: PipelineConfig) -> list[str]:
    """What a stage's marker records: its command line with OUT as ``{OUT}``, in :func:`canonical` form."""
    return canonical(stage.argv(cfg, Path(OUT_TOKEN)) + cfg.extra.get(stage.name, []))


def canonical(args: list[str]) -> list[str]:
    """An artuga command line as settings compare: each old option spelling of its command renamed
    (artuga.dialect: ``fuse --size`` is ``fuse --image-size``) and the options that change no
    output left out (``--workers W``, ``--overwrite``)."""
    args, _ = rename_deprecated(args, _renamed(args))
    kept: list[str] = []
    skip = False
    for arg in args:
        if skip:
            skip = False
        elif arg in NO_EFFECT:
            skip = True
        elif arg not in NO_EFFECT_FLAGS and not arg.startswith(tuple(f"{o}=" for o in NO_EFFECT)):
            kept.append(arg)
    return kept


def _renamed(args: list[str]) -> dict[str, str]:
    """Old -> new option spellings of the artuga command ``args`` runs (its command module's RENAMED)."""
    import importlib

    if not args or not args[0].isidentifier():  # a marker edited by hand: it matches nothing
        return {}
    try:
        table = getattr(importlib.import_module(f"artuga.commands.{args[0]}"), "RENAMED", {})
    except ModuleNotFoundError:
        return {}
    if any(isinstance(v, dict) for v in table.values()):  # one table per subcommand
        table = table.get(args[1], {}) if len(args) > 1 else {}
    return dict(table)


def _recorded(marker: dict[str, Any] | None) -> list[str] | None:
    """The settings a marker records, in :func:`canonical` form (None: none readable)."""
    settings = None if marker is None else marker.get("settings")
    if not isinstance(settings, list) or not all(isinstance(a, str) for a in settings):
        return None
    return canonical(settings)


def _argv(stage: Stage, cfg: PipelineConfig, out: Path) -> list[str]:
    return [a.replace(OUT_TOKEN, str(out)) for a in stage.argv(cfg, Path(OUT_TOKEN)) + cfg.extra.get(stage.name, [])]


def _downstream(stages: list[Stage], name: str) -> list[str]:
    """Stages that read ``name``'s outputs, directly or through others."""
    found: list[str] = []
    frontier = {name}
    for s in stages:  # the list is in dependency order
        if frontier & set(s.needs):
            found.append(s.name)
            frontier.add(s.name)
    return found


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _remove_outputs(out: Path, stage: Stage) -> None:
    for rel in stage.outputs:
        p = out / rel
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()


def output_files(out: Path, stage: Stage) -> list[str]:
    """``stage``'s outputs that exist and the files under them, POSIX paths under OUT (not ``*.partial*``)."""
    found = [rel for rel in stage.outputs if (out / rel).exists()]
    files = (q.relative_to(out).as_posix() for rel in found if (out / rel).is_dir() for q in (out / rel).rglob("*")
             if q.is_file())
    return found + sorted(f for f in files if PARTIAL_SUFFIX not in f)


def missing_outputs(out: Path, stage: Stage, done: dict[str, Any]) -> list[str]:
    """The files the finished marker ``done`` lists (or else ``stage.outputs``) that are gone."""
    listed = done.get("outputs")
    if not isinstance(listed, list) or not all(isinstance(rel, str) for rel in listed):
        listed = list(stage.outputs)
    return [rel for rel in listed if not (out / rel).exists()]


def _forget(markers: Path, stages: list[Stage], name: str) -> None:
    """Remove the markers of ``name`` and of every stage downstream: their outputs are stale."""
    for stale in [name, *_downstream(stages, name)]:
        for p in (markers / f"{stale}.json", markers / f"{stale}.started.json"):
            p.unlink(missing_ok=True)


def run_pipeline(cfg: PipelineConfig, out: Path, only: list[str] | None = None, overwrite: bool = False,
                 quiet: bool = False, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the stages, then write report.html, under OUT's lock; return their status (as OUT/pipeline.json).

    ``overwrite``: redo the selected stages that finished too (else they are kept).
    """
    if only:
        bad = sorted(set(only) - set(STAGE_NAMES))
        if bad:
            raise UsageError(f"--only: unknown stages {bad} (stages: {', '.join(STAGE_NAMES)})")
    cfg.validate()
    check_output_dir(out, beside=False)
    out.mkdir(parents=True, exist_ok=True)
    markers = out / MARKERS
    markers.mkdir(exist_ok=True)
    with exclusive_lock(markers / LOCK, out, "artuga pipeline") as lock:
        (out / "figures").mkdir(exist_ok=True)
        status = _run_stages(cfg, out, only, overwrite, quiet, log, lock)
        status["report"] = str(write_report(out))
    return status


def _run_stages(cfg: PipelineConfig, out: Path, only: list[str] | None, overwrite: bool, quiet: bool,
                log: Callable[[str], None], lock: int) -> dict[str, Any]:
    markers = out / MARKERS
    table = stage_table()
    status: dict[str, Any] = {"config": asdict(cfg), "stages": []}
    for stage in table:
        entry: dict[str, Any] = {"stage": stage.name, "command": stage.command}
        marker, started = markers / f"{stage.name}.json", markers / f"{stage.name}.started.json"
        settings = _settings(stage, cfg)
        done = _read_json(marker)
        missing = missing_outputs(out, stage, done) if done is not None and stage.enabled(cfg) else []
        if missing:
            _forget(markers, table, stage.name)
            done = None
            entry["missing"] = missing[:5]
            log(f"[pipeline] {stage.name}: outputs missing ({', '.join(missing[:3])}): not done, nor what reads them")
        if only and stage.name not in only:
            entry["status"] = "not selected"
        elif not stage.enabled(cfg):
            entry["status"] = "disabled"
        elif done is not None and _recorded(done) == settings and not overwrite:
            entry.update({k: done[k] for k in ("argv", "seconds", "exit_code") if k in done})
            entry["status"] = "done (kept)"
        else:
            argv = _argv(stage, cfg, out)
            before = _read_json(started)
            extra = None
            if not overwrite and done is None and stage.resume is not None and _recorded(before) == settings:
                extra = stage.resume(out)
            _forget(markers, table, stage.name)  # its outputs and those after it are stale from now on
            if extra is None:
                _remove_outputs(out, stage)
            else:
                argv = argv + extra
            write_text_atomic(started, json.dumps({"settings": settings}))
            log(f"[pipeline] {stage.name}{' (resumed)' if extra is not None else ''}: artuga {' '.join(argv)}")
            preload(stage.command)  # the heavy imports the stage needs, once (artuga_cli.stage_process)
            t0 = time.perf_counter()
            code = run_stage(argv + (["--quiet"] if quiet else []), lock)
            entry.update({"argv": argv, "seconds": round(time.perf_counter() - t0, 2), "exit_code": code})
            if extra is not None:
                entry["resumed"] = True
            if code != 0:
                entry["status"] = "failed"
                status["stages"].append(entry)
                _write_status(out, status)
                raise _StageFailed(stage.name, code)
            entry["status"] = "done"
            write_text_atomic(marker, json.dumps({"argv": argv, "settings": settings, "seconds": entry["seconds"],
                                                  "exit_code": code, "outputs": output_files(out, stage)}))
            started.unlink(missing_ok=True)
        status["stages"].append(entry)
        _write_status(out, status)
    return status


class _StageFailed(DataError):
    def __init__(self, stage: str, code: int) -> None:
        super().__init__(f"stage {stage!r} failed (exit {code}); fix it and rerun: finished stages are kept")
        self.exit_code = code


def _write_status(out: Path, status: dict[str, Any]) -> None:
    write_text_atomic(out / "pipeline.json", json.dumps(status, indent=2))


