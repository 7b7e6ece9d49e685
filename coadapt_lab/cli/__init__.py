"""The `coadapt-lab` command line: parse, open the project, call the library, render.

Exit codes: 0 success; 1 a user error (one line on stderr); 2 a usage error; 130 interrupted.
Data goes to stdout, progress and messages to stderr. NO_COLOR is honoured.
"""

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
from rich.table import Table

from coadapt_lab import __version__
from coadapt_lab.errors import InvalidDesign, LabError, write_failure
from coadapt_lab.robots.description import RobotDescription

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
ReasonOption = Annotated[str, typer.Option(help="Why, for the lab notebook.")]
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


# commands ----------------------------------------------------------------------------------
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


@design_app.command("add")
def design_add(
    param: ParamOption = None,
    json_file: Annotated[
        Optional[Path], typer.Option("--json", help="JSON file: {name: value} in SI units.")
    ] = None,
    project: ProjectOption = None,
    wait: WaitOption = False,
) -> None:
    """Record a manual design (a prototype the lab built by its own choice) and make it current.
    Warns when the design cannot stand and hold a tripod (`coadapt_lab.robots.support`)."""
    from coadapt_lab.project.directory import start_design
    from coadapt_lab.robots.support import check_support

    with writing(project, wait) as opened:
        space = opened.design_space
        if json_file is not None:
            try:
                text = json_file.read_text(encoding="utf-8")
            except OSError as exc:
                raise InvalidDesign(f"{json_file}: cannot read ({exc.strerror})") from None
            try:
                design = space.from_json(text)
            except InvalidDesign as exc:
                raise InvalidDesign(f"{json_file}: {exc}") from None
        else:
            design = space.from_mapping(parse_params(param), base=space.original())
        checks = opened.description.stands_on_feet and opened.config.proposal.support_check
        support = (
            check_support(design, opened.config.project.robot, opened.config.proposal.min_clearance)
            if checks
            else None
        )
        replaced = opened.store.current_design()
        near = _near_infeasible(opened, design.vector)
        design_id = start_design(opened, design.as_dict(), "manual")
        fate = opened.store.design(replaced.id).status if replaced is not None else ""
    out.print(f"design-{design_id:04d} recorded (manual)")
    if replaced is not None:
        err.print(
            f"{replaced.label} is no longer the current design ({fate}); design-{design_id:04d} is",
            markup=False,
        )
    for message in near:
        err.print(f"warning: {message}", markup=False)
    if support is not None and not support.stands:
        err.print(
            f"warning: design-{design_id:04d} cannot carry itself: {support.reason} "
            f"(torque margin {support.torque_margin:.2f})",
            markup=False,
        )


def _near_infeasible(opened: Any, vector: Any) -> list[str]:
    """Warnings for each infeasible design within proposal.infeasible_distance of `vector`."""
    import numpy as np

    space, keep_out = opened.design_space, opened.config.proposal.infeasible_distance
    found = []
    for row in opened.store.designs():
        if row.status != "infeasible":
            continue
        distance = float(
            np.linalg.norm(
                space.to_unit(vector) - space.to_unit(space.from_mapping(row.effective_params).vector)
            )
        )
        if distance < keep_out:
            found.append(
                f"within the keep-out of infeasible {row.label} ({row.status_reason or 'no reason given'}): "
                f"scaled distance {distance:.3f} < proposal.infeasible_distance {keep_out:g}"
            )
    return found


