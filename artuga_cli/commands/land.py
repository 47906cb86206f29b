"""`artuga land`: the DQN lander (docs/lander.md): train, fly in simulation, replay detections.

`artuga land replay --detections detections.csv --policy P --calibration C --out actions.csv`
replays recorded detections; `artuga land --replay detections.csv --policy P ...` is the same
replay, given as the group's own options (the group's callback runs it when no subcommand is
given), with the same options, files and output.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click
import typer
from artuga.commands.land_params import (
    _DQN,
    _ENV,
    _FLIGHT,
    _REPLAY,
    ACTIONS_HELP,
    CALIBRATION,
    CAMERA_NEEDED,
    CAMERA_SIZE,
    DETECTIONS_HELP,
    FOV,
    GRID_CHECK,
    MAX_GUST_RATIO,
    MAX_NOISE_M,
    MAX_WIND_MPS,
    POLICY_HELP,
    RECORD,
    REPLAY_BRIDGE,
    REPLAY_CONF,
    REPLAY_EXAMPLES,
    REPLAY_FILTER,
    REPLAY_JSON,
    REPLAY_LIVE,
    REPLAY_PORT,
    SIM_EXAMPLES,
    TRAIN_EXAMPLES,
    bridge_option,
    filter_option,
)
from artuga.commands.view import finish_flights, live_option, port_option, start_flights
from artuga.core.console import emit_json, info, progress
from artuga.core.errors import UsageError
from artuga.dialect import DialectGroup, command_class, rename_and_warn
from artuga.options import (
    conf_option,
    finite_option,
    json_option,
    overwrite_option,
    parse_image_size,
    seed_option,
    threads_option,
)

#: Old spellings (old -> new) per land command; `land --replay ...` takes those of `land replay`.
RENAMED = {
    "train": {"--resolution": "--grid-resolution"},
    "replay": {"--resolution": "--grid-resolution"},
}


class LandGroup(DialectGroup):
    """The land group: ``land --replay ...`` (no subcommand) takes land replay's old spellings, each with
    one warning line, and its --help lists them, as ``land replay`` does."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        replay = self.commands.get("replay")
        if replay is not None and replay.epilog:
            self.epilog = replay.epilog

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        if not args or args[0] not in self.commands:  # the group's own options: the --replay form
            args = rename_and_warn(ctx, args, RENAMED["replay"])
        return super().parse_args(ctx, args)


land_app = typer.Typer(
    cls=LandGroup,
    help="The DQN lander (paper §II-B): `land train` a policy on the grid, `land sim` fly it in continuous "
    "space with wind and sensor noise, `land replay` turn recorded detections into actions. "
    "`land --replay DETECTIONS` with the options below is `land replay --detections DETECTIONS`.\n\n"
    + REPLAY_EXAMPLES,
    invoke_without_command=True,
    context_settings={"help_option_names": ["-h", "--help"]},
)


@land_app.callback()
def land(
    ctx: typer.Context,
    replay: Path | None = typer.Option(None, "--replay", metavar="DETECTIONS", help=DETECTIONS_HELP),
    policy: Path | None = typer.Option(None, "--policy", help=POLICY_HELP),
    calibration: Path | None = CALIBRATION,
    image_size: str | None = CAMERA_SIZE,
    fov: float | None = FOV,
    out: Path | None = typer.Option(None, "--out", help=ACTIONS_HELP),
    conf: float = REPLAY_CONF,
    grid_resolution: float | None = GRID_CHECK,
    state_filter: bool = REPLAY_FILTER,
    bridge: int = REPLAY_BRIDGE,
    record: Path | None = RECORD,
    live: bool = REPLAY_LIVE,
    port: int = REPLAY_PORT,
    as_json: bool = REPLAY_JSON,
) -> None:
    """The DQN lander."""
    if ctx.invoked_subcommand is not None:
        if replay is not None:
            raise click.UsageError("--replay is used without a subcommand: artuga land --replay ...", ctx=ctx)
        return
    if replay is None:
        text = ctx.get_help()  # typer draws it itself (and returns "") where rich is installed
        if text:
            click.echo(text)
        raise typer.Exit(2)
    missing = [name for name, value in (("--policy", policy), ("--out", out)) if value is None]
    if calibration is None and (image_size is None or fov is None):
        missing.append(CAMERA_NEEDED)
    if missing:
        raise click.UsageError(f"--replay needs {', '.join(missing)}", ctx=ctx)
    run_replay(replay, policy, calibration, image_size, fov, out, conf,  # type: ignore[arg-type]
               grid_resolution, as_json, record, state_filter, bridge, live, port)


