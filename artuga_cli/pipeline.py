"""`artuga pipeline`: run every stage of the toolkit in order, resumably, ending in report.html.

Each stage is an ordinary artuga command line, run in its own process. A stage that has
finished writes ``OUT/.pipeline/<stage>.json`` (atomically, after its outputs are in
place), so a rerun skips it; a stage that was interrupted has no marker and is
redone from scratch (its outputs are replaced). Stages whose command this version
of artuga does not have are reported as skipped.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml
from artuga.core.errors import DataError, UsageError
from artuga.core.io import write_text_atomic

MARKERS = ".pipeline"


@dataclass
class PipelineConfig:
    """Knobs of the default pipeline; a YAML file may set any of them."""

    frames: int = 300
    test_frames: int = 100
    seed: int = 0
    workers: int = 2
    size: int = 160
    copies: int | None = 3  # None: augment's default (the paper's 7.5x growth)
    preset: str = "tiny"
    epochs: int | None = 15  # None: train's default for the preset
    patience: int = 30
    ablation: bool = True
    weather: bool = True
    lander_episodes: int = 600
    extra: dict[str, list[str]] = field(default_factory=dict)  # stage -> extra CLI arguments

    @classmethod
    def from_yaml(cls, path: Path) -> PipelineConfig:
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        except FileNotFoundError as exc:
            raise DataError("config file not found", path) from exc
        except (OSError, yaml.YAMLError) as exc:
            raise DataError(f"cannot read config ({str(exc).splitlines()[0]})", path) from exc
        if not isinstance(data, dict):
            raise DataError("config must be a mapping of option: value", path)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise DataError(f"unknown config keys {unknown} (known: {sorted(known)})", path)
        return cls(**data)


@dataclass(frozen=True)
class Stage:
    name: str
    command: str  # top-level artuga command it needs
    argv: Callable[[PipelineConfig, Path], list[str]]
    enabled: Callable[[PipelineConfig], bool] = lambda cfg: True
    needs_option: str | None = None  # an option the command must have (feature detection)


def _opt(flag: str, value: object) -> list[str]:
    return [] if value is None else [flag, str(value)]


def _stages() -> list[Stage]:
    def best(out: Path) -> str:
        return str(out / "run" / "best.pt")

    return [
        Stage("synth", "synth", lambda c, o: ["synth", "--out", str(o / "capture"), "--frames", str(c.frames),
                                              "--seed", str(c.seed), "--workers", str(c.workers), "--overwrite",
                                              "--preview", str(o / "figures" / "synth_preview.png")]),
        Stage("synth_test", "synth", lambda c, o: ["synth", "--out", str(o / "capture_test"), "--frames",
                                                   str(c.test_frames), "--seed", str(c.seed + 1000), "--workers",
                                                   str(c.workers), "--overwrite"]),
        Stage("fuse", "fuse", lambda c, o: ["fuse", "--capture", str(o / "capture"), "--out", str(o / "dataset"),
                                            "--size", str(c.size), "--workers", str(c.workers), "--preview",
                                            str(o / "figures" / "fuse_preview.png")]),
        Stage("fuse_test", "fuse", lambda c, o: ["fuse", "--capture", str(o / "capture_test"), "--out",
                                                 str(o / "dataset_test"), "--size", str(c.size), "--workers",
                                                 str(c.workers)]),
        Stage("split", "split", lambda c, o: ["split", "--data", str(o / "dataset"), "--seed", str(c.seed)]),
        Stage("augment", "augment", lambda c, o: ["augment", "--data", str(o / "dataset"), "--out",
                                                  str(o / "dataset_aug"), *_opt("--copies", c.copies), "--seed",
                                                  str(c.seed), "--workers", str(c.workers), "--overwrite",
                                                  "--preview", str(o / "figures" / "augment_preview.png")]),
        Stage("train", "train", lambda c, o: ["train", "--data", str(o / "dataset_aug"), "--preset", c.preset,
                                              *_opt("--epochs", c.epochs), "--patience", str(c.patience), "--out",
                                              str(o / "run"), "--seed", str(c.seed)]),
        Stage("eval", "eval", lambda c, o: ["eval", "--model", best(o), "--data", str(o / "dataset_test"),
                                            "--split", "all", "--out", str(o / "eval")],
              needs_option="model"),
        Stage("ablation", "eval", lambda c, o: ["eval", "--model", best(o), "--data", str(o / "dataset_test"),
                                                "--split", "all", "--ablation", "--out", str(o / "eval_ablation")],
              enabled=lambda c: c.ablation, needs_option="ablation"),
        Stage("weather", "eval", lambda c, o: ["eval", "--model", best(o), "--data", str(o / "dataset_test"),
                                               "--split", "all", "--weather", "--out", str(o / "eval_weather")],
              enabled=lambda c: c.weather, needs_option="weather"),
        Stage("export", "export", lambda c, o: ["export", "--model", best(o), "--onnx", str(o / "vital.onnx")]),
        Stage("lander", "land", lambda c, o: ["land", "train", "--out", str(o / "lander.pt"), "--episodes",
                                              str(c.lander_episodes), "--seed", str(c.seed)]),
        Stage("land_sim", "land", lambda c, o: ["land", "sim", "--policy", str(o / "lander.pt"), "--out",
                                                str(o / "land_sim.json")]),
    ]


STAGE_NAMES = [s.name for s in _stages()]


def _available(stage: Stage) -> bool:
    import typer
    from artuga.app import app

    group = typer.main.get_command(app)
    cmd = getattr(group, "commands", {}).get(stage.command)
    if cmd is None:
        return False
    if stage.needs_option is None:
        return True
    return any(p.name == stage.needs_option for p in cmd.params)


def run_pipeline(cfg: PipelineConfig, out: Path, only: list[str] | None = None, force: bool = False,
                 quiet: bool = False, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the stages in order; return the status of each (also written to OUT/pipeline.json)."""
    if only:
        bad = sorted(set(only) - set(STAGE_NAMES))
        if bad:
            raise UsageError(f"--only: unknown stages {bad} (stages: {', '.join(STAGE_NAMES)})")
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    markers = out / MARKERS
    markers.mkdir(exist_ok=True)
    status: dict[str, Any] = {"config": asdict(cfg), "stages": []}
    for stage in _stages():
        entry: dict[str, Any] = {"stage": stage.name, "command": stage.command}
        marker = markers / f"{stage.name}.json"
        if only and stage.name not in only:
            entry["status"] = "not selected"
        elif not stage.enabled(cfg):
            entry["status"] = "disabled"
        elif not _available(stage):
            entry["status"] = "not available in this version"
        elif marker.exists() and not force:
            entry.update(json.loads(marker.read_text()))
            entry["status"] = "done (kept)"
        else:
            argv = stage.argv(cfg, out) + cfg.extra.get(stage.name, [])
            log(f"[pipeline] {stage.name}: artuga {' '.join(argv)}")
            t0 = time.perf_counter()
            code = _run_stage(argv + (["--quiet"] if quiet else []))
            entry.update({"argv": argv, "seconds": round(time.perf_counter() - t0, 2), "exit_code": code})
            if code != 0:
                entry["status"] = "failed"
                status["stages"].append(entry)
                _write_status(out, status)
                raise _StageFailed(stage.name, code)
            entry["status"] = "done"
            write_text_atomic(marker, json.dumps({k: entry[k] for k in ("argv", "seconds", "exit_code")}))
        status["stages"].append(entry)
        _write_status(out, status)
    return status


def _run_stage(argv: list[str]) -> int:
    """Run one artuga command line in a fresh process and return its exit code.

    Each stage gets its own interpreter, as on a user's command line: worker pools that fork
    (fuse, augment) never inherit another stage's threads, and a crash stays in its stage. The
    stage's stdout and stderr are relayed to our stderr, so `pipeline --json` keeps stdout clean.
    """
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "artuga", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, bufsize=1)
    assert proc.stdout is not None
    for line in proc.stdout:
        sys.stderr.write(line)
    return proc.wait()


class _StageFailed(DataError):
    def __init__(self, stage: str, code: int) -> None:
        super().__init__(f"stage {stage!r} failed (exit {code}); fix it and rerun: finished stages are kept")
        self.exit_code = code


def _write_status(out: Path, status: dict[str, Any]) -> None:
    write_text_atomic(out / "pipeline.json", json.dumps(status, indent=2))