@design_app.command("show")
def design_show(
    design_id: Annotated[int, typer.Argument(help="Design id (7 for design-0007).")],
    project: ProjectOption = None,
    as_json: JsonOption = False,
) -> None:
    """Show one design: its parameters (mm and degrees), origin, status and episodes."""
    from coadapt_lab.project.directory import best_evaluation_report, headline, open_project

    with open_project(project) as opened:
        row = opened.store.design(design_id)
        opened_space = opened.design_space
        design = opened_space.from_mapping(row.params)
        n_episodes, n_transitions, best = opened.store.counts().get(design_id, (0, 0, None))
        evaluation = best_evaluation_report(opened.store, opened.config.sim.control_hz).get(design_id)
    if as_json:
        print_json(
            {
                "id": row.id,
                "label": row.label,
                "origin": row.origin,
                "status": row.status,
                "status_reason": row.status_reason,
                "params": row.params,
                "as_built": row.as_built,
                "as_built_settings": row.as_built_settings,
                "segment_masses": row.segment_masses,
                "predicted_objective": row.predicted_objective,
                "proposer": row.proposer,
                "episodes": n_episodes,
                "transitions": n_transitions,
                "best_return": best,
                "best_evaluation": evaluation,
            }
        )
        return
    out.print(
        f"[bold]{row.label}[/]  {row.origin}  {row.status}"
        + (f" ({row.status_reason})" if row.status_reason else "")
    )
    columns = ["parameter", "proposed", "SI"]
    built = None
    if row.as_built is not None:  # the prototype as measured: what the networks see
        built = opened_space.from_mapping(row.as_built)
        columns += ["as built", "as built SI"]
    table = Table(*columns)
    for i, ((name, shown), value) in enumerate(zip(design.display(), design.values)):
        cells = [name, shown, f"{value:.6g}"]
        if built is not None:
            cells += [built.display()[i][1], f"{built.values[i]:.6g}"]
        table.add_row(*cells)
    out.print(table)
    for target, value in sorted(row.as_built_settings.items()):
        unit = "m" if target.endswith(".length") else "rad"
        out.print(f"as built, measured on its own: {target} = {value:.6g} {unit}")
    for link, record in sorted(row.segment_masses.items()):
        out.print(f"segment mass: {link} = {record['kg']:.3f} kg ({record['source']})")
    out.print(f"{n_episodes} training episodes; best evaluation: {headline(evaluation)}")


@design_app.command("abandon")
def design_abandon(
    design_id: Annotated[int, typer.Argument(help="Design id.")],
    infeasible: Annotated[
        bool, typer.Option("--infeasible", help="It cannot be built or cannot stand: never propose near it.")
    ] = False,
    reason: ReasonOption = "",
    project: ProjectOption = None,
    wait: WaitOption = False,
) -> None:
    """Mark a design abandoned (or infeasible)."""
    from coadapt_lab.review.recording import refresh_proposals

    with writing(project, wait) as opened:
        status_name = "infeasible" if infeasible else "abandoned"
        with opened.store.db.atomic():
            opened.store.set_design_status(design_id, status_name, reason or None)
            opened.store.log_event(
                "design abandon", f"design-{design_id:04d} {status_name}", {"reason": reason}
            )
        refresh_proposals(opened)
    out.print(f"design-{design_id:04d} marked {status_name}")


@design_app.command("as-built")
def design_as_built(
    design_id: Annotated[int, typer.Argument(help="Design id.")],
    param: ParamOption = None,
    single: Annotated[
        Optional[list[str]],
        typer.Option(
            "--set",
            help="TARGET=VALUE: one length or offset measured on its own, e.g. leg1/upper.length=0.251 (m, rad).",
        ),
    ] = None,
    mass: Annotated[
        Optional[list[str]],
        typer.Option("--mass", help="LINK=KG: a fabricated segment weighed as built, e.g. leg1/upper=0.41."),
    ] = None,
    force: Annotated[bool, typer.Option(help="Accept values beyond the as-built tolerance.")] = False,
    project: ProjectOption = None,
    wait: WaitOption = False,
) -> None:
    """Record what a built prototype measures: a parameter as a whole (--param), one leg's
    length or offset on its own (--set), a segment's weight (--mass). The simulation builds the
    prototype from the record from now on; the learner sees its design vector (each parameter the
    mean of what its legs measure). Values recorded before and not measured again stay."""
    from coadapt_lab.fabrication.as_built import updated_record
    from coadapt_lab.review.recording import refresh_proposals

    with writing(project, wait) as opened:
        row = opened.store.design(design_id)
        if not (param or single or mass):
            raise InvalidDesign("design as-built: give what was measured with --param, --set or --mass")
        record = updated_record(
            opened,
            row,
            parse_params(param),
            parse_params(single, "--set"),
            parse_params(mass, "--mass"),
            force,
        )
        with opened.store.db.atomic():
            opened.store.set_as_built(design_id, record.params, record.settings)
            opened.store.set_segment_masses(design_id, record.masses)
            opened.store.log_event(
                "design as-built",
                f"{row.label} measured",
                {"as_built": record.params, "settings": record.settings, "segment_masses": record.masses},
            )
        refresh_proposals(opened)
    out.print(f"{row.label}: as-built record updated")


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


