"""`export-policy`: a design's policy for the robot's own controller."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from coadapt_lab.cli.app import MAX_ID, ForceOption, ProjectOption, app, err, out


@app.command("export-policy")
def export_policy_command(
    out_path: Annotated[Path, typer.Option("--out", help="File to write.")],
    design: Annotated[
        Optional[int], typer.Option(min=1, max=MAX_ID, help="Design id (default: the current design).")
    ] = None,
    fmt: Annotated[str, typer.Option("--format", help="onnx or torchscript.")] = "onnx",
    population: Annotated[
        bool,
        typer.Option(
            "--population",
            help="The population policy for the design (its first trials; no episodes needed).",
        ),
    ] = False,
    individual: Annotated[
        bool, typer.Option("--individual", help="The design's own policy (after its first trials).")
    ] = False,
    stochastic: Annotated[
        bool,
        typer.Option(
            "--stochastic", help="Explore as the learner's training trials do: the controller feeds noise."
        ),
    ] = False,
    seed: Annotated[int, typer.Option(min=0, help="The noise's seed, with --stochastic.")] = 0,
    force: ForceOption = False,
    project: ProjectOption = None,
) -> None:
    """Write the policy a design's next trial should use (the population policy for its first
    trials, then its own; --population or --individual to choose) for the robot's controller:
    rate-limited targets, deterministic unless --stochastic; the JSON beside it says how to run it."""
    from coadapt_lab.files import is_policy_file, is_policy_sidecar, refuse_replacing
    from coadapt_lab.learn.export_policy import export_design_policy
    from coadapt_lab.project.directory import open_project

    if population and individual:
        raise typer.BadParameter("give --population or --individual, not both")
    choice = "population" if population else "individual" if individual else "next"
    with open_project(project) as opened:
        beside = out_path.with_name(out_path.name + ".json")
        for path, written_by_us in ((out_path, is_policy_file), (beside, is_policy_sidecar)):
            opened.refuse_own_paths(path)
            refuse_replacing(path, written_by_us, force)
        sidecar = export_design_policy(opened, design, fmt, out_path, choice, seed if stochastic else None)
    described = json.loads(sidecar.read_text())
    if not described["trained"]:
        err.print(
            "warning: no networks are trained yet: this is the untrained policy the first trials start from"
        )
    nxt = described["next_trial"]
    which = f"the {'stochastic' if stochastic else 'deterministic'} {described['policy']} policy"
    advice = (
        "the one its next training trial uses"
        if nxt["policy"] == described["policy"]
        else f"its next training trial uses the {nxt['policy']} policy"
    )
    out.print(
        f"wrote {out_path} and {sidecar}: {which} of design-{described['design_id']:04d}; {advice} "
        f"(trial {nxt['number']}; the first {nxt['population_policy_episodes']} use the population policy)"
    )
