"""The command reference (docs/commands.md), generated from the command line's parser so that it
cannot drift from ``--help``: per command its usage, every argument with its help (units and
default, as ``--help`` prints them) and its epilog.

Regenerate after changing an option::

    python3 -c "from cellwet.cli import build_parser; from cellwet.report.commands import write_reference; \\
write_reference(build_parser(), 'docs/commands.md')"

(``tests/test_cli.py`` fails, saying so, while the committed page differs from the generated one.)
The parser is passed in: this module is below the command line and does not import it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

WIDTH = 100  # the usage lines' width, fixed so that the page does not depend on the terminal

HEADER = """# Command reference

Every `cellwet` command, its arguments, their units and defaults: what `cellwet CMD --help` prints,
generated from the parser (`cellwet.report.commands`; regenerate with the command in its docstring,
and `tests/test_cli.py` checks that this page is current). What the commands write is in
[outputs.md](outputs.md); the analysis and its settings in [analysis.md](analysis.md).
"""


def _commands(parser: argparse.ArgumentParser, name: str):
    """(name, help, parser) of every command, depth first, in the parser's order (``theory point``...)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for sub, sp in action.choices.items():
                yield f"{name} {sub}", helps.get(sub), sp
                yield from _commands(sp, f"{name} {sub}")


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def _section(title: str, summary: str | None, parser: argparse.ArgumentParser, *, level: int) -> str:
    fmt = parser.formatter_class(prog=parser.prog, width=WIDTH)
    ufmt = parser.formatter_class(prog=parser.prog, width=WIDTH)
    ufmt.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    usage = ufmt.format_help().strip()
    out = [f"{'#' * level} `{title}`\n"]
    if summary:
        out.append(summary[0].upper() + summary[1:] + ".\n" if not summary.endswith(".") else summary + "\n")
    if parser.description:
        out.append(parser.description.strip() + "\n")
    out.append(f"```\n{usage}\n```\n")
    rows = []
    for a in parser._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)) or a.help == argparse.SUPPRESS:
            continue
        inv = fmt._format_action_invocation(a)
        text = fmt._expand_help(a) if a.help is not None or fmt._get_help_string(a) else ""
        if a.choices is not None and not a.option_strings and not text:
            text = "one of " + ", ".join(map(str, a.choices))
        if a.required and a.option_strings:
            text = (text + " (required)").strip()
        rows.append(f"| `{_cell(inv)}` | {_cell(text)} |")
    if rows:
        out.append("| argument | what it is (unit; default) |\n|---|---|\n" + "\n".join(rows) + "\n")
    subs = [n for n, _, _ in _commands(parser, "")]
    if subs:
        out.append("Subcommands: " + ", ".join(f"`{s.strip()}`" for s in subs if s.count(" ") == 1) + ".\n")
    if parser.epilog:
        out.append(f"```\n{parser.epilog.rstrip()}\n```\n")
    return "\n".join(out)


def command_reference(parser: argparse.ArgumentParser) -> str:
    """The markdown page: the top-level options, then one section per command (a command's
    subcommands, e.g. ``theory point``, one level deeper)."""
    name = parser.prog
    parts = [HEADER, _section(name, None, parser, level=2)]  # the options before a command
    for title, summary, sp in _commands(parser, name):
        parts.append(_section(title, summary, sp, level=1 + title.count(" ")))
    return "\n".join(parts).rstrip() + "\n"


def write_reference(parser: argparse.ArgumentParser, path: str | Path) -> Path:
    """Write :func:`command_reference` to ``path`` (docs/commands.md)."""
    path = Path(path)
    path.write_text(command_reference(parser), encoding="utf-8")
    return path