@app.command()
def train(
    updates: Annotated[
        int, typer.Option(min=0, help="Extra individual and population updates after catching up.")
    ] = 0,
    project: ProjectOption = None,
    wait: WaitOption = False,
    as_json: JsonOption = False,
) -> None:
    """Train on what is stored: every episode not yet trained on gets its round of updates
    (after an import with --no-train), then --updates K more of each network."""
    from coadapt_lab.learn.learner import Learner

    with writing(project, wait) as opened, progress_bar("training", as_json) as update:
        learner = Learner.open(opened)
        n_rounds = learner.catch_up(update)
        metrics = learner.extra_updates(updates) if updates else {}
        opened.store.log_event("train", f"{n_rounds} rounds, {updates} extra updates", metrics)
        result = {
            "rounds": n_rounds,
            "extra_updates": updates,
            "population_updates": learner.agent.population.n_updates,
            "individual_updates": learner.agent.individual.n_updates,
            "metrics": metrics,
        }
    if as_json:
        print_json(result)
    else:
        out.print(
            f"trained {n_rounds} episode rounds and {updates} extra updates; population "
            f"{result['population_updates']}, individual {result['individual_updates']} updates in all"
        )


def parse_fixed(pairs: list[str] | None) -> dict[str, float]:
    fixed = {}
    for name, value in parse_params(pairs).items():
        try:
            fixed[name] = float(value)
        except ValueError:
            raise InvalidDesign(f"--fix {name}={value!r}: expected a number in SI units") from None
    return fixed


@app.command("next-design")
def next_design(
    strategy: Annotated[
        Optional[str], typer.Option(help="q (the critic, default), sim (rollouts) or random.")
    ] = None,
    optimizer: Annotated[Optional[str], typer.Option(help="pso (default) or cmaes.")] = None,
    exploration: Annotated[Optional[str], typer.Option(help="random (default) or novelty.")] = None,
    fix: Annotated[
        Optional[list[str]], typer.Option("--fix", help="NAME=VALUE held fixed (SI units); repeatable.")
    ] = None,
    top_k: Annotated[int, typer.Option("--top-k", min=0, help="Alternatives to show.")] = 3,
    replace: Annotated[bool, typer.Option(help="Propose anew although a proposal is unfinished.")] = False,
    force: Annotated[bool, typer.Option(help="Exploit even if the critic has seen few episodes.")] = False,
    adapter: Annotated[
        Optional[str],
        typer.Option(help="Simulation adapter for --strategy sim [default: the robot's simulation]."),
    ] = None,
    workers: Annotated[
        Optional[int],
        typer.Option(
            min=0,
            help="Ray actors for --strategy sim's rollouts (0: serial) [default: every core where the rollouts repay Ray's start].",
        ),
    ] = None,
    address: AddressOption = None,
    no_record: Annotated[bool, typer.Option("--no-record", help="Do not update proposals.rrd.")] = False,
    project: ProjectOption = None,
    wait: WaitOption = False,
    as_json: JsonOption = False,
) -> None:
    """Propose the next prototype (Algorithm 1) and make it the current design."""
    with writing(project, wait) as opened:  # the lock first: a second writer is refused at once
        from coadapt_lab.propose.proposer import ProposalOptions, propose_next
        from coadapt_lab.review.recording import record_proposals, recording_on

        config = opened.config.proposal
        options = ProposalOptions(
            strategy=_choice("--strategy", strategy or config.strategy, ("q", "sim", "random")),
            optimizer=_choice("--optimizer", optimizer or config.optimizer, ("pso", "cmaes")),
            exploration=_choice("--exploration", exploration or config.exploration, ("random", "novelty")),
            fixed=parse_fixed(fix),
            top_k=top_k,
            replace=replace,
            force=force,
            adapter=adapter,
            workers=workers,
            address=address,
        )
        with progress_bar("searching designs", as_json) as update:
            proposal = propose_next(opened, options, update)
        if not proposal.reused and recording_on(opened, not no_record):
            record_proposals(opened)
        report = proposal.as_dict(opened)
    if as_json:
        print_json(report)
        return
    _print_proposal(report, opened.description)


