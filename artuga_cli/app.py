"""The `artuga` command line: one typer app, one module per command group.

`main()` wraps the click command so that every failure is one line on stderr
with a meaningful exit code (2 bad usage, 1 bad data), and the Python traceback
only appears with ``--debug`` (anywhere on the command line) or ARTUGA_DEBUG=1.
An operating-system error that escaped the checks (a folder that cannot be
written, a file that vanished) is one line naming the path. SIGTERM and Ctrl-C
unwind the command (temporary outputs removed, worker pools killed) and exit
with 143 and 130. Heavy libraries (torch, open3d, cv2) are imported inside the
commands.
"""

from __future__ import annotations

import contextlib
import re
import sys
import traceback
from typing import Any

import typer

try:  # typer >= 0.16 vendors its own copy of click
    from typer._click import exceptions as _typer_click
except ImportError:  # pragma: no cover - older typer uses click itself
    from click import exceptions as _typer_click
from artuga.core.console import err_console, is_debug, set_flags
from artuga.core.errors import ArtugaError
from artuga.core.processes import mark_command_line_process
from artuga.core.workers import Terminated, die_with_parent_from_env, raise_on_sigterm
from artuga.lazy_commands import Entry, LazyGroup

#: The root commands in the order --help lists them: name -> (the module whose ``register(app)``
#: adds it, its one-line help). A module is imported when its command is used (artuga.lazy_commands).
COMMANDS = {
    "synth": Entry("artuga.commands.synth", "Simulate a raw capture: visual/thermal PNGs, LiDAR PCDs, "
                   "calibration.yaml, ground truth."),
    "ingest": Entry("artuga.commands.ingest", "Convert ROS 1 / ROS 2 bags (visual, thermal and LiDAR topics) "
                    "into a capture, synchronised by header stamp."),
    "split": Entry("artuga.commands.split", "Assign a stratified (by objectness) train/val/test split; "
                   "augmented copies follow their source."),
    "project": Entry("artuga.commands.project", "Project a LiDAR cloud into the visual (or thermal) camera "
                     "and render it as an image."),
    "fuse": Entry("artuga.commands.fuse", "Fuse a raw capture into 3-channel images (visual, thermal "
                  "registered, LiDAR projected) + labels.csv."),
    "stats": Entry("artuga.commands.stats", "Statistics of a dataset or a capture."),
    "augment": Entry("artuga.commands.augment", "Augment a fused dataset: originals plus augmented copies of "
                     "each training image."),
    "train": Entry("artuga.commands.train", "Train the ViTAL detector (paper recipe) -> runs/train/NAME."),
    "predict": Entry("artuga.commands.predict", "Predict one box and objectness score per image "
                     "(image,score,xmin,ymin,xmax,ymax in pixels)."),
    "eval": Entry("artuga.commands.eval", "Evaluate detections: TPR, TNR, recall, precision, F1, AP50, "
                  "AP50:95 (docs/metrics.md), or COCO's 12 stats."),
    "bench": Entry("artuga.commands.bench", "Benchmark on this machine's CPU: ViTAL vs ViT-B/16, PyTorch eager "
                   "and ONNX Runtime."),
    "export": Entry("artuga.commands.export", "Export a trained ViTAL to ONNX."),
    "pipeline": Entry("artuga.commands.pipeline", "Run synth -> fuse -> split -> augment -> train -> eval "
                      "(+ablation, weather) -> export -> land -> report."),
    "report": Entry("artuga.commands.pipeline", "Rebuild DIR/report.html from a pipeline's outputs (DIR: the "
                    "positional folder or --out)."),
    "view": Entry("artuga.commands.view", "A capture or a fused dataset in Foxglove: an MCAP file, a live "
                  "view, or both."),
    "calibrate": Entry("artuga.commands.calibrate", "Calibration files (calibration.yaml, "
                       "docs/formats.md#calibration): import from KITTI / ROS / PJLab, export to OpenCV, solve "
                       "camera intrinsics from chessboard views."),
    "annotate": Entry("artuga.commands.annotate", "Label captures from the marker's visual, thermal and LiDAR "
                      "signatures, review the labels in a page, apply a person's edits, and move labels to and "
                      "from COCO, YOLO, Pascal VOC and Label Studio."),
    "land": Entry("artuga.commands.land", "DQN lander: train, sim, replay detections."),
}


class _Interrupted(BaseException):
    """Ctrl-C inside a command, on its way to :func:`_run` (which prints the "interrupted" line)."""


class _RootGroup(LazyGroup):  # a DialectGroup: flags show no <bool> type (artuga.dialect)
    """The root command: its commands are imported when used. typer turns a KeyboardInterrupt that
    leaves a command into exit code 130 without a word; here it leaves as :class:`_Interrupted`,
    which typer lets pass."""

    table = COMMANDS

    def invoke(self, ctx: Any) -> object:
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt as exc:
            raise _Interrupted() from exc


