"""The root group's commands, each imported when it is first used.

``artuga --help`` lists every command without importing one: the root table
(``artuga.app.COMMANDS``) gives each command's module and its one-line help. A
command's module is imported, and its ``register(app)`` run, once per process, when
the command is looked up: invoked, asked for its own --help, completed into, or
walked by a test. The one-line help is the module's own (the first paragraph of the
command's help); tests/test_cli_lazy.py checks that the table says the same.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Iterator, Mapping, MutableMapping
from typing import Any, NamedTuple

from artuga.dialect import DialectGroup
from typer.core import TyperCommand


class Entry(NamedTuple):
    """One root command: the module that registers it and its one-line help."""

    module: str
    summary: str


#: module -> the typer app its ``register`` filled (register runs once per process).
_REGISTERED: dict[str, Any] = {}


def registered_app(module: str) -> Any:
    """The typer app holding the commands ``module``'s ``register(app)`` adds (imports it once)."""
    if module not in _REGISTERED:
        import typer

        app = typer.Typer()
        importlib.import_module(module).register(app)
        _REGISTERED[module] = app
    return _REGISTERED[module]


def summary_of(command: Any) -> str:
    """The one line a group's --help shows for ``command``: the first paragraph of its help."""
    text = inspect.cleandoc(command.short_help or command.help or "")
    return text.split("\n\n")[0].replace("\n", " ").strip()


class LazyCommands(MutableMapping):
    """A group's ``commands``: the table's names in its order, each imported on first lookup.

    ``in``, ``keys()`` and ``len()`` import nothing; ``[name]``, ``get``, ``values()`` and
    ``items()`` import the modules of the commands they return.
    """

    def __init__(self, table: Mapping[str, Entry], loaded: Mapping[str, Any]) -> None:
        self.table = table
        self.loaded: dict[str, Any] = dict(loaded)

    def __contains__(self, name: object) -> bool:
        return name in self.table or name in self.loaded

    def __getitem__(self, name: str) -> Any:
        if name not in self.loaded and name in self.table:
            from typer.main import get_group

            for key, command in get_group(registered_app(self.table[name].module)).commands.items():
                self.loaded.setdefault(key, command)
        return self.loaded[name]

    def __setitem__(self, name: str, command: Any) -> None:
        self.loaded[name] = command

    def __delitem__(self, name: str) -> None:
        del self.loaded[name]

    def __iter__(self) -> Iterator[str]:
        yield from self.table
        yield from (name for name in self.loaded if name not in self.table)

    def __len__(self) -> int:
        return len(self.table) + sum(name not in self.table for name in self.loaded)

    def stand_in(self, name: str) -> Any:
        """The command if it is imported, else a stand-in that only has its name and one-line help."""
        if name in self.loaded or name not in self.table:
            return self.loaded.get(name)
        return TyperCommand(name=name, help=self.table[name].summary)


class LazyGroup(DialectGroup):
    """A group whose ``table`` commands are imported when used; listing them (its --help, the
    shell's completion of a command name) imports none. The group has options, no arguments."""

    table: Mapping[str, Entry] = {}

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.commands = LazyCommands(self.table, self.commands)
        self._listing = False

    def list_commands(self, ctx: Any) -> list[str]:
        return list(self.commands)  # the names: typer's own list_commands looks every command up

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        if self._listing:
            return self.commands.stand_in(cmd_name)
        return self.commands.get(cmd_name)

    def _list(self, method: Any, *args: Any) -> Any:
        self._listing = True
        try:
            return method(*args)
        finally:
            self._listing = False

    def format_help(self, ctx: Any, formatter: Any) -> None:
        """Print the group's --help (artuga.help_screen: typer's look, without typer's rich_utils)."""
        from artuga.help_screen import print_group_help

        listed = self._list(lambda: [self.get_command(ctx, name) for name in self.list_commands(ctx)])
        print_group_help(self, ctx, [c for c in listed if c is not None and not c.hidden])

    def shell_complete(self, ctx: Any, incomplete: str) -> Any:
        return self._list(super().shell_complete, ctx, incomplete)