def _choice(option: str, value: str, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise typer.BadParameter(f"{value!r}: expected one of {', '.join(allowed)}", param_hint=option)
    return value


def _objective(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _print_proposal(report: dict[str, Any], description: RobotDescription) -> None:
    verb = (
        "is still the proposal (no episodes yet; --replace for a new one)" if report["reused"] else "proposed"
    )
    strategy = report.get("strategy", report["origin"])
    how = report["origin"] if strategy == report["origin"] else f"{report['origin']}, by {strategy}"
    out.print(f"[bold]{report['label']}[/] {verb}: {how}")
    alternatives = report.get("alternatives", [])
    table = Table("parameter", report["label"], *[f"alt {i + 1}" for i in range(len(alternatives))])
    for name, shown in report["display"].items():
        table.add_row(name, shown, *[a["display"][name] for a in alternatives])
    table.add_row(
        "predicted objective",
        _objective(report["predicted_objective"]),
        *[_objective(a["predicted_objective"]) for a in alternatives],
    )
    out.print(table)
    current = report.get("current_design_objective")
    if current:
        out.print(
            f"current design-{current['design_id']:04d}: predicted {_objective(current['predicted_objective'])}"
        )
    if report.get("snapping_loss"):
        out.print(f"snapping to buildable values cost {report['snapping_loss']:.4f} of the objective")
    if not report["reused"] and strategy in ("q", "sim"):
        out.print(f"search took {report['seconds']:.1f} s")
    if report.get("warning"):
        err.print(f"warning: {report['warning']}", markup=False)
    if description.fabricated:
        err.print(f"Next: coadapt-lab export-parts {report['design_id']}, build it, then ingest-episodes")
    else:  # a simulated-only robot
        err.print(f"Next: coadapt-lab ingest-episodes --adapter {description.simulation}")


@app.command("export-parts")
def export_parts(
    design_id: Annotated[
        Optional[int], typer.Argument(help="Design id (default: the current design).")
    ] = None,
    out_dir: Annotated[
        Optional[Path], typer.Option("--out", help="Folder (default parts/design-NNNN).")
    ] = None,
    fmt: Annotated[str, typer.Option("--format", help="stl or 3mf.")] = "stl",
    mode: Annotated[
        str, typer.Option(help="solid (one printed part per segment) or tube (printed ends, cut tube).")
    ] = "solid",
    template: Annotated[
        Optional[Path], typer.Option(help="A leg-segment template instead of cad/leg_segment.toml.")
    ] = None,
    project: ProjectOption = None,
    as_json: JsonOption = False,
    wait: WaitOption = False,
) -> None:
    """Write fabrication meshes (mm) for every fabricated segment, the bill of materials
    (bom.csv, bom.md, bom.json) and assembly.glb, after checking that the parts go together.
    The segments' masses as exported go into the design's model (until they are weighed)."""
    from coadapt_lab.fabrication.as_built import record_exported_masses
    from coadapt_lab.fabrication.fabricate import SegmentTemplate, segment_masses, write_parts

    with writing(project, wait) as opened:
        row = opened.store.design_or_current(design_id)
        design = opened.design_space.from_mapping(row.params)
        folder = out_dir or opened.parts_dir / row.label
        parts, bom = write_parts(
            design, row.label, opened.config.project.robot, folder, fmt, mode, SegmentTemplate.load(template)
        )
        record_exported_masses(opened, row, segment_masses(parts), mode)
    too_big = sorted({r["part"] for r in bom["printed"] if not r["fits_bed"]})
    if too_big:
        err.print(f"warning: {', '.join(too_big)} do not fit the printer bed; try --mode tube")
    for problem in bom["assembly_problems"]:
        err.print(f"warning: assembly: {problem}", markup=False)
    if as_json:
        print_json({"design_id": row.id, "folder": str(folder), "format": fmt, **bom})
        return
    table = Table("part", "quantity", "ends", "centre-to-centre (mm)", "overall (mm)", "mass (kg)")
    for segment in bom["segments"]:
        table.add_row(
            segment["part"], str(segment["quantity"]), " / ".join(segment["ends"]),
            f"{segment['centre_to_centre_mm']:.2f}", f"{segment['overall_length_mm']:.2f}", f"{segment['mass_kg']:.3f}",
        )  # fmt: skip
    out.print(table)
    fasteners = ", ".join(
        f"{f['count']} x {f['item']}" + (f" {f['length_mm']:g} mm" if f["length_mm"] else "")
        for f in bom["fasteners"]
    )
    out.print(f"fasteners: {fasteners}")
    if bom["tube_stock"]:
        out.print(f"tube stock: {bom['tube_stock_total_mm']:g} mm in all (with kerf)")
    out.print(f"{row.label}: parts written to {folder}")


@app.command("ingest-episodes")
def ingest_episodes(
    files: Annotated[
        Optional[list[Path]], typer.Argument(help="Episode files (.npz) or folders of them.")
    ] = None,
    adapter: Annotated[Optional[str], typer.Option(help="Run trials on this adapter instead.")] = None,
    episodes: Annotated[int, typer.Option(min=1, help="Training episodes to run on the adapter.")] = 1,
    no_train: Annotated[bool, typer.Option("--no-train", help="Store only; train later.")] = False,
    no_record: Annotated[bool, typer.Option("--no-record", help="Write no rerun recordings.")] = False,
    resample: Annotated[
        bool,
        typer.Option("--resample", help="Files at another control rate: resample them to the project's."),
    ] = False,
    force: Annotated[
        bool,
        typer.Option(
            "--force",
            help="Take files at another control rate as they are, and design vectors beyond the as-built tolerance.",
        ),
    ] = False,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run",
            help="Run the whole trial loop on the adapter's stand-in (HEBI's imitation group for hebi-daisy); store nothing.",
        ),
    ] = False,
    yes: Annotated[
        bool, typer.Option("--yes", help="The pre-trial checklist of a real robot is confirmed.")
    ] = False,
    project: ProjectOption = None,
    wait: WaitOption = False,
    as_json: JsonOption = False,
) -> None:
    """Run trials on an adapter, or import episode files recorded on a robot; store and learn."""
    if bool(files) == bool(adapter):
        raise typer.BadParameter("give episode FILES or --adapter NAME (not both)")
    if (resample or force) and not files:
        raise typer.BadParameter("--resample and --force are for episode FILES")
    if (dry_run or yes) and not adapter:
        raise typer.BadParameter("--dry-run and --yes are for trials on an --adapter")
    if dry_run:
        from coadapt_lab.project.directory import open_project

        with open_project(project) as opened:
            _dry_run(opened, adapter, episodes, as_json)  # type: ignore[arg-type]
        return
    with writing(project, wait) as opened:
        if files:
            _import_files(
                opened, files, not no_train, no_record, as_json, "resample" if resample else "check", force
            )
        else:
            _run_trials(opened, adapter, episodes, not no_train, no_record, as_json, yes)  # type: ignore[arg-type]