app = typer.Typer(
    cls=_RootGroup,
    name="artuga",
    help="Multimodal (visual + thermal + LiDAR) landing-marker toolkit: simulate, calibrate, fuse, "
    "augment, train ViTAL, evaluate, and land with DQN.\n\n"
    "Global flags, accepted anywhere on the line: --debug (show tracebacks), --quiet (no progress).",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        from artuga import __version__

        typer.echo(f"artuga {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """Multimodal landing-marker toolkit."""


_GLOBAL_FLAGS = {"--debug": "debug", "--quiet": "quiet", "-q": "quiet"}


def _split_global_flags(args: list[str]) -> tuple[list[str], dict[str, bool]]:
    flags = {"debug": False, "quiet": False}
    rest: list[str] = []
    for i, arg in enumerate(args):
        if arg == "--":
            rest.extend(args[i:])
            break
        if arg in _GLOBAL_FLAGS:
            flags[_GLOBAL_FLAGS[arg]] = True
        else:
            rest.append(arg)
    return rest, flags


def _caught(kind: str) -> tuple[type[BaseException], ...]:
    """The exceptions named ``kind`` (Exit, UsageError, NoArgsIsHelpError, Abort) of typer's click and,
    once something imported it, of click itself (commands raise click.UsageError). Looked up when an
    exception is on its way out: `artuga --help` does not import click (a tenth of a second)."""
    modules = [_typer_click, typer] + ([sys.modules["click"].exceptions] if "click" in sys.modules else [])
    return tuple({getattr(m, kind) for m in modules if hasattr(m, kind)})


def _one_line(text: str) -> str:
    return re.sub(r"\s+", " ", text).strip()


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``artuga`` console script; always ends with ``sys.exit``."""
    if argv is None:  # a process of its own: the pipeline may fork its stages (artuga.stage_process)
        mark_command_line_process()
    code = run(list(sys.argv[1:] if argv is None else argv))
    if argv is None:  # the command has finished: a SIGTERM from now on does not change how it ends
        import signal

        with contextlib.suppress(AttributeError, OSError, ValueError):
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    sys.exit(code)


def _os_error_line(exc: OSError) -> str:
    """'PATH: what went wrong' for an OSError that names a file."""
    what = exc.strerror or type(exc).__name__
    paths = [p for p in (exc.filename, exc.filename2) if p is not None]
    return f"{' -> '.join(str(p) for p in paths)}: {what}"


def run(argv: list[str]) -> int:
    """Run one artuga command line in-process and return its exit code (never raises)."""
    import signal

    die_with_parent_from_env()
    previous = signal.getsignal(signal.SIGTERM)
    raise_on_sigterm()
    try:
        return _run(argv)
    finally:
        with contextlib.suppress(ValueError, TypeError):
            signal.signal(signal.SIGTERM, previous)


def _run(argv: list[str]) -> int:
    args, flags = _split_global_flags(list(argv))
    set_flags(quiet=flags["quiet"], debug=flags["debug"])
    command = typer.main.get_command(app)
    code = 0
    try:
        result = command.main(args=args, prog_name="artuga", standalone_mode=False)
        code = result if isinstance(result, int) else 0
    except _caught("Exit") as exc:
        code = getattr(exc, "exit_code", 0)
    except _caught("NoArgsIsHelpError"):  # typer printed the help before raising it
        code = 2
    except _caught("UsageError") as exc:
        where = exc.ctx.command_path if getattr(exc, "ctx", None) is not None else "artuga"
        err_console.print(f"{where}: error: {_one_line(exc.format_message())}", markup=False, soft_wrap=True)
        code = 2
    except _caught("Abort"):
        err_console.print("artuga: aborted", markup=False)
        code = 130
    except (KeyboardInterrupt, _Interrupted):
        err_console.print("artuga: interrupted", markup=False)
        code = 130
    except Terminated:
        err_console.print("artuga: terminated", markup=False)
        code = 143
    except ArtugaError as exc:
        if is_debug():
            traceback.print_exc()
        err_console.print(f"artuga: error: {_one_line(str(exc))}", markup=False, soft_wrap=True)
        code = exc.exit_code
    except OSError as exc:
        if exc.filename is None:
            return _internal(exc)
        if is_debug():
            traceback.print_exc()
        err_console.print(f"artuga: error: {_one_line(_os_error_line(exc))}", markup=False, soft_wrap=True)
        code = 1
    except Exception as exc:  # noqa: BLE001 - the CLI boundary: one line, not a traceback
        return _internal(exc)
    return code


def _internal(exc: BaseException) -> int:
    if is_debug():
        traceback.print_exc()
    err_console.print(
        f"artuga: internal error: {type(exc).__name__}: {_one_line(str(exc))} (rerun with --debug for the "
        "traceback)", markup=False, soft_wrap=True)
    return 1
