"""`jog`: move one joint or leg of the robot a little and back, and confirm which way it went."""

from __future__ import annotations

from dataclasses import asdict
from typing import Annotated, Any

import typer

from coadapt_lab.cli.app import JsonOption, ProjectOption, WaitOption, app, err, out, print_json, writing
from coadapt_lab.errors import LabError


@app.command("jog")
def jog_command(
    target: Annotated[
        str, typer.Argument(help="A joint (leg2/shoulder), its module (L2_J2_shoulder) or a leg (leg2).")
    ],
    adapter: Annotated[str, typer.Option(help="The robot's adapter (hebi-daisy).")],
    angle: Annotated[float, typer.Option(min=0.02, max=0.5, help="How far to turn, rad.")] = 0.15,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run", help="Jog the adapter's stand-in (HEBI's imitation group); ask and record nothing."
        ),
    ] = False,
    project: ProjectOption = None,
    wait: WaitOption = False,
    as_json: JsonOption = False,
) -> None:
    """Turn each joint TARGET names by a small angle, slowly, and back, the others held; say
    where the description says the foot goes and ask whether it did. A "no" names the
    calibration entry to flip. Jog every joint once after mounting a new design."""
    from coadapt_lab.adapters.registry import adapter_class, open_adapter
    from coadapt_lab.project.directory import open_project
    from coadapt_lab.trials.jog import can_jog, flip_advice, jog, joints_to_jog, record_jog

    # a dry run writes nothing, so it takes no writer's lock (a trial may run beside it)
    with open_project(project) if dry_run else writing(project, wait) as opened:
        row = opened.store.current_design()
        if row is None:
            raise LabError("no design to jog: propose or record one first (coadapt-lab next-design)")
        name = getattr(adapter_class(adapter), "dry_run_adapter", adapter) if dry_run else adapter
        robot = open_adapter(name, opened.config.project.robot, opened.config.sim)
        try:
            if not can_jog(robot):
                raise LabError(f"adapter {name} cannot jog single joints: jog is for a real robot's adapter")
            robot.mount(opened.design_space.from_mapping(row.effective_params))
            joints = joints_to_jog(robot.model, robot.names, target)
            if not as_json:
                err.print(
                    f"jogging {target} of {row.label} on {name} by {angle:g} rad and back: the robot on its "
                    "stand or the ground, the legs free, the e-stop at hand",
                    markup=False,
                )
            results = []
            for joint in joints:
                result = jog(robot, joint, angle)
                results.append(result)
                if not (as_json and dry_run):  # a real jog shows it always: the question refers to it
                    err.print(_jog_line(result), markup=False)
                if not dry_run and not _confirmed(result):
                    raise LabError(flip_advice(robot, joint))
            if not dry_run:
                record_jog(opened, row, adapter, results)
        finally:
            robot.close()
    if as_json:
        print_json(
            {
                "design_id": row.id,
                "adapter": name,
                "recorded": not dry_run,
                "jogs": [asdict(r) for r in results],
            }
        )
    else:
        done = "checked against the description" if dry_run else "confirmed and recorded"
        out.print(f"{len(results)} joint{'s' * (len(results) != 1)} jogged on {name}, {done}")


def _jog_line(result: Any) -> str:
    effort = "no effort read" if result.effort_nm is None else f"effort {result.effort_nm:.1f} N m"
    return (
        f"{result.joint} ({result.module}) {result.jog_rad:+.3f} rad: read back {result.moved_rad:+.3f} rad, "
        f"{effort}; the description says {result.foot} moves {result.foot_motion}"
    )


def _confirmed(result: Any) -> bool:
    try:
        return typer.confirm(f"Did {result.foot} move {result.foot_motion}, and back?", err=True)
    except typer.Abort:
        raise LabError(
            f"no answer for {result.joint}: jog it at a terminal and say which way it went"
        ) from None