def _import_files(
    opened: Any, files: list[Path], train: bool, no_record: bool, as_json: bool, rate: str, force: bool
) -> None:
    from coadapt_lab.review.recording import episode_recorder, refresh_proposals
    from coadapt_lab.trials.ingest import import_files

    with progress_bars(("importing", "training"), as_json) as (update, training):
        report = import_files(
            opened, files, train, on_stored=episode_recorder(opened, not no_record), progress=update,
            rate=rate, force=force, training=training,
        )  # fmt: skip
    if report.imported:
        refresh_proposals(opened, not no_record)
    if as_json:
        print_json(report.as_dict())
    else:
        for path, episode_id in report.imported:
            out.print(f"imported {path} as episode-{episode_id:04d}")
        for path, reason in report.skipped:
            out.print(f"skipped {path}: {reason}")
        out.print(
            f"{len(report.imported)} imported, {len(report.skipped)} skipped, {len(report.rejected)} rejected"
        )
    for _, message in report.rejected:
        err.print(f"error: {message}", markup=False, soft_wrap=True)
    if report.stopped:
        err.print(f"error: {report.stopped}", markup=False, soft_wrap=True)
    if report.rejected or report.stopped:
        raise typer.Exit(1)


def episode_line(entry: dict[str, Any]) -> str:
    """One stored trial, as the progress of ingest-episodes and run shows it."""
    return (
        f"episode-{entry['id']:04d} {entry['purpose']:5s} {entry['steps']:4d} steps  "
        f"return {entry['return']:8.2f}  ({entry['policy']} policy)"
    )


