"""The pipeline's stage table: the artuga command line each stage runs, what it writes, what it reads.

A stage is one :class:`Stage` entry of :func:`stage_table`, in dependency order. Its command line is
built from the pipeline's configuration (an ``artuga.pipeline.PipelineConfig``, called ``c``
below) and the output folder; it uses today's option spellings (docs/cli.md), so no stage
prints a deprecation line.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Stage:
    """One step: the artuga command line it runs, what it writes under OUT and which stages it reads."""

    name: str
    command: str  # top-level artuga command it needs
    argv: Callable[[Any, Path], list[str]]  # (PipelineConfig, OUT) -> the command line after `artuga`
    outputs: tuple[str, ...] = ()  # paths under OUT it writes: checked on a rerun, removed before a redo
    needs: tuple[str, ...] = ()  # stages whose outputs it reads
    enabled: Callable[[Any], bool] = lambda cfg: True
    resume: Callable[[Path], list[str] | None] | None = None  # extra argv that continues it, None: cannot


def _opt(flag: str, value: object) -> list[str]:
    return [] if value is None else [flag, str(value)]


def _executor(c: Any) -> list[str]:
    """``--executor ray [--ray-address ADDR]`` for the stages with ``--workers``; nothing for local."""
    return [] if c.executor == "local" else ["--executor", c.executor, *_opt("--ray-address", c.ray_address)]


def _resume_train(out: Path) -> list[str] | None:
    return ["--resume"] if (out / "run" / "last.pt").is_file() else None


def stage_table() -> list[Stage]:
    """Every stage, in the order they run (each after the stages it reads)."""
    def best(o: Path) -> str:
        return str(o / "run" / "best.pt")

    def test_eval(folder: str, *flags: str) -> Callable[[Any, Path], list[str]]:
        return lambda c, o: ["eval", "--model", best(o), "--data", str(o / "dataset_test"), "--split", "all",
                             *flags, "--out", str(o / folder)]

    return [
        Stage("synth", "synth", lambda c, o: ["synth", "--out", str(o / "capture"), "--frames", str(c.frames),
                                              "--seed", str(c.seed), *_opt("--workers", c.workers), *_executor(c),
                                              "--overwrite", "--preview", str(o / "figures" / "synth_preview.png")],
              outputs=("capture", "figures/synth_preview.png")),
        Stage("synth_test", "synth", lambda c, o: ["synth", "--out", str(o / "capture_test"), "--frames",
                                                   str(c.test_frames), "--seed", str(c.seed + 1000),
                                                   *_opt("--workers", c.workers), *_executor(c), "--overwrite"],
              outputs=("capture_test",)),
        Stage("fuse", "fuse", lambda c, o: ["fuse", "--capture", str(o / "capture"), "--out", str(o / "dataset"),
                                            "--image-size", str(c.size), *_opt("--workers", c.workers), *_executor(c),
                                            "--preview", str(o / "figures" / "fuse_preview.png")],
              outputs=("dataset", "figures/fuse_preview.png"), needs=("synth",), resume=lambda o: []),
        Stage("fuse_test", "fuse", lambda c, o: ["fuse", "--capture", str(o / "capture_test"), "--out",
                                                 str(o / "dataset_test"), "--image-size", str(c.size),
                                                 *_opt("--workers", c.workers), *_executor(c)],
              outputs=("dataset_test",), needs=("synth_test",), resume=lambda o: []),
        Stage("split", "split", lambda c, o: ["split", "--data", str(o / "dataset"), "--seed", str(c.seed)],
              needs=("fuse",)),
        Stage("augment", "augment", lambda c, o: ["augment", "--data", str(o / "dataset"), "--out",
                                                  str(o / "dataset_aug"), *_opt("--copies", c.copies), "--seed",
                                                  str(c.seed), *_opt("--workers", c.workers), *_executor(c),
                                                  "--overwrite", "--preview",
                                                  str(o / "figures" / "augment_preview.png")],
              outputs=("dataset_aug", "figures/augment_preview.png"), needs=("split",)),
        Stage("train", "train", lambda c, o: ["train", "--data", str(o / "dataset_aug"), "--preset", c.preset,
                                              *_opt("--epochs", c.epochs), "--patience", str(c.patience), "--out",
                                              str(o / "run"), "--seed", str(c.seed)],
              outputs=("run",), needs=("augment",), resume=_resume_train),
        Stage("eval", "eval", test_eval("eval"),
              outputs=("eval",), needs=("train", "fuse_test")),
        Stage("ablation", "eval", test_eval("eval_ablation", "--ablation"),
              outputs=("eval_ablation",), needs=("train", "fuse_test"), enabled=lambda c: c.ablation),
        Stage("weather", "eval", test_eval("eval_weather", "--weather"),
              outputs=("eval_weather",), needs=("train", "fuse_test"), enabled=lambda c: c.weather),
        Stage("export", "export", lambda c, o: ["export", "--model", best(o), "--out", str(o / "vital.onnx")],
              outputs=("vital.onnx",), needs=("train",)),
        Stage("lander", "land", lambda c, o: ["land", "train", "--out", str(o / "lander.pt"), "--episodes",
                                              str(c.lander_episodes), "--seed", str(c.seed)],
              outputs=("lander.pt", "lander_episodes.csv", "lander_return.png")),
        Stage("land_sim", "land", lambda c, o: ["land", "sim", "--policy", str(o / "lander.pt"), "--trials",
                                                str(c.lander_trials), "--seed", str(c.seed), "--out",
                                                str(o / "land_sim"), "--overwrite"],
              outputs=("land_sim",), needs=("lander",)),
        Stage("land_sim_wind", "land", lambda c, o: ["land", "sim", "--policy", str(o / "lander.pt"), "--trials",
                                                     str(c.lander_trials), "--wind", "4", "--seed", str(c.seed),
                                                     "--out", str(o / "land_sim_wind"), "--overwrite"],
              outputs=("land_sim_wind",), needs=("lander",)),
        Stage("land_perception", "land", lambda c, o: ["land", "sim", "--policy", str(o / "lander.pt"), "--detector",
                                                       best(o), "--trials", str(c.lander_perception_trials),
                                                       "--seed", str(c.seed), "--out", str(o / "land_perception"),
                                                       "--overwrite"],
              outputs=("land_perception",), needs=("lander", "train"),
              enabled=lambda c: c.lander_perception_trials > 0),
        Stage("land_conditions", "land", lambda c, o: ["land", "sim", "--policy", str(o / "lander.pt"),
                                                       "--detector", best(o), "--conditions", c.lander_conditions,
                                                       "--trials", str(c.lander_condition_trials), "--seed",
                                                       str(c.seed), "--out", str(o / "land_conditions"),
                                                       "--overwrite"],
              outputs=("land_conditions",), needs=("lander", "train"),
              enabled=lambda c: c.lander_perception_trials > 0 and c.lander_condition_trials > 0),
    ]


STAGE_NAMES = [s.name for s in stage_table()]
