"""The checklist a lab confirms before a design's first trial on a real robot (issue 17): the
robot carries the design the tool will drive (its limits and stand pose come from it), the area
is clear and the e-stop at hand. Asked once per design and adapter; the confirmation is an event
in the project's log, so it is never asked twice and the record says who ran what, when."""

from __future__ import annotations

import json
from typing import Any

from coadapt_lab.project.directory import Project
from coadapt_lab.project.store import DesignRow
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.trials.jog import can_jog, jogged_limbs

COMMAND = "checklist"


def is_real_robot(adapter: Any) -> bool:
    """A simulation mounts designs itself; HEBI's imitation group says it is simulated."""
    return not bool(adapter.spec.extra.get("simulated", adapter.spec.can_mount))


def checklist(project: Project, row: DesignRow, adapter: Any) -> list[str]:
    """The items to confirm, the design's values first, then the adapter's own."""
    design = project.design_space.from_mapping(row.effective_params)
    values = ", ".join(f"{name} {shown}" for name, shown in design.display())
    mounted = (
        f"the robot carries {row.label} as built ({values}; recorded with `design as-built`)"
        if row.as_built
        else f"the robot carries {row.label} as proposed ({values}); if it was built otherwise, "
        f"record it first: coadapt-lab design as-built {row.id} --param NAME=VALUE"
    )
    items = [mounted, *getattr(adapter, "checklist", ())]
    if can_jog(adapter):
        model = RobotModel(design, project.config.project.robot)
        done, left = jogged_limbs(project, row, model)
        items.append(
            f"every joint was jogged on {row.label} and turned the way the description says "
            + (
                f"(not yet: {', '.join(left)}: coadapt-lab jog {left[0]} --adapter ...)"
                if left
                else f"(done: {', '.join(done)})"
            )
        )
    live_stops = getattr(adapter, "live_stops", None)
    if callable(live_stops) and not isinstance(adapter, type):  # an open robot knows its stops
        items.append(f"you know what stops a trial: {live_stops()}")
    return items


def confirmed(project: Project, row: DesignRow, adapter_name: str) -> bool:
    return any(
        event["command"] == COMMAND
        and json.loads(event["data"]) == {"design_id": row.id, "adapter": adapter_name}
        for event in project.store.events()
    )


def record_confirmation(project: Project, row: DesignRow, adapter_name: str) -> None:
    project.store.log_event(
        COMMAND,
        f"pre-trial checklist confirmed for {row.label} on {adapter_name}",
        {"design_id": row.id, "adapter": adapter_name},
    )
