"""The Typer app, its command groups, the options every command shares and the helpers of
every command: output consoles, JSON, the project's writer lock, NAME=VALUE parsing, progress."""

from __future__ import annotations

import json
import sqlite3
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.console import Console

from coadapt_lab import __version__
from coadapt_lab.errors import InvalidDesign, LabError, write_failure

app = typer.Typer(
    name="coadapt-lab",
    help="Co-adapt a legged robot's body and controller, one physical prototype at a time.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=True,
)
design_app = typer.Typer(help="Record, show and retire designs.", no_args_is_help=True)
app.add_typer(design_app, name="design")
episode_app = typer.Typer(
    help="The stored episodes (list, quarantine, restore, remove) and the file format for trials "
    "recorded on a robot.",
    no_args_is_help=True,
)
app.add_typer(episode_app, name="episode")
study_app = typer.Typer(
    help="Simulated studies: strategies x seeds of co-adaptation in parallel on Ray, and the "
    "paper's comparison figures.",
    no_args_is_help=True,
)
app.add_typer(study_app, name="study")

# piped or logged output is never cut to 80 columns (a table keeps every column whole)
out = Console(highlight=False, width=None if sys.stdout.isatty() else 10_000)
err = Console(stderr=True, highlight=False, soft_wrap=True)  # messages stay one line

ProjectOption = Annotated[
    Optional[Path],
    typer.Option("--project", "-p", help="Project directory (else $COADAPT_PROJECT, else search upwards)."),
]
JsonOption = Annotated[bool, typer.Option("--json", help="Print a JSON object on stdout.")]
AddressOption = Annotated[
    Optional[str],
    typer.Option(
        help="Ray cluster to join, HOST:PORT or ray://HOST:PORT [default: $RAY_ADDRESS, else a local Ray]."
    ),
]
WaitOption = Annotated[
    bool, typer.Option("--wait", help="Wait for another writer's lock instead of failing.")
]
MAX_ID = 2**63 - 1  # SQLite's largest integer: a larger design or episode id is a usage error
ReasonOption = Annotated[str, typer.Option(help="Why, for the lab notebook.")]
ForceOption = Annotated[
    bool, typer.Option("--force", help="Replace what is at --out though coadapt-lab did not write it.")
]
ParamOption = Annotated[Optional[list[str]], typer.Option("--param", help="NAME=VALUE in SI units (m, rad).")]


def _version(value: bool) -> None:
    if value:
        out.print(f"coadapt-lab {__version__}")
        raise typer.Exit()


@app.callback()
def main_options(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version.")
    ] = False,
) -> None:
    """Co-adapt a legged robot's body and controller, one physical prototype at a time."""


def print_json(data: Any) -> None:
    sys.stdout.write(json.dumps(data, indent=2, default=float) + "\n")


@contextmanager
def writing(project_path: Path | None, wait: bool) -> Iterator[Any]:
    """Open the project and hold its writer lock for the command."""
    from coadapt_lab.project.directory import open_project

    with open_project(project_path) as project:
        try:
            with project.lock(wait=wait):
                yield project
        except (OSError, sqlite3.DatabaseError) as exc:
            message = write_failure(exc, project.root)
            if message is None:
                raise
            raise LabError(
                f"{message}: the command stopped and what it did not report was rolled back; "
                "fix it (free space) and run the same command again"
            ) from None


def parse_params(pairs: list[str] | None, option: str = "--param") -> dict[str, str]:
    params: dict[str, str] = {}
    for pair in pairs or []:
        name, sep, value = pair.partition("=")
        if not sep or not name.strip():
            raise InvalidDesign(f"{option} {pair!r}: expected NAME=VALUE")
        if name.strip() in params:
            raise InvalidDesign(f"{option} {name.strip()} is given twice: expected each once")
        params[name.strip()] = value.strip()
    return params


@contextmanager
def progress_bar(description: str, quiet: bool) -> Iterator[Any]:
    """A rich progress bar on stderr; silent under --json or when stderr is not a terminal."""
    with progress_bars((description,), quiet) as (update,):
        yield update


@contextmanager
def progress_bars(descriptions: tuple[str, ...], quiet: bool) -> Iterator[list[Any]]:
    """One progress bar per description, one update(done, total) each (progress_bar's rules)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err,
        disable=quiet or not err.is_terminal,
        transient=False,
    ) as progress:

        def updater(task: Any) -> Any:
            def update(done: int, total: int) -> None:
                progress.update(task, completed=done, total=total)

            return update

        yield [updater(progress.add_task(description, total=None)) for description in descriptions]