def replay_cmd(
    ctx: typer.Context,
    detections: Path = typer.Option(..., "--detections", help=DETECTIONS_HELP),
    policy: Path = typer.Option(..., "--policy", help=POLICY_HELP),
    calibration: Path | None = CALIBRATION,
    image_size: str | None = CAMERA_SIZE,
    fov: float | None = FOV,
    out: Path = typer.Option(..., "--out", help=ACTIONS_HELP),
    conf: float = REPLAY_CONF,
    grid_resolution: float | None = GRID_CHECK,
    state_filter: bool = REPLAY_FILTER,
    bridge: int = REPLAY_BRIDGE,
    record: Path | None = RECORD,
    live: bool = REPLAY_LIVE,
    port: int = REPLAY_PORT,
    as_json: bool = REPLAY_JSON,
) -> None:
    """Turn recorded detections into actions: the policy's, or the safe behaviour's without a confident one."""
    if calibration is None and (image_size is None or fov is None):
        raise click.UsageError(f"the camera is missing: {CAMERA_NEEDED}", ctx=ctx)
    run_replay(detections, policy, calibration, image_size, fov, out, conf, grid_resolution, as_json, record,
               state_filter, bridge, live, port)


def run_replay(detections: Path, policy: Path, calibration: Path | None, image_size: str | None,
               fov: float | None, out: Path, conf: float, grid_resolution: float | None, as_json: bool,
               record: Path | None, state_filter: bool, bridge: int, live: bool, port: int) -> None:
    """What `land replay` and `land --replay` do: write actions.csv and its figure, say so (and --json)."""
    import numpy as np
    from artuga.model.lander.tracker import FilterOptions
    from artuga.model.lander.workflow import replay_to_files

    if calibration is not None:
        from artuga.geometry.calibration import load_calibration

        cam = load_calibration(calibration).visual
        K, dist = np.asarray(cam.K, float), np.asarray(cam.dist, float)
        w, h = cam.width, cam.height
    else:
        w, h = parse_image_size(image_size)  # type: ignore[misc]
        f = (w / 2.0) / np.tan(np.radians(fov) / 2.0)  # type: ignore[arg-type]
        K, dist = np.array([[f, 0.0, w / 2.0 - 0.5], [0.0, f, h / 2.0 - 0.5], [0.0, 0.0, 1.0]]), None
    if record is not None or live:  # checked before anything is written
        from artuga.view.recorder import require_sdk

        require_sdk("--record and --live")
    filter_opts = FilterOptions(bridge=bridge) if state_filter else None
    summary = replay_to_files(policy, detections, K, dist, (w, h), out, conf, grid_resolution, filter_opts)
    summary.update(filter=state_filter, bridge=bridge)
    info(f"wrote {summary['out']} ({summary['frames']} frames: "
         + ", ".join(f"{v} {k}" for k, v in summary["modes"].items())
         + (f"; {summary['bridged']} predicted" if state_filter else "") + f") and {summary['figure']}")
    if record is not None or live:
        from artuga.commands.view import record_replay

        summary["record"] = record_replay(out, policy, record, detections, live, port)
    if as_json:
        emit_json(summary)


def train_cmd(
    out: Path = typer.Option(Path("lander.pt"), "--out", help="Policy file to write."),
    episodes: int = typer.Option(_DQN["episodes"], "--episodes", min=1, help="At most this many episodes."),
    grid_resolution: float = finite_option(_ENV["resolution"], "--grid-resolution", metavar="M",
                                           help="Grid resolution (m): 1, 0.5 or 0.25."),
    seed: int = seed_option(_DQN["seed"], help="Random seed: of initialisation, exploration and starts."),
    threads: int = threads_option("One thread is as fast for this small network on an idle machine and "
                                  "several times faster on a loaded one (measured).", default=_DQN["threads"]),
    as_json: bool = json_option("The summary: policy, episodes, total_steps, seconds, success rates."),
) -> None:
    """Train the DQN lander on the grid (paper Table V; stops on the min/mean net return of greedy episodes)."""
    from artuga.model.lander_options import RESOLUTIONS

    if grid_resolution not in RESOLUTIONS:
        raise UsageError(f"--grid-resolution must be one of {', '.join(f'{r:g}' for r in RESOLUTIONS)} "
                         f"(got {grid_resolution})")
    from artuga.model.lander.workflow import train_to_files
    from artuga.model.lander_options import DQNOptions, EnvOptions

    summary = train_to_files(out, EnvOptions(resolution=grid_resolution),
                             DQNOptions(episodes=episodes, seed=seed, threads=threads),
                             progress=lambda it, total, desc: progress(it, total, desc), eval_starts=1000)
    info(f"wrote {out}: {summary['episodes']} episodes, {summary['total_steps']} steps, {summary['seconds']:.1f} s"
         + (" (stopping rule met)" if summary["stopped_early"] else " (episode limit)")
         + f"; greedy success on 1000 grid starts {summary['grid_success_rate']:.3f}")
    if as_json:
        emit_json(summary)


