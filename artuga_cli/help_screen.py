"""The root group's --help screen, drawn with rich directly, in typer's look.

typer draws a group's --help with ``typer.rich_utils``, whose import (rich's Markdown and
Traceback, markdown-it, pygments, attrs) costs more than the rest of `artuga --help` together.
The root screen needs none of that: a usage line, the help text, a panel of options and a panel
of commands, each command with the first paragraph of its help. A command's own --help is still
typer's. tests/test_cli_lazy.py checks that this draws what typer draws, characters and styles.
"""

from __future__ import annotations

import inspect
import os
from typing import Any

#: typer's help styles (typer.rich_utils), the ones this screen uses.
THEME = {"option": "bold cyan", "switch": "bold green", "negative_option": "bold magenta",
         "negative_switch": "bold red", "types": "bold yellow", "types_sep": "dim", "usage": "yellow"}
OPTION = [r"(^|\W)(?P<switch>\-\w+)(?![a-zA-Z0-9])", r"(^|\W)(?P<option>\-\-[\w\-]+)(?![a-zA-Z0-9])",
          r"(?P<types>\<[^\>]+\>)", r"(?P<usage>Usage: )"]
NEGATIVE = [r"(^|\W)(?P<negative_switch>\-\w+)(?![a-zA-Z0-9])",
            r"(^|\W)(?P<negative_option>\-\-[\w\-]+)(?![a-zA-Z0-9])"]
TYPES = [r"^(?P<types_sep>(\[|<))", r"(?P<types_sep>\|)", r"(?P<types_sep>(\]|>))(\.\.\.)?$"]


def _highlighter(patterns: list[str]) -> Any:
    from rich.highlighter import RegexHighlighter

    return type("Highlighter", (RegexHighlighter,), {"highlights": patterns})()


def _console(highlight: Any) -> Any:
    """typer's help console: its theme, colours unless the environment says otherwise, TERMINAL_WIDTH."""
    from rich.console import Console
    from rich.theme import Theme

    force = True if os.getenv("GITHUB_ACTIONS") or os.getenv("FORCE_COLOR") or os.getenv("PY_COLORS") else None
    if os.getenv("_TYPER_FORCE_DISABLE_TERMINAL"):
        force = False
    width = os.getenv("TERMINAL_WIDTH")
    return Console(theme=Theme(THEME), highlighter=highlight, color_system="auto", force_terminal=force,
                   width=int(width) if width else None)


def _text(text: str, style: str, highlight: Any) -> Any:
    """Help text in typer's rich markup mode: dedented, markup read, options highlighted."""
    from rich.text import Text

    text = inspect.cleandoc(text)
    return highlight(Text.from_ansi(text, style=style) if "\033[" in text else Text.from_markup(text, style=style))


def _table(**extra: Any) -> Any:
    from rich.table import Table

    return Table(show_header=False, expand=True, box=None, show_lines=False, leading=0, border_style=None,
                 row_styles=None, pad_edge=False, padding=(0, 1), **extra)


def _option_help(param: Any, ctx: Any, highlight: Any) -> Any:
    """An option's help column: its help, then its default and [required] as typer shows them."""
    from rich.columns import Columns
    from rich.text import Text

    items = []
    if param.help:
        paragraphs = [p.replace("\n", " ").strip() if not p.startswith("\b") else "{}\n".format(p.strip("\b\n"))
                      for p in param.help.split("\n\n")]
        items.append(_text("\n".join(paragraphs).strip(), "", highlight))
    default = param._extract_default_help_str(ctx=ctx)
    literal = isinstance(param.show_default, str)
    if literal or (default is not None and (param.show_default or ctx.show_default)):
        shown = param._get_default_string(ctx=ctx, show_default_is_str=literal, default_value=default)
        if shown:
            items.append(Text(f"[default: {shown}]", style="dim"))
    if param.required:
        items.append(Text("[required]", style="dim red"))
    return Columns(items)


def _joined(opts: list[str], long: bool) -> str:
    """An option's long (``--x``) or short (``-x``) spellings, comma-joined."""
    return ",".join(o for o in opts if ("--" in o) == long)


def _options_panel(params: list[Any], ctx: Any, highlight: Any) -> Any:
    from rich.panel import Panel
    from rich.text import Text

    negative, types = _highlighter(NEGATIVE), _highlighter(TYPES)
    table = _table(highlight=True)
    required = any(p.required for p in params)
    for p in params:
        kind = Text(style="bold yellow", overflow="fold")
        shown = p.display_type_rich(ctx=ctx)
        if shown is not None:
            kind.append(shown)
        number_range = p._get_number_range_help_str()
        if number_range:
            kind.append(f" [{number_range}]")
        row = [highlight(_joined(p.opts, True)), highlight(_joined(p.opts, False)),
               negative(_joined(p.secondary_opts, True)), negative(_joined(p.secondary_opts, False)), types(kind),
               _option_help(p, ctx, highlight)]
        table.add_row(*([Text("*", style="red") if p.required else ""] if required else []), *row)
    return Panel(table, border_style="dim", title="Options", title_align="left")


def _commands_panel(commands: list[Any], highlight: Any) -> Any:
    from rich.panel import Panel
    from rich.text import Text

    table = _table(highlight=False)
    table.add_column(style="bold cyan", no_wrap=True, width=max(len(c.name) for c in commands))
    table.add_column("Description", justify="left", no_wrap=False, ratio=10)
    for c in commands:
        first = inspect.cleandoc(c.short_help or c.help or "").split("\n\n")[0]
        table.add_row(Text(c.name), _text(first.strip(), "", highlight))
    return Panel(table, border_style="dim", title="Commands", title_align="left")


def print_group_help(group: Any, ctx: Any, commands: list[Any]) -> None:
    """Print ``group``'s --help to stdout as typer would: usage, help, Options, Commands (``commands``,
    the visible ones in order). The group has only options, no arguments, panels or epilog of its own."""
    from rich.align import Align
    from rich.console import Group
    from rich.padding import Padding
    from rich.text import Text

    highlight = _highlighter(OPTION)
    console = _console(highlight)
    console.print(Padding(highlight(group.get_usage(ctx)), 1), style="bold")
    if group.help:
        first, *rest = inspect.cleandoc(group.help).partition("\f")[0].split("\n\n")
        parts = [_text(first.replace("\n", " ").strip(), "", highlight)]
        if rest:
            parts += [Text(""), _text("\n\n".join(rest), "dim", highlight)]
        console.print(Padding(Align(Group(*parts), pad=False), (0, 1, 1, 1)))
    params = [p for p in group.get_params(ctx) if not getattr(p, "hidden", False)]
    if params:
        console.print(_options_panel(params, ctx, highlight))
    if commands:
        console.print(_commands_panel(commands, highlight))