def _dry_run(opened: Any, adapter_name: str, n: int, as_json: bool) -> None:
    from coadapt_lab.adapters.registry import adapter_class, open_adapter
    from coadapt_lab.trials.ingest import dry_run_trials

    stand_in = getattr(adapter_class(adapter_name), "dry_run_adapter", adapter_name)
    adapter = open_adapter(stand_in, opened.config.project.robot, opened.config.sim)
    if not as_json:
        err.print(f"dry run of {adapter_name} on {stand_in}: nothing is stored or trained", markup=False)

    def show(result: dict[str, Any]) -> None:
        if as_json:
            return
        if not result["steps"]:
            err.print(f"trial {result['trial']}: no step taken ({result['stop_reason']})", markup=False)
            return
        stop = f", stopped: {result['stop_reason']}" if result["stop_reason"] else ""
        err.print(
            f"trial {result['trial']}: {result['steps']} steps, return {result['episode_return']:.2f}, "
            f"forward {result['forward_m']:.2f} m ({result['policy']} policy){stop}; a valid episode file",
            markup=False,
        )

    try:
        results = dry_run_trials(opened, adapter, stand_in, n, progress=show)
    finally:
        adapter.close()
    if as_json:
        print_json({"adapter": stand_in, "stored": False, "trials": results})
    else:
        out.print(f"dry run: {len(results)} trial{'s' * (len(results) != 1)} on {stand_in}, nothing stored")


def _confirm_checklist(opened: Any, adapter: Any, adapter_name: str, yes: bool) -> None:
    """Before a design's first trial on a real robot: the checklist, confirmed once."""
    from coadapt_lab.trials.checklist import checklist, confirmed, is_real_robot, record_confirmation

    row = opened.store.current_design()
    if row is None or not is_real_robot(adapter) or confirmed(opened, row, adapter_name):
        return
    if not yes and not sys.stdin.isatty():
        raise LabError(
            f"the pre-trial checklist of {row.label} is not confirmed: run at a terminal to answer it, "
            "or add --yes once every item holds (docs/hebi-daisy.md)"
        )
    err.print(f"Before the first trial of {row.label} on {adapter_name}, check that", markup=False)
    for item in checklist(opened, row, adapter):
        err.print(f"  [ ] {item}", markup=False, soft_wrap=True)
    if not yes:
        if not typer.confirm("Does every item hold?", err=True):
            raise LabError(f"the pre-trial checklist of {row.label} was not confirmed: no trial was run")
    record_confirmation(opened, row, adapter_name)


def _run_trials(
    opened: Any, adapter_name: str, n: int, train: bool, no_record: bool, as_json: bool, yes: bool
) -> None:
    from coadapt_lab.adapters.registry import open_adapter
    from coadapt_lab.review.recording import episode_recorder, refresh_proposals
    from coadapt_lab.trials.ingest import run_trials

    adapter = open_adapter(adapter_name, opened.config.project.robot, opened.config.sim)
    try:
        _confirm_checklist(opened, adapter, adapter_name, yes)
        with progress_bar(f"trials on {adapter_name}", as_json) as update:
            done = [0]

            def show(entry: dict[str, Any]) -> None:
                if entry["purpose"] == "train":
                    done[0] += 1
                    update(done[0], n)
                if not as_json:
                    err.print(episode_line(entry), markup=False)

            report = run_trials(
                opened,
                adapter,
                adapter_name,
                n,
                train,
                on_stored=episode_recorder(opened, not no_record),
                progress=show,
            )
    finally:
        adapter.close()
    refresh_proposals(opened, not no_record)
    if as_json:
        print_json({"episodes": report.episodes, "interrupted": report.interrupted is not None})
    else:
        trained = [e for e in report.episodes if e["purpose"] == "train"]
        out.print(
            f"{len(trained)} training episodes stored"
            + (f", best training return {max(e['return'] for e in trained):.2f}" if trained else "")
        )
    for repeat in report.repeats:
        err.print(f"note: {repeat}", markup=False)
    if report.interrupted:
        err.print(f"interrupted: {report.interrupted}; run the same command to continue", markup=False)
        raise typer.Exit(130)


