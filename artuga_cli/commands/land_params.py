"""The options and help texts of `artuga land` (artuga_cli/commands/land.py), declared once: the
replay's options serve both `land replay` and `land --replay`, and the state filter's serve `land sim`
too. Defaults come from the library's option dataclasses (artuga.model.lander_options)."""

from __future__ import annotations

from typing import Any

import typer
from artuga.commands.view import live_option, port_option
from artuga.options import conf_option, finite_option, image_size_option, json_option

TRAIN_EXAMPLES = """
Examples:

  artuga land train --out lander.pt                      # 1 m grid, paper recipe, stops on the rule

  artuga land train --out lander_025.pt --grid-resolution 0.25 --seed 3 --json
"""

SIM_EXAMPLES = """
Examples:

  artuga land sim --policy lander.pt --trials 1000 --json

  artuga land sim --policy lander.pt --wind 4 --out sim_wind4    # sim.json, trials.csv, trajectories.png
"""

REPLAY_EXAMPLES = """
Examples:

  artuga predict --model runs/train/exp/best.pt --capture capture --out detections.csv

  artuga land replay --detections detections.csv --policy lander.pt --out actions.csv \\
      --calibration capture/calibration.yaml

  artuga land --replay detections.csv --policy lander.pt --image-size 720x540 --fov 45 --out actions.csv
"""

def _defaults():
    from dataclasses import fields

    from artuga.model.lander_options import DQNOptions, EnvOptions, FlightOptions, ReplayOptions

    def d(cls):
        return {f.name: f.default for f in fields(cls) if not callable(f.default_factory)}  # type: ignore[misc]

    return d(DQNOptions), d(EnvOptions), d(FlightOptions), d(ReplayOptions)


_DQN, _ENV, _FLIGHT, _REPLAY = _defaults()


def filter_option(detail: str = "") -> Any:
    """``--filter/--no-filter``: the lander's Kalman state filter (docs/lander.md#state-filter), on by default."""
    return typer.Option(True, "--filter/--no-filter", help=f"Kalman filter of the state: its prediction bridges "
                        f"missed detections. {detail}".strip())


def bridge_option(detail: str = "") -> Any:
    """``--bridge N``: decisions in a row the state filter's prediction may stand in for a detection."""
    from artuga.model.lander_options import DEFAULT_BRIDGE

    return typer.Option(DEFAULT_BRIDGE, "--bridge", min=0, metavar="N", help=f"With --filter, decisions in a row "
                        f"the filter's prediction may stand in for a missed detection. {detail}".strip())


# Upper ends of the flight options: far beyond anything a UAV lands in (about 360 km/h of wind, gusts 10x
# the mean, sensor noise 8x the grid); larger values only overflow the simulator's arithmetic.
MAX_WIND_MPS, MAX_GUST_RATIO, MAX_NOISE_M = 100.0, 10.0, 100.0

# The replay's options, declared once for `land replay` and `land --replay`.
DETECTIONS_HELP = "detections.csv to replay (docs/formats.md#detections)."
POLICY_HELP = "Policy file from `artuga land train`."
ACTIONS_HELP = "actions.csv to write (and <stem>_path.png beside it)."
CALIBRATION = typer.Option(None, "--calibration", help="calibration.yaml of the visual camera.")
CAMERA_SIZE = image_size_option(detail="The visual camera's, with --fov (instead of --calibration).")
FOV = finite_option(None, "--fov", low=0.0, high=180.0, low_open=True, high_open=True, metavar="DEG",
                    help="Horizontal field of view in degrees (with --image-size).")
REPLAY_CONF = conf_option(_REPLAY["conf"], "A frame without a confident detection gets the safe behaviour.")
GRID_CHECK = finite_option(None, "--grid-resolution", low=0.0, low_open=True, metavar="M",
                           help="Grid resolution (m): refuse a policy trained for another grid.")
REPLAY_JSON = json_option("The summary: out, frames, figure, modes, sources, bridged, bridged_share, filter, "
                          "bridge.")
REPLAY_FILTER = filter_option("It predicts from the previous row's waypoint and altitude_m (docs/lander.md#replay).")
REPLAY_BRIDGE = bridge_option()
REPLAY_LIVE = live_option("Rows follow one another on their detections.csv timestamps, once actions.csv is written.")
REPLAY_PORT = port_option()
CAMERA_NEEDED = "--calibration (or --image-size and --fov)"
RECORD_HELP = "Also write the flights as a Foxglove MCAP file (docs/view.md#flights; the view extra)."
RECORD = typer.Option(None, "--record", help=RECORD_HELP)
