"""`view` and `report`: the recordings in rerun and the project report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from coadapt_lab.cli.app import MAX_ID, ForceOption, ProjectOption, app, err, out
from coadapt_lab.errors import LabError


@app.command()
def view(
    design: Annotated[
        Optional[int], typer.Option(min=1, max=MAX_ID, help="All recorded episodes of this design.")
    ] = None,
    episode: Annotated[Optional[int], typer.Option(min=1, max=MAX_ID, help="One recorded episode.")] = None,
    proposals: Annotated[bool, typer.Option("--proposals", help="The proposals recording.")] = False,
    compare: Annotated[
        Optional[tuple[int, int]],
        typer.Option(
            min=1,
            max=MAX_ID,
            help="Two designs' best evaluations side by side (written to recordings/compare-*.rrd).",
        ),
    ] = None,
    print_only: Annotated[
        bool, typer.Option("--print", help="Print the viewer command and the files instead of spawning it.")
    ] = False,
    project: ProjectOption = None,
) -> None:
    """Open the rerun viewer on the project's recordings (no lock needed)."""
    import shlex
    import subprocess

    from coadapt_lab.project.directory import open_project
    from coadapt_lab.review.recording import record_comparison, recordings_to_view, viewer_command

    with open_project(project) as opened:
        if compare is not None:  # a derived file under recordings/, written without the lock
            if opened.read_only:
                raise LabError(f"{opened.root} is read-only: --compare writes its comparison recording there")
            files = [record_comparison(opened, compare)]
        else:
            files = recordings_to_view(opened, design, episode, proposals)
    command = viewer_command(files)
    if print_only:
        out.print(shlex.join(command), markup=False, soft_wrap=True)
        return
    try:
        subprocess.Popen(
            command, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
    except OSError as exc:
        raise LabError(f"cannot start the rerun viewer ({exc}); use --print for the command") from None
    err.print(f"opened {len(files)} recording(s) in the rerun viewer")


@app.command()
def report(
    out_dir: Annotated[
        Optional[Path], typer.Option("--out", help="Folder (default: <project>/report).")
    ] = None,
    force: ForceOption = False,
    project: ProjectOption = None,
) -> None:
    """Write PNG plots (best evaluation per design, learning curves, parameters, design space) and
    report.md."""
    from coadapt_lab.files import folder_holding, refuse_replacing
    from coadapt_lab.project.directory import open_project
    from coadapt_lab.review.report import write_report

    with open_project(project) as opened:
        folder = out_dir or opened.root / "report"
        opened.refuse_own_paths(folder)
        refuse_replacing(
            folder, folder_holding("report.md"), force, folder=True
        )  # it writes its files into the folder
        written = write_report(opened, folder)
    out.print(f"wrote {len(written)} files to {written[0].parent}; open {written[-1]}", soft_wrap=True)
