"""`artuga pipeline` and `artuga report`: the whole toolkit in one resumable run."""

from __future__ import annotations

from inspect import cleandoc
from pathlib import Path

import typer
from artuga.core.console import emit_json, info, is_quiet
from artuga.core.errors import UsageError
from artuga.dialect import command_class
from artuga.options import (
    Executor,
    executor_option,
    json_option,
    overwrite_option,
    ray_address_option,
    seed_option,
    workers_option,
)

RENAMED = {"--force": "--overwrite"}

EXAMPLES = """
Examples:

  artuga pipeline --out demo                      # synthetic data end to end -> demo/report.html

  artuga pipeline configs/paper.yaml --out paper  # the paper's recipe (914 frames, 7.5x augmentation)

  artuga pipeline --out demo --frames 100 --epochs 2 --only synth,fuse

  artuga pipeline --out quick --frames 40 --epochs 1 --lander-trials 20 --perception-trials 0

  artuga report demo
"""

REPORT_EXAMPLES = """
Examples:

  artuga report demo

  artuga report --out demo --json
"""


def _given(ctx: typer.Context, name: str, value: str) -> str | None:
    """``value`` when the option was on the command line, None when it is its default (the config's applies)."""
    import click

    return value if ctx.get_parameter_source(name) is click.core.ParameterSource.COMMANDLINE else None


def pipeline(
    ctx: typer.Context,
    config: Path | None = typer.Argument(None, metavar="CONFIG", help="YAML file setting any of the pipeline "
                                         "knobs (docs/pipeline.md#config)."),
    out: Path = typer.Option(Path("pipeline"), "--out", help="Folder for every stage's outputs."),
    frames: int | None = typer.Option(None, "--frames", min=1, help="Number of frames to simulate: the training "
                                      "capture's (default 300, or the config's)."),
    test_frames: int | None = typer.Option(None, "--test-frames", min=1, help="Frames of the held-out capture "
                                           "(default 100, or the config's)."),
    epochs: int | None = typer.Option(None, "--epochs", min=1, help="Epochs (default: 15, or the config's)."),
    lander_episodes: int | None = typer.Option(None, "--lander-episodes", min=1,
                                               help="Most episodes of the lander's training (default 600; its "
                                                    "stopping rule usually ends it sooner)."),
    lander_trials: int | None = typer.Option(None, "--lander-trials", min=1,
                                             help="Flights of each lander simulation, without and with wind "
                                                  "(default 1000)."),
    perception_trials: int | None = typer.Option(None, "--perception-trials", min=0,
                                                 help="Flights with rendering, fusion and the trained ViTAL in "
                                                      "the loop (default 20; 0 skips the stage)."),
    condition_trials: int | None = typer.Option(None, "--condition-trials", min=0,
                                                help="Flights per condition of land_conditions: the detector "
                                                     "in the loop under each sensor-failure and weather row "
                                                     "(default 1; 0 skips the stage, as --perception-trials 0 "
                                                     "does)."),
    conditions: str | None = typer.Option(None, "--conditions", metavar="ROWS",
                                          help="Closed-loop rows: ablation, weather, all (with Night) or "
                                               "row names, comma-separated. Those land_conditions flies "
                                               "(default all)."),
    seed: int | None = seed_option(None, help="Random seed: of every stage; not given: the config's, else 0."),
    workers: int | None = workers_option(help="Worker processes (output does not depend on it). Of synth, fuse "
                                         "and augment."),
    executor: Executor = executor_option(),
    ray_address: str | None = ray_address_option(),
    only: str | None = typer.Option(None, "--only", metavar="STAGES", help="Comma-separated stages to run "
                                    "(others are kept as they are)."),
    overwrite: bool = overwrite_option("Finished stages are kept without it; with it they are redone (with "
                                       "--only: the selected ones), replacing their outputs."),
    as_json: bool = json_option("The result is the stages' status (as OUT/pipeline.json) and the "
                                 "report's path."),
) -> None:
    """Run synth -> fuse -> split -> augment -> train -> eval (+ablation, weather) -> export -> land -> report.

    Resumable: finished stages are kept on a rerun; an interrupted one is resumed (fuse, train) or redone;
    a stage whose settings changed or whose outputs are missing is redone, and so is every stage after it
    that reads its outputs. One run at a time per --out: a second is refused while the first runs.
    """
    from artuga.pipeline import PipelineConfig, run_pipeline

    if conditions is not None:
        from artuga.model.lander.conditions import condition_group

        try:
            condition_group(conditions)
        except ValueError as exc:
            raise UsageError(f"--conditions: {exc}") from exc

    cfg = PipelineConfig.from_yaml(config) if config is not None else PipelineConfig()
    for key, value in (("frames", frames), ("test_frames", test_frames), ("epochs", epochs), ("seed", seed),
                       ("workers", workers), ("executor", _given(ctx, "executor", executor.value)),
                       ("ray_address", ray_address), ("lander_episodes", lander_episodes),
                       ("lander_trials", lander_trials),
                       ("lander_perception_trials", perception_trials),
                       ("lander_condition_trials", condition_trials), ("lander_conditions", conditions)):
        if value is not None:
            setattr(cfg, key, value)
    stages = [s.strip() for s in only.split(",")] if only else None
    status = run_pipeline(cfg, out, only=stages, overwrite=overwrite, quiet=is_quiet(), log=info)
    if as_json:
        emit_json(status)
    else:
        for s in status["stages"]:
            secs = f"{s['seconds']:.1f} s" if "seconds" in s else ""
            info(f"  {s['stage']:<11} {s['status']:<30} {secs}")
        info(f"report: {status['report']}")


def report(
    folder: Path | None = typer.Argument(None, metavar="DIR", help="A pipeline output folder (or --out)."),
    out: Path | None = typer.Option(None, "--out", help="The pipeline output folder whose report.html to "
                                    "rebuild (the same as DIR)."),
    as_json: bool = json_option("The result is what it wrote: report (the page's path) and bytes."),
) -> None:
    """Rebuild DIR/report.html from a pipeline's outputs (DIR: the positional folder or --out)."""
    from artuga.report import write_report

    if folder is not None and out is not None and folder != out:
        raise UsageError(f"give the folder once: DIR ({folder}) or --out ({out})")
    target = out if out is not None else folder
    if target is None:
        raise UsageError("give the pipeline folder: artuga report DIR, or --out DIR")
    page = write_report(target)
    info(f"report: {page}")
    if as_json:
        emit_json({"report": str(page), "bytes": page.stat().st_size})


def register(app: typer.Typer) -> None:
    app.command("pipeline", cls=command_class(RENAMED),
                help=cleandoc(pipeline.__doc__ or "") + "\n\n" + EXAMPLES)(pipeline)
    app.command("report", cls=command_class(), help=cleandoc(report.__doc__ or "") + "\n\n" + REPORT_EXAMPLES)(report)