def sim_cmd(
    policy: Path = typer.Option(..., "--policy", help=POLICY_HELP),
    trials: int = typer.Option(100, "--trials", min=1, help="Number of flights."),
    wind: float = finite_option(_FLIGHT["wind_mps"], "--wind", low=0.0, high=MAX_WIND_MPS, metavar="MPS",
                                help="Mean wind (m/s), random direction per flight, plus gusts of gust-ratio "
                                "x wind (std)."),
    gust_ratio: float = finite_option(_FLIGHT["gust_ratio"], "--gust-ratio", low=0.0, high=MAX_GUST_RATIO,
                                      help="Gust std / mean wind."),
    noise: float = finite_option(_FLIGHT["noise_m"], "--noise", low=0.0, high=MAX_NOISE_M, metavar="M",
                                 help="Position sensor noise std (m), RTK-like by default."),
    seed: int = seed_option(0, help="Random seed: of starts, wind and noise."),
    detector: Path | None = typer.Option(None, "--detector", help="ViTAL checkpoint: perception in the loop "
                                         "(render, fuse, detect at every decision)."),
    conf: float = conf_option(_REPLAY["conf"], "With --detector; below it a decision gets the safe behaviour."),
    start_z: str | None = typer.Option(None, "--start-z", metavar="A-B", help="Start altitudes in metres "
                                       "(default: the whole grid, 3-8 with --detector, pad in view)."),
    condition: str | None = typer.Option(None, "--condition", metavar="NAME", help="With --detector: apply "
                                         "this condition of `artuga eval` (an --ablation or --weather row, or "
                                         "Night) to every frame."),
    conditions: str | None = typer.Option(None, "--conditions", metavar="ROWS", help="Closed-loop rows: "
                                          "ablation, weather, all (with Night) or row names, comma-separated. "
                                          "With --detector: fly each of them in one run."),
    state_filter: bool = filter_option("With --detector (the RTK-like position is used as it is)."),
    bridge: int = bridge_option(),
    threads: int | None = threads_option("With --detector; 1 detects several times faster on a loaded machine "
                                         "(measured)."),
    out: Path | None = typer.Option(None, "--out", help="Folder for sim.json, trials.csv, trajectories.png "
                                    "(conditions.json and conditions.md with --condition/--conditions)."),
    overwrite: bool = overwrite_option(),
    record: Path | None = RECORD,
    live: bool = live_option("Flights follow one another; sent once they are flown."),
    port: int = port_option(),
    as_json: bool = json_option("success_rate, mean_deviation_m, p95_deviation_m, mean_steps (and more); "
                                "{\"rows\": [...]} with --condition/--conditions."),
) -> None:
    """Fly a policy in continuous space: position controller, wind with gusts, sensor noise."""
    rows = parse_conditions(condition, conditions, detector)
    z_range = parse_metres_range(start_z, "--start-z") if start_z is not None else None
    if out is not None:
        from artuga.core.io import prepare_output_dir

        prepare_output_dir(out, overwrite)  # checked before any flight
    if (record is not None or live) and rows is not None:
        raise UsageError("--record and --live fly one condition: give them without --condition/--conditions")
    flights = start_flights(record, overwrite) if record is not None or live else None
    from artuga.model.lander.policy import load_policy
    from artuga.model.lander.workflow import sim_to_files
    from artuga.model.lander_options import FlightOptions

    pol = load_policy(policy)
    opts = FlightOptions(wind_mps=wind, gust_ratio=gust_ratio, noise_m=noise)
    starts, observer, extra, filter_opts = None, None, {"policy": str(policy)}, None
    if detector is not None:
        import numpy as np
        from artuga.model.lander.perception import PerceptionObserver, sample_view_starts
        from artuga.model.lander.tracker import FilterOptions

        filter_opts = FilterOptions(bridge=bridge) if state_filter else None
        if threads is not None:
            import torch

            torch.set_num_threads(threads)

        observer = PerceptionObserver(detector, conf=conf)
        cam = observer.calib.visual
        starts = sample_view_starts(trials, np.random.default_rng([seed, 2**31 - 1]), z_range or (3.0, 8.0),
                                    cam.K, cam.width, cam.height)
        extra.update(detector=str(detector), conf=conf, filter=state_filter, bridge=bridge)
    elif z_range is not None:
        import numpy as np
        from artuga.model.lander.flight import sample_sim_starts

        starts = sample_sim_starts(pol, trials, np.random.default_rng([seed, 2**31 - 1]), z_range)
    if flights is not None and observer is not None:
        observer = flights.wrap(observer)
    try:
        if rows is not None:
            return run_conditions(pol, observer, rows, trials, opts, seed, starts, filter_opts, out, overwrite,
                                  as_json)
        summary = sim_to_files(pol, trials, opts, seed, out, starts=starts, observer=observer,
                               progress=lambda it, total, desc: progress(it, total, desc), overwrite=overwrite,
                               extra=extra, filter_opts=filter_opts,
                               on_flown=None if flights is None else flights.flown)
        if flights is not None:
            view = flights.view(opts, seed, pol.grid.resolution, conf, extra)
            summary["record"] = finish_flights(view, record, overwrite, live, port)
    finally:
        if observer is not None:
            observer.close()
    dev = summary["mean_deviation_m"]
    info(f"{trials} flights: success {summary['success_rate']:.3f}, mean deviation "
         + (f"{dev:.3f} m" if dev is not None else "n/a") + f", mean {summary['mean_steps']:.1f} decisions"
         + (f"; wrote {out}" if out is not None else ""))
    if as_json:
        emit_json(summary)


