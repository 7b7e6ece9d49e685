"""Commands for the project itself: init, status, and the installed adapters."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from coadapt_lab.cli.app import JsonOption, ProjectOption, app, err, out, print_json


@app.command()
def init(
    directory: Annotated[Path, typer.Argument(help="New project directory.")],
    robot: Annotated[
        str, typer.Option(help="Robot description: hardware/NAME or $COADAPT_LAB_ROBOTS/NAME.")
    ] = "daisy",
    seed: Annotated[int, typer.Option(min=0, help="Project seed: every random choice derives from it.")] = 0,
    preset: Annotated[
        str, typer.Option(help="paper (the paper's budgets), quick or study (a simulated study's member).")
    ] = "paper",
    as_json: JsonOption = False,
) -> None:
    """Create a project: coadapt.toml, coadapt.db, networks/, parts/, recordings/."""
    from coadapt_lab.project.directory import init_project

    with init_project(directory, robot=robot, seed=seed, preset=preset) as project:
        if as_json:
            print_json({"project": str(project.root), "robot": robot, "seed": seed, "preset": preset})
        else:
            out.print(f"Initialised {robot} project in {project.root} (seed {seed}, preset {preset})")
            err.print(f"Next: coadapt-lab next-design -p {project.root}")


@app.command()
def status(project: ProjectOption = None, as_json: JsonOption = False) -> None:
    """Show the project: robot, seed, designs with their episodes and best evaluations, totals."""
    from coadapt_lab.project.directory import (
        best_design,
        headline,
        open_project,
        short_headline,
        status_report,
    )

    with open_project(project) as opened:
        report = status_report(opened)
    if as_json:
        print_json(report)
        return
    out.print(
        f"[bold]{report['project']}[/]  robot {report['robot']}  seed {report['seed']}  "
        f"preset {report['preset']}"
    )
    table = Table("design", "origin", "status", "episodes/budget", "best evaluation", "fell", "predicted")
    for d in report["designs"]:  # type: ignore[union-attr]
        marker = " *" if d["id"] == report["current_design"] else ""
        evaluation = d["best_evaluation"]
        table.add_row(
            d["label"] + marker,
            d["origin"],
            d["status"],
            f"{d['episodes']}/{d['episode_budget']}",
            short_headline(evaluation),
            "-" if evaluation is None else f"{evaluation['evaluations_fell']}/{evaluation['evaluations']}",
            "-" if d["predicted_objective"] is None else f"{d['predicted_objective']:.2f}",
        )
    out.print(table)
    best = best_design(report["designs"])  # type: ignore[arg-type]
    if best:
        out.print(f"best design: {best['label']} ({headline(best['best_evaluation'])})")
    totals = report["totals"]
    out.print(
        f"{totals['designs']} designs, {totals['episodes']} episodes, "  # type: ignore[index]
        f"{totals['transitions']} transitions, {totals['checkpoints']} checkpoints"  # type: ignore[index]
    )


@app.command()
def adapters(as_json: JsonOption = False) -> None:
    """List the hardware adapters installed (entry-point group coadapt_lab.adapters)."""
    from coadapt_lab.adapters.registry import available_adapters

    found = available_adapters()
    if as_json:
        print_json(found)
        return
    table = Table("name", "provided by")
    for name, target in found.items():
        table.add_row(name, target)
    out.print(table)
