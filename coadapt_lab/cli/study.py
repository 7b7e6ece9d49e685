"""`study init | run | status | report`: simulated studies on Ray."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from coadapt_lab.cli.app import (
    AddressOption,
    ForceOption,
    JsonOption,
    err,
    out,
    parse_params,
    print_json,
    study_app,
)

# studies -----------------------------------------------------------------------------------
StudyDir = Annotated[Path, typer.Argument(help="Study folder.")]


@study_app.command("init")
def study_init(
    directory: Annotated[Path, typer.Argument(help="New study folder.")],
    robot: Annotated[str, typer.Option(help="Robot description (as for init).")] = "daisy",
    strategies: Annotated[str, typer.Option(help="Comma-separated: q, sim, random.")] = "q,sim,random",
    seeds: Annotated[str, typer.Option(help="Comma-separated project seeds.")] = "0,1",
    preset: Annotated[str, typer.Option(help="Every member's preset: study, quick or paper.")] = "study",
    designs: Annotated[int, typer.Option(min=1, help="Designs each member runs to.")] = 6,
    set_: Annotated[
        Optional[list[str]],
        typer.Option("--set", help="SECTION.KEY=VALUE in every member's coadapt.toml (repeatable)."),
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Create a study folder: one ordinary project per strategy and seed (DIR/q-seed0/, ...)."""
    from coadapt_lab.studies.study import init_study, parse_list

    study = init_study(
        directory,
        robot,
        parse_list(strategies, "strategies"),
        parse_list(seeds, "seeds", int),
        preset,
        designs,
        parse_params(set_),
    )
    if as_json:
        print_json({"study": str(study.root), "members": [m.name for m in study.members]})
        return
    out.print(
        f"Initialised study {study.root}: {len(study.members)} members ({', '.join(m.name for m in study.members)})"
    )
    err.print(f"Next: coadapt-lab study run {study.root}")


@study_app.command("run")
def study_run(
    directory: StudyDir,
    address: AddressOption = None,
    cpus_per_member: Annotated[int, typer.Option(min=1, help="CPUs (and torch threads) per member.")] = 1,
    record: Annotated[bool, typer.Option("--record", help="Write the members' rerun recordings.")] = False,
) -> None:
    """Run every unfinished member to the study's designs, in parallel on Ray; run it again to
    continue after a stop (each member continues where its project stands)."""
    from coadapt_lab.studies.runner import run_study
    from coadapt_lab.studies.study import open_study

    study = open_study(directory)
    try:
        report = run_study(study, address, cpus_per_member, record, say=lambda m: err.print(m, markup=False))
    except KeyboardInterrupt:
        err.print(
            f"interrupted: every member keeps what it stored; run `coadapt-lab study run {study.root}` to continue",
            markup=False,
        )
        raise typer.Exit(130) from None
    out.print(
        f"{len(report.finished) + len(report.already_done)} of {len(study.members)} members done, "
        f"{len(report.failed)} failed"
    )
    if report.failed:
        for name, message in report.failed:
            err.print(f"error: {name}: {message}", markup=False, soft_wrap=True)
        raise typer.Exit(1)


@study_app.command("status")
def study_status(directory: StudyDir, as_json: JsonOption = False) -> None:
    """Each member's state (done, running, failed, stopped, waiting), designs and episodes."""
    from coadapt_lab.studies.study import member_status, open_study

    study = open_study(directory)
    rows = [member_status(study, member) for member in study.members]
    if as_json:
        print_json({"study": str(study.root), "designs": study.designs, "members": rows})
        return
    table = Table("member", "strategy", "seed", "state", "designs", "episodes")
    for r in rows:
        table.add_row(
            r["member"], r["strategy"], str(r["seed"]), r["state"], f"{r['designs_done']}/{r['designs']}",
            str(r["episodes"]),
        )  # fmt: skip
    out.print(table)
    for r in rows:
        if r["error"]:
            out.print(f"{r['member']} failed: {r['error']}", markup=False, soft_wrap=True)


@study_app.command("report")
def study_report(
    directory: StudyDir,
    out_dir: Annotated[Optional[Path], typer.Option("--out", help="Folder (default: DIR/report).")] = None,
    force: ForceOption = False,
    as_json: JsonOption = False,
) -> None:
    """Write the comparison: best evaluation per design index by strategy (mean and std over
    seeds), the cost of design selection, the designs chosen (PNGs, study.md, study.json)."""
    from coadapt_lab.files import folder_holding, refuse_overlap, refuse_replacing
    from coadapt_lab.studies.report import write_study_report
    from coadapt_lab.studies.study import STUDY_FILE, open_study

    study = open_study(directory)
    folder = out_dir or study.root / "report"
    owned = {STUDY_FILE: study.root / STUDY_FILE, **{m.name: m.path for m in study.members}}
    refuse_overlap(folder, owned, "study", f"{STUDY_FILE} and the member projects")
    refuse_replacing(
        folder, folder_holding("study.md"), force, folder=True
    )  # it writes its files into the folder
    written, summary = write_study_report(study, folder)
    if as_json:
        print_json(summary)
    else:
        out.print(f"wrote {len(written)} files to {written[0].parent}; open {written[-1]}", soft_wrap=True)