def parse_conditions(condition: str | None, groups: str | None, detector: Path | None) -> list | None:
    """--condition / --conditions -> the rows to fly (None: neither); UsageError (exit 2) on a bad name."""
    from artuga.model.lander.conditions import condition_group, find_condition

    if condition is None and groups is None:
        return None
    if condition is not None and groups is not None:
        raise UsageError("--condition and --conditions are separate runs: give one of them")
    if detector is None:
        raise UsageError(f"{'--condition' if condition is not None else '--conditions'} needs --detector")
    try:
        return [find_condition(condition)] if condition is not None else condition_group(groups)  # type: ignore
    except ValueError as exc:
        raise UsageError(f"{'--condition' if condition is not None else '--conditions'}: {exc}") from exc


def run_conditions(pol, observer, rows, trials, opts, seed, starts, filter_opts, out, overwrite, as_json) -> None:
    """Fly every row; one line per condition, conditions.json and .md in --out, {"rows": [...]} with --json."""
    from artuga.model.lander.closed_loop import conditions_markdown, fly_conditions

    table = fly_conditions(pol, observer, rows, trials, opts, seed, starts, filter_opts,
                           progress=lambda it, total, desc: progress(it, total, desc))
    for r in table:
        dev, tpr = r["mean_deviation_m"], r["frame_tpr"]
        info(f"{r['condition']}: success {r['success_rate']:.3f}, mean deviation "
             + (f"{dev:.3f} m" if dev is not None else "n/a") + f", lost {r['lost']}, bridged "
             f"{r['bridged_share']:.3f}, frame TPR " + (f"{tpr:.3f}" if tpr is not None else "n/a"))
    if out is not None:
        import json

        from artuga.core.io import atomic_dir

        with atomic_dir(out, overwrite=overwrite) as tmp:
            (tmp / "conditions.json").write_text(json.dumps({"trials": trials, "rows": table}, indent=2) + "\n",
                                                 encoding="utf-8")
            (tmp / "conditions.md").write_text(conditions_markdown(table), encoding="utf-8")
    if as_json:
        emit_json({"rows": table})


def parse_metres_range(text: str, option: str) -> tuple[float, float]:
    """'A-B' (finite metres, 0 < A <= B) -> (A, B); UsageError (exit 2) otherwise."""
    try:
        a, b = (float(v) for v in text.split("-"))
    except ValueError as exc:
        raise UsageError(f"{option} must look like A-B in metres, e.g. 3-8 (got {text!r})") from exc
    if not (math.isfinite(b) and 0 < a <= b):
        raise UsageError(f"{option} needs 0 < A <= B (got {text!r})")
    return a, b


def register(app: typer.Typer) -> None:
    for name, cmd, examples in (("train", train_cmd, TRAIN_EXAMPLES), ("sim", sim_cmd, SIM_EXAMPLES),
                                ("replay", replay_cmd, REPLAY_EXAMPLES)):
        land_app.command(name, cls=command_class(RENAMED.get(name)),
                         help=(cmd.__doc__ or "") + "\n\n" + examples)(cmd)
    app.add_typer(land_app, name="land", short_help="DQN lander: train, sim, replay detections.")
