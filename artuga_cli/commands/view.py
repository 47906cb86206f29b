"""`artuga view`: a capture or a fused dataset as a Foxglove MCAP file and/or a live view (docs/view.md).

The messages come from artuga.view (one module per input); the SDK is the ``view`` extra and is
imported only when a view runs, so ``artuga --help`` does not load it. ``--live`` and ``--port``
are declared here once for `view`, `land sim` and `land replay`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
import typer
from artuga.core.console import emit_json, info
from artuga.dialect import command_class
from artuga.model.options import DEFAULT_DATA
from artuga.options import DEFAULT_CAPTURE, json_option, overwrite_option

HELP = ("Write a capture (--capture, ./capture by default) or a fused dataset (--data) as a Foxglove MCAP file: "
        "images, calibrations, LiDAR clouds, the rig's transforms and boxes as annotation layers on their stamps; "
        "--live serves the same messages to Foxglove over a WebSocket on 127.0.0.1 while they are sent.")
EXAMPLES = """
Examples:

  artuga view --capture capture --out capture.mcap

  artuga view --data dataset --predictions predictions.csv --out dataset.mcap

  artuga view --capture capture --live --port 8765     # open ws://127.0.0.1:8765 in Foxglove
"""
DEFAULT_PORT = 8765  # Foxglove's


def live_option(detail: str = "") -> Any:
    """``--live``: serve the messages on 127.0.0.1 (the SDK's WebSocket server) as they are sent."""
    return typer.Option(False, "--live", help=("Serve the messages to Foxglove over a WebSocket on 127.0.0.1: "
                                               "waits for a client, then sends them in real time. " + detail).strip())


def port_option() -> Any:
    """``--port N``: the live view's TCP port (0: a free one, printed)."""
    return typer.Option(DEFAULT_PORT, "--port", min=0, max=65535, metavar="N",
                        help="TCP port of the live view (with --live); 0 picks a free one.")


def live_line(port: int) -> None:
    """The person's line naming where the live view listens."""
    info(f"live view on ws://127.0.0.1:{port} (Foxglove: Open connection); waiting for a client")


def run_view(view: Any, out: Path | None, overwrite: bool, live: bool, port: int) -> dict[str, Any]:
    """Send ``view`` to ``out`` and/or the live server; the summary (--json)."""
    from artuga.view.recorder import check_out, record

    if out is not None:
        check_out(out, overwrite)
    done = record(view, out, live=live, port=port, on_live=live_line)
    summary = {"out": None if out is None else str(out), **done.summary()}
    if live:
        summary["port"] = done.port
    if out is not None:
        summary["bytes"] = out.stat().st_size
    return summary


def start_flights(record: Path | None, overwrite: bool) -> Any:
    """``land sim --record/--live``: check the SDK and the output before any flight; the flight recorder."""
    from artuga.view.recorder import check_out, require_sdk

    require_sdk("--record and --live")
    if record is not None:
        check_out(record, overwrite)
    from artuga.view.land import FlightRecorder

    return FlightRecorder()


def finish_flights(view: Any, record: Path | None, overwrite: bool, live: bool, port: int) -> dict[str, Any]:
    """Send the flown flights to ``record`` and/or the live view; the summary (land sim --json ``record``)."""
    summary = run_view(view, record, overwrite, live, port)
    if record is not None:
        info(f"wrote {record}: {summary['messages']} messages, {summary['bytes'] / 1e6:.1f} MB")
    return summary


def record_replay(actions: Path, policy: Path, record: Path | None, detections: Path, live: bool = False,
                  port: int = DEFAULT_PORT) -> dict[str, Any]:
    """``land --replay --record/--live``: the replay's actions.csv as flights in an MCAP file and/or the live
    view; the summary."""
    from artuga.view.recorder import require_sdk

    require_sdk("--record and --live")
    from artuga.model.lander.policy import load_policy
    from artuga.view.land import ReplayView, read_actions

    view = ReplayView(read_actions(actions), load_policy(policy).grid.resolution,
                      extra={"detections": detections, "policy": policy})
    summary = run_view(view, record, True, live, port)
    if record is not None:
        info(f"wrote {record}: {summary['messages']} messages")
    return summary


def view(
    ctx: typer.Context,
    capture: Path = typer.Option(DEFAULT_CAPTURE, "--capture", help="Capture folder (docs/formats.md#capture)."),
    data: Path = typer.Option(DEFAULT_DATA, "--data", help="Fused dataset folder (docs/formats.md#dataset): "
                              "view it instead of a capture."),
    predictions: Path | None = typer.Option(None, "--predictions", help="predictions.csv to show beside the "
                                            "labels (with --data; docs/formats.md#predictions)."),
    out: Path | None = typer.Option(None, "--out", help="MCAP file to write."),
    overwrite: bool = overwrite_option(),
    live: bool = live_option(),
    port: int = port_option(),
    as_json: bool = json_option("The summary: out, messages, topics (messages per topic), start_s, end_s, bytes."),
) -> None:
    """A capture or a fused dataset in Foxglove: an MCAP file, a live view, or both."""
    given = {name: getattr(ctx.get_parameter_source(name), "name", "") == "COMMANDLINE"
             for name in ("capture", "data")}  # by name: typer may vendor its own click
    if given["capture"] and given["data"]:
        raise click.UsageError("give --capture or --data, not both", ctx=ctx)
    if predictions is not None and not given["data"]:
        raise click.UsageError("--predictions goes with --data", ctx=ctx)
    if out is None and not live:
        raise click.UsageError("give --out FILE, --live, or both", ctx=ctx)
    from artuga.view.recorder import require_sdk

    require_sdk("artuga view")
    if given["data"]:
        from artuga.view.dataset import DatasetView

        source: Any = DatasetView(data, predictions)
    else:
        from artuga.view.capture import CaptureView

        source = CaptureView(capture)
    summary = run_view(source, out, overwrite, live, port)
    info(f"{summary['messages']} messages on {len(summary['topics'])} topics"
         + (f"; wrote {out} ({summary['bytes'] / 1e6:.1f} MB)" if out is not None else ""))
    if as_json:
        emit_json(summary)


def register(app: typer.Typer) -> None:
    app.command("view", cls=command_class(), help=HELP + "\n\n" + EXAMPLES, short_help=view.__doc__)(view)