@app.command()
def view(
    design: Annotated[Optional[int], typer.Option(help="All recorded episodes of this design.")] = None,
    episode: Annotated[Optional[int], typer.Option(help="One recorded episode.")] = None,
    proposals: Annotated[bool, typer.Option("--proposals", help="The proposals recording.")] = False,
    compare: Annotated[
        Optional[tuple[int, int]],
        typer.Option(
            help="Two designs' best evaluations side by side (written to recordings/compare-*.rrd)."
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


@episode_app.command("template")
def episode_template(
    out_path: Annotated[Path, typer.Option("--out", help="File to write (.npz).")] = Path(
        "episode-template.npz"
    ),
    project: ProjectOption = None,
) -> None:
    """Write an example episode file (a short scripted walk of the simulated robot) in the
    current format, to check a recording pipeline against."""
    from coadapt_lab.project.directory import open_project
    from coadapt_lab.trials.ingest import write_template

    with open_project(project) as opened:
        write_template(opened, out_path)
    out.print(f"wrote {out_path} (format described in docs/episode-format.md)")


@episode_app.command("from-csv")
def episode_from_csv_command(
    csv_path: Annotated[Path, typer.Argument(help="CSV of a logged trial (docs/episode-csv.md).")],
    out_path: Annotated[Path, typer.Option("--out", help="Episode file to write (.npz).")],
    design: Annotated[
        Optional[int], typer.Option(help="The design it ran on (default: the current design).")
    ] = None,
    terminated: Annotated[
        bool, typer.Option("--terminated", help="The trial ended in a safety stop (no bootstrap after it).")
    ] = False,
    project: ProjectOption = None,
) -> None:
    """Turn a trial logged as CSV (time, joint positions, targets, base pose) into an episode
    file on the project's control rate; then ingest-episodes it."""
    from coadapt_lab.episodes.episode_csv import csv_metadata, episode_from_csv
    from coadapt_lab.episodes.episode_file import write_episode_file
    from coadapt_lab.project.directory import open_project
    from coadapt_lab.robots.model import RobotModel

    with open_project(project) as opened:
        row = opened.store.design_or_current(design)
        robot = opened.config.project.robot
        model = RobotModel(opened.built_design(row), robot)
        hz = opened.config.sim.control_hz
        episode = episode_from_csv(csv_path, model, hz, opened.config.task, terminated)
    write_episode_file(out_path, episode, csv_metadata(robot, row.id, csv_path), hz, with_rewards=False)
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
    design: Annotated[Optional[int], typer.Option(help="Only this design's episodes.")] = None,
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
    episode_id: Annotated[int, typer.Argument(help="Episode id (7 for episode-0007).")],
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
    episode_id: Annotated[int, typer.Argument(help="A quarantined episode's id.")],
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
    episode_id: Annotated[int, typer.Argument(help="Episode id, stored or quarantined.")],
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


@app.command()
def run(
    adapter: Annotated[
        Optional[str],
        typer.Option(help="An adapter that mounts designs itself [default: the robot's simulation]."),
    ] = None,
    designs: Annotated[int, typer.Option(min=1, help="Stop once this many designs have their episodes.")] = 3,
    preset: Annotated[
        Optional[str], typer.Option(help="Create the project (-p DIR) with this preset if it does not exist.")
    ] = None,
    seed: Annotated[int, typer.Option(min=0, help="Seed of a project created here.")] = 0,
    no_record: Annotated[bool, typer.Option("--no-record", help="Write no rerun recordings.")] = False,
    project: ProjectOption = None,
    wait: WaitOption = False,
    as_json: JsonOption = False,
) -> None:
    """The main job: next-design -> export-parts -> ingest-episodes, until N designs are done.
    Resumable: run it again after an interruption and it continues where the project stands."""
    from coadapt_lab.project.directory import best_design, headline, status_report
    from coadapt_lab.trials.main_job import run_coadaptation

    if preset is not None:
        _create_if_missing(project, preset, seed)
    with writing(project, wait) as opened:
        if preset is not None and preset != opened.config.project.preset:
            raise LabError(
                f"{opened.root} was created with preset {opened.config.project.preset!r}, not {preset!r}"
            )

        def show(entry: dict[str, Any]) -> None:
            if not as_json:
                err.print("  " + episode_line(entry), markup=False)

        report = run_coadaptation(
            opened,
            adapter,
            designs,
            record=not no_record,
            say=lambda m: err.print(m, markup=False),
            on_episode=show,
        )
        summary = status_report(opened)
    if as_json:
        print_json(
            {
                "designs_done": report.designs_done,
                "episodes_run": report.episodes_run,
                "interrupted": report.interrupted is not None,
            }
        )
    else:
        out.print(f"{len(report.designs_done)} designs done, {report.episodes_run} episodes run now")
        best = best_design(summary["designs"])  # type: ignore[arg-type]
        if best:
            out.print(f"best so far: {best['label']} ({headline(best['best_evaluation'])})")
    if report.interrupted:
        err.print(
            f"interrupted: {report.interrupted}; every episode stored before it is kept; run the same "
            "command to continue",
            markup=False,
        )
        raise typer.Exit(130)


def _create_if_missing(project: Path | None, preset: str, seed: int) -> None:
    from coadapt_lab.project.directory import init_project, is_project

    if project is None:
        raise typer.BadParameter(
            "--preset creates a project: name its folder with -p DIR", param_hint="--preset"
        )
    if not is_project(project):
        with init_project(project, robot="daisy", seed=seed, preset=preset):
            err.print(f"created {project} (preset {preset}, seed {seed})")


@app.command()
def report(
    out_dir: Annotated[
        Optional[Path], typer.Option("--out", help="Folder (default: <project>/report).")
    ] = None,
    project: ProjectOption = None,
) -> None:
    """Write PNG plots (best evaluation per design, learning curves, parameters, design space) and
    report.md."""
    from coadapt_lab.project.directory import open_project
    from coadapt_lab.review.report import write_report

    with open_project(project) as opened:
        written = write_report(opened, out_dir or opened.root / "report")
    out.print(f"wrote {len(written)} files to {written[0].parent}; open {written[-1]}", soft_wrap=True)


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
    as_json: JsonOption = False,
) -> None:
    """Write the comparison: best evaluation per design index by strategy (mean and std over
    seeds), the cost of design selection, the designs chosen (PNGs, study.md, study.json)."""
    from coadapt_lab.studies.report import write_study_report
    from coadapt_lab.studies.study import open_study

    study = open_study(directory)
    written, summary = write_study_report(study, out_dir or study.root / "report")
    if as_json:
        print_json(summary)
    else:
        out.print(f"wrote {len(written)} files to {written[0].parent}; open {written[-1]}", soft_wrap=True)


def main() -> None:
    """Console-script entry point: map LabError to one stderr line and exit code 1."""
    import logging

    logging.basicConfig(format="warning: %(message)s", level=logging.WARNING, stream=sys.stderr)
    # the learner says when it compiles its update (seconds, once per machine or process)
    compile_log = logging.getLogger("coadapt_lab.compile")
    compile_log.setLevel(logging.INFO)
    compile_log.propagate = False
    note = logging.StreamHandler(sys.stderr)
    note.setFormatter(logging.Formatter("%(message)s"))
    compile_log.addHandler(note)
    try:
        app()
    except LabError as exc:
        err.print(f"error: {exc}", markup=False, soft_wrap=True)
        sys.exit(1)
    except KeyboardInterrupt:
        err.print("interrupted", markup=False)
        sys.exit(130)
    except (OSError, sqlite3.DatabaseError) as exc:
        message = write_failure(exc)
        if message is None:
            raise
        err.print(
            f"error: {message}: the command stopped and what it did not report was rolled back; "
            "fix it (free space) and run the same command again",
            markup=False,
            soft_wrap=True,
        )
        sys.exit(1)


if __name__ == "__main__":
    main()
