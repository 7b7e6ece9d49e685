"""`episode template | from-csv | list | quarantine | restore | remove`: the stored episodes and
the file format of trials recorded on a robot."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.table import Table

from coadapt_lab.cli.app import (
    MAX_ID,
    ForceOption,
    JsonOption,
    ProjectOption,
    ReasonOption,
    WaitOption,
    episode_app,
    out,
    print_json,
    writing,
)
from coadapt_lab.errors import LabError


@episode_app.command("template")
def episode_template(
    out_path: Annotated[Path, typer.Option("--out", help="File to write (.npz).")] = Path(
        "episode-template.npz"
    ),
    force: ForceOption = False,
    project: ProjectOption = None,
) -> None:
    """Write an example episode file (a short scripted walk of the simulated robot) in the
    current format, to check a recording pipeline against."""
    from coadapt_lab.files import is_episode_file, refuse_replacing
    from coadapt_lab.project.directory import open_project
    from coadapt_lab.trials.ingest import write_template

    with open_project(project) as opened:
        opened.refuse_own_paths(out_path)
        refuse_replacing(out_path, is_episode_file, force)
        write_template(opened, out_path)
    out.print(f"wrote {out_path} (format described in docs/episode-format.md)")


@episode_app.command("from-csv")
def episode_from_csv_command(
    csv_path: Annotated[Path, typer.Argument(help="CSV of a logged trial (docs/episode-csv.md).")],
    out_path: Annotated[Path, typer.Option("--out", help="Episode file to write (.npz).")],
    design: Annotated[
        Optional[int],
        typer.Option(min=1, max=MAX_ID, help="The design it ran on (default: the current design)."),
    ] = None,
    terminated: Annotated[
        bool,
        typer.Option(
            "--terminated", help="The robot fell or flipped: the task failed (no bootstrap after it)."
        ),
    ] = False,
    truncated: Annotated[
        Optional[str],
        typer.Option(
            "--truncated",
            metavar="REASON",
            help="Stopped early (a safety stop, by hand), and why; kept in the metadata.",
        ),
    ] = None,
    purpose: Annotated[
        str,
        typer.Option(help="train, or eval: a deterministic evaluation (it ranks designs; not trained on)."),
    ] = "train",
    force: ForceOption = False,
    project: ProjectOption = None,
) -> None:
    """Turn a trial logged as CSV (time, joint positions, targets, base pose) into an episode
    file on the project's control rate; then ingest-episodes it. Without --terminated or
    --truncated the trial ran to its time limit."""
    from coadapt_lab.episodes.episode_csv import csv_metadata, episode_from_csv, write_checked
    from coadapt_lab.episodes.episode_file import PURPOSES
    from coadapt_lab.files import is_episode_file, refuse_replacing
    from coadapt_lab.project.directory import open_project
    from coadapt_lab.robots.model import RobotModel

    if purpose not in PURPOSES:
        raise typer.BadParameter(
            f"{purpose!r}: expected one of {', '.join(PURPOSES)}", param_hint="--purpose"
        )
    if terminated and truncated is not None:
        raise typer.BadParameter(
            "a trial either failed (--terminated) or was stopped (--truncated), not both"
        )
    if truncated is not None and not truncated.strip():
        raise typer.BadParameter(
            "expected the reason it was stopped, e.g. 'e-stop: a leg caught the cable'",
            param_hint="--truncated",
        )
    if purpose == "eval" and truncated is not None:
        raise LabError(
            "an evaluation stopped early would rank the design unfairly: import it as a training trial "
            "(--purpose train) or evaluate again"
        )
    with open_project(project) as opened:
        opened.refuse_own_paths(out_path)
        refuse_replacing(out_path, is_episode_file, force)
        row = opened.store.design_or_current(design)
        robot = opened.config.project.robot
        model = RobotModel(opened.built_design(row), robot)
        hz, layout = opened.config.sim.control_hz, opened.episode_layout()
        episode = episode_from_csv(csv_path, model, hz, opened.config.task, terminated, layout.max_steps)
        metadata = csv_metadata(robot, row.id, csv_path, purpose, truncated)
        write_checked(csv_path, out_path, episode, metadata, layout, opened.config.task)
    out.print(f"wrote {out_path}: {episode.n_steps} steps at {hz:g} Hz for {row.label}")


KeepNetworksOption = Annotated[
    bool,
    typer.Option(
        "--keep-networks",
        help="Keep the networks as they are, though trained on the episode (else they are trained again without it).",
    ),
]


@episode_app.command("list")
def episode_list(
    design: Annotated[
        Optional[int], typer.Option(min=1, max=MAX_ID, help="Only this design's episodes.")
    ] = None,
    quarantined: Annotated[
        bool, typer.Option("--quarantined", help="The quarantined episodes instead.")
    ] = False,
    project: ProjectOption = None,
    as_json: JsonOption = False,
) -> None:
    """List the stored episodes (or the quarantined ones) with their figures."""
    from coadapt_lab.project.directory import open_project

    with open_project(project) as opened:
        if quarantined:
            rows = [r for r in opened.store.quarantined() if design is None or r["design_id"] == design]
        else:
            rows = [
                {
                    "id": e.id,
                    "design_id": e.design_id,
                    "purpose": e.purpose,
                    "n_steps": e.n_steps,
                    "return": e.episode_return,
                    "source": e.source,
                    "created_at": e.created_at,
                    "forward_m": e.walk.forward_m if e.walk else None,
                    "fell": e.fell,
                }  # fmt: skip
                for e in opened.store.episode_summaries(design)
            ]
    if as_json:
        print_json(rows)
        return
    last = ("quarantined", "quarantine_reason") if quarantined else ("forward_m", "fell")
    table = Table("episode", "design", "purpose", "steps", "return", "source", *last)
    for r in rows:
        tail = [r["quarantined_at"], r["quarantine_reason"] or ""] if quarantined else [
            "-" if r["forward_m"] is None else f"{r['forward_m']:.3f} m", "FELL" if r["fell"] else ""
        ]  # fmt: skip
        table.add_row(
            f"episode-{r['id']:04d}", f"design-{r['design_id']:04d}", r["purpose"], str(r["n_steps"]),
            f"{r['return']:.2f}", r["source"], *tail,
        )  # fmt: skip
    out.print(table)


@episode_app.command("quarantine")
def episode_quarantine(
    episode_id: Annotated[int, typer.Argument(min=1, max=MAX_ID, help="Episode id (7 for episode-0007).")],
    reason: ReasonOption = "",
    keep_networks: KeepNetworksOption = False,
    project: ProjectOption = None,
    wait: WaitOption = False,
    as_json: JsonOption = False,
) -> None:
    """Take a bad episode out of training, evaluations and reports; it stays in the database
    (`episode restore` puts it back)."""
    from coadapt_lab.trials.quarantine import quarantine

    with writing(project, wait) as opened:
        change = quarantine(opened, episode_id, reason, keep_networks)
    _report_change(change, as_json)


@episode_app.command("restore")
def episode_restore(
    episode_id: Annotated[int, typer.Argument(min=1, max=MAX_ID, help="A quarantined episode's id.")],
    keep_networks: KeepNetworksOption = False,
    project: ProjectOption = None,
    wait: WaitOption = False,
    as_json: JsonOption = False,
) -> None:
    """Put a quarantined episode back where it was."""
    from coadapt_lab.trials.quarantine import restore

    with writing(project, wait) as opened:
        change = restore(opened, episode_id, keep_networks)
    _report_change(change, as_json)


@episode_app.command("remove")
def episode_remove(
    episode_id: Annotated[int, typer.Argument(min=1, max=MAX_ID, help="Episode id, stored or quarantined.")],
    yes: Annotated[
        bool, typer.Option("--yes", help="Confirm: the episode's data is deleted for good.")
    ] = False,
    reason: ReasonOption = "",
    keep_networks: KeepNetworksOption = False,
    project: ProjectOption = None,
    wait: WaitOption = False,
    as_json: JsonOption = False,
) -> None:
    """Delete an episode for good (its arrays and recording); `episode quarantine` keeps it instead."""
    from coadapt_lab.trials.quarantine import remove

    if not yes:
        raise LabError(
            f"episode remove deletes episode-{episode_id:04d} for good: add --yes, or quarantine it instead"
        )
    with writing(project, wait) as opened:
        change = remove(opened, episode_id, reason, keep_networks)
    _report_change(change, as_json)


def _report_change(change: Any, as_json: bool) -> None:
    if as_json:
        print_json(change.as_dict())
    else:
        out.print(change.describe(), markup=False, soft_wrap=True)
