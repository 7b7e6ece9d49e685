"""The CLI reference (docs/cli.md), generated from the Typer app so it cannot drift:
`python -m coadapt_lab.cli.reference > docs/cli.md` (a test checks the file is current)."""

from __future__ import annotations

import inspect
from typing import Any

import typer

# Typer 0.29 vendors its own click: commands and parameters are recognised by their attributes.


def _is_argument(param: Any) -> bool:
    return param.param_type_name == "argument"


def _usage(command: Any, path: str) -> str:
    parts = [path]
    for param in command.params:
        if _is_argument(param):
            name = param.name.upper()
            parts.append(f"[{name}...]" if param.nargs == -1 else f"[{name}]" if not param.required else name)
    if any(not _is_argument(p) for p in command.params):
        parts.append("[OPTIONS]")
    return " ".join(parts)


def _option_row(param: Any) -> str:
    names = ", ".join(f"`{n}`" for n in [*param.opts, *param.secondary_opts])
    if not param.is_flag:
        names += f" {param.metavar or param.name.upper()}"
    default = ""
    if not param.is_flag and param.default not in (None, "", []) and not callable(param.default):
        default = f" (default: `{param.default}`)"
    return f"| {names} | {(param.help or '').strip()}{default} |"


def _section(command: Any, path: str, lines: list[str]) -> None:
    if hasattr(command, "commands"):
        for name in sorted(command.commands):
            _section(command.commands[name], f"{path} {name}", lines)
        return
    lines += [
        f"## `{path}`",
        "",
        inspect.cleandoc(command.help or ""),
        "",
        "```",
        _usage(command, path),
        "```",
        "",
    ]
    arguments = [p for p in command.params if _is_argument(p)]
    options = [p for p in command.params if not _is_argument(p)]
    if arguments:
        lines += ["| argument | meaning |", "| --- | --- |"]
        lines += [f"| `{p.name.upper()}` | {p.help or ''} |" for p in arguments]
        lines.append("")
    if options:
        lines += ["| option | meaning |", "| --- | --- |"]
        lines += [_option_row(p) for p in options]
        lines.append("")


def render(app: typer.Typer) -> str:
    group = typer.main.get_command(app)
    lines = [
        "# CLI reference",
        "",
        "Generated from the Typer app by `python -m coadapt_lab.cli.reference > docs/cli.md`; a test",
        "keeps it in sync. Every command also answers `--help`.",
        "",
    ]
    for name in sorted(group.commands):
        _section(group.commands[name], f"coadapt-lab {name}", lines)
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    from coadapt_lab.cli import app

    print(render(app), end="")
