"""`export-policy`: a design's policy for the robot's own controller."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from coadapt_lab.cli.app import ProjectOption, app, err, out


@app.command("export-policy")
def export_policy_command(
    out_path: Annotated[Path, typer.Option("--out", help="File to write.")],
    design: Annotated[Optional[int], typer.Option(help="Design id (default: the current design).")] = None,
    fmt: Annotated[str, typer.Option("--format", help="onnx or torchscript.")] = "onnx",
    population: Annotated[
        bool,
        typer.Option(
            "--population",
            help="The population policy for the design (its first trials; no episodes needed).",
        ),
    ] = False,
    project: ProjectOption = None,
) -> None:
    """Write a design's deterministic policy for the robot's controller (rate-limited targets;
    the JSON beside it says how to run it)."""
    from coadapt_lab.learn.export_policy import export_design_policy
    from coadapt_lab.project.directory import open_project

    with open_project(project) as opened:
        sidecar = export_design_policy(opened, design, fmt, out_path, population)
    if not json.loads(sidecar.read_text())["trained"]:
        err.print(
            "warning: no networks are trained yet: this is the untrained policy the first trials start from"
        )
    out.print(f"wrote {out_path} and {sidecar}")
