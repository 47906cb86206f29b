"""The root group imports a command's module only when the command is used (artuga.lazy_commands),
and draws its --help as typer does without typer's rich_utils (artuga.help_screen)."""

from __future__ import annotations

import pytest
import typer
from artuga.app import COMMANDS, app, run
from artuga.lazy_commands import registered_app, summary_of
from fresh_imports import imported_by
from typer.main import get_group


def fresh_root():
    """A root group of its own: which commands it has looked up is its own (``commands.loaded``)."""
    return typer.main.get_command(app)


def test_the_root_table_says_what_the_modules_register():
    root = fresh_root()
    for module in {entry.module for entry in COMMANDS.values()}:
        names = set(get_group(registered_app(module)).commands)
        assert names == {name for name, entry in COMMANDS.items() if entry.module == module}, module
    assert list(root.commands) == list(COMMANDS)
    for name, entry in COMMANDS.items():
        command = root.commands[name]
        assert summary_of(command) == entry.summary, name
        assert not command.hidden and not command.deprecated, name
        assert not getattr(command, "rich_help_panel", None), name  # the stand-ins are in the one panel


def test_the_root_help_looks_up_no_command(capsys):
    root = fresh_root()
    assert root.main(["--help"], prog_name="artuga", standalone_mode=False) == 0
    assert root.commands.loaded == {}
    out = capsys.readouterr().out
    assert all(name in out for name in COMMANDS)
    assert "Simulate a raw capture" in out and "DQN lander: train, sim, replay detections." in out


@pytest.mark.parametrize(("width", "colour"), [(80, False), (120, True), (60, True)])
def test_the_root_help_is_what_typer_draws_with_every_command_imported(capsys, monkeypatch, width, colour):
    import typer.rich_utils as rich_utils

    for name in ("GITHUB_ACTIONS", "FORCE_COLOR", "PY_COLORS", "_TYPER_FORCE_DISABLE_TERMINAL"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("TERMINAL_WIDTH", str(width))  # read by typer when it is imported: set both
    monkeypatch.setattr(rich_utils, "MAX_WIDTH", width)
    monkeypatch.setattr(rich_utils, "FORCE_TERMINAL", True if colour else None)
    if colour:
        monkeypatch.setenv("FORCE_COLOR", "1")
    root = fresh_root()
    assert root.main(["--help"], prog_name="artuga", standalone_mode=False) == 0
    ours = capsys.readouterr().out
    assert root.commands.loaded == {}
    ctx = root.make_context("artuga", [], resilient_parsing=True)
    rich_utils.rich_format_help(obj=root, ctx=ctx, markup_mode="rich")  # looks every command up
    assert set(root.commands.loaded) == set(COMMANDS)
    assert ours == capsys.readouterr().out + "\n"  # + the line click ends --help with, either way
    assert ("\033[" in ours) == colour


def test_a_command_help_looks_up_that_command_only(capsys):
    root = fresh_root()
    assert root.main(["split", "--help"], prog_name="artuga", standalone_mode=False) == 0
    assert set(root.commands.loaded) == {"split"}
    assert "--ratios" in capsys.readouterr().out


def test_completing_a_command_name_looks_up_none():
    root = fresh_root()
    ctx = root.make_context("artuga", [], resilient_parsing=True)
    items = root.shell_complete(ctx, "s")
    assert [item.value for item in items] == ["synth", "split", "stats"]
    assert items[0].help.startswith("Simulate a raw capture")  # the table's help, shortened
    assert root.commands.loaded == {}


def test_a_mistyped_command_is_suggested_without_importing(capsys):
    assert run(["synht"]) == 2
    assert capsys.readouterr().err.strip() == "artuga: error: No such command 'synht'. Did you mean 'synth'?"


@pytest.mark.slow
def test_the_root_help_imports_no_command_module_nor_click():
    codes, out, modules = imported_by(["--help"])
    left = sorted(m for m in modules if m.startswith("artuga.commands") or m == "importlib.metadata"
                  or m.split(".")[0] in ("click", "numpy", "torch"))
    assert codes == [0] and left == []
    assert "synth" in out and "land" in out


@pytest.mark.parametrize("args", [[], ["land"]])
def test_no_arguments_prints_the_group_help_once_and_exits_2(capsys, args):
    assert run(args) == 2
    out, err = capsys.readouterr()
    assert out.count("Usage: artuga") == 1 and err == ""
