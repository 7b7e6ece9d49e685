"""`coadapt-lab jog`: move one joint (or each joint of a leg in turn) a small angle, slowly, and
back, the others held where they are, and read back what the module did (docs/hebi-daisy.md).

A module's own feedback cannot tell a module mounted the other way round: it reads back what it
was sent, in its own sign. Only someone watching the leg can, so each jog says where the
description says the foot goes (from the robot model, in the body's frame), and the person
confirms it; a "no" names the calibration entry to flip. Confirmed jogs are logged per design,
and the pre-trial checklist says which legs have been jogged on the mounted design.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from coadapt_lab.errors import LabError
from coadapt_lab.project.directory import Project
from coadapt_lab.project.store import DesignRow
from coadapt_lab.robots.model import RobotModel

COMMAND = "jog"
JOG_RAD = 0.15  # the default move: about 9 degrees, a foot moves a few centimetres
MAX_JOG_RAD = 0.5
JOG_AT_LEAST_S = 1.0  # each way, so the move is easy to watch
FOLLOWED_SHARE = 0.5  # a module that moved less than this share of the jog did not follow
AXES = (("forward", "back"), ("left", "right"), ("up", "down"))  # the body frame's +x, +y, +z
NAMED_SHARE = 0.3  # a direction is named when it carries this share of the foot's motion


@dataclass(frozen=True)
class JogResult:
    joint: str
    module: str
    jog_rad: float  # the move asked, in the description's frame (its sign the way it went)
    moved_rad: float  # what the module read back, turned into the description's frame
    effort_nm: float | None  # the module's effort at the far end of the move (None where none is read)
    foot: str  # the contact point of the joint's limb (leg2/foot)
    foot_motion: str  # where the description says the foot went, in the body's frame


def can_jog(adapter: Any) -> bool:
    """An adapter that moves the robot's joints one at a time (a real robot's)."""
    return callable(getattr(adapter, "move_to", None))


def joints_to_jog(model: RobotModel, module_names: list[str], target: str) -> list[int]:
    """The joints a TARGET names: a joint (leg2/shoulder), its module (L2_J2_shoulder) or a
    limb (leg2: its joints in order)."""
    if target in model.joint_names:
        return [model.joint_names.index(target)]
    if target in module_names:
        return [module_names.index(target)]
    limbs = [limb.name for limb in model.limbs]
    if target in limbs:
        return model.limb_joints(limbs.index(target))
    raise LabError(
        f"jog {target!r}: expected a joint ({model.joint_names[0]}), its module ({module_names[0]}) "
        f"or a leg ({', '.join(limbs)})"
    )


def foot_of(model: RobotModel, joint: int) -> str:
    limb = next(i for i in range(len(model.limbs)) if joint in model.limb_joints(i))
    return next(name for name in model.contact_points if name.startswith(f"{model.limbs[limb].name}/"))


def foot_motion(model: RobotModel, positions: np.ndarray, joint: int, angle: float) -> str:
    """Where the joint's limb's foot goes when the joint turns by `angle`: the main directions
    in the body's frame, in mm (as a person beside the robot sees it): "46 mm up, 33 mm forward"."""
    foot = foot_of(model, joint)
    moved = positions.copy()
    moved[joint] += angle
    before = model.forward_kinematics(positions)[foot][:3, 3]
    after = model.forward_kinematics(moved)[foot][:3, 3]
    shift = (after - before) * 1000.0
    largest = np.abs(shift).max()
    words = [
        f"{abs(shift[axis]):.0f} mm {AXES[axis][0 if shift[axis] > 0 else 1]}"
        for axis in np.argsort(-np.abs(shift))
        if abs(shift[axis]) >= NAMED_SHARE * largest
    ]
    return ", ".join(words)


def jog(adapter: Any, joint: int, angle: float) -> JogResult:
    """Out by `angle` (the other way where the joint's limit is nearer than that) and back, the
    other joints held at their measured positions; the adapter's ramp stops on a joint that
    cannot follow. A module that moves less than half the jog is an error naming it."""
    model: RobotModel = adapter.model
    name, module = model.joint_names[joint], adapter.names[joint]
    held, _ = adapter.measured()
    held = np.clip(
        np.where(np.isfinite(held), held, model.stand_pose), model.lower_limits, model.upper_limits
    )
    toward = 1.0 if held[joint] + angle <= model.upper_limits[joint] else -1.0
    goal = held.copy()
    goal[joint] += toward * angle
    far, efforts = adapter.move_to(goal, f"the jog of {name}", JOG_AT_LEAST_S)
    adapter.move_to(held, f"the jog of {name} back", JOG_AT_LEAST_S)
    moved = float(far[joint] - held[joint])
    if toward * moved < FOLLOWED_SHARE * angle:
        raise LabError(
            f"{name} ({module}) moved {moved:+.3f} rad when jogged {toward * angle:+.3f} rad: it did not "
            "follow (is the module powered and free to move?)"
        )
    return JogResult(
        name,
        module,
        toward * angle,
        moved,
        float(efforts[joint]) if np.isfinite(efforts[joint]) else None,
        foot_of(model, joint),
        foot_motion(model, held, joint, toward * angle),
    )


def flip_advice(adapter: Any, joint: int) -> str:
    """What to change when a joint turned the other way: its calibration entry, flipped."""
    name = adapter.model.joint_names[joint]
    sign = int(adapter.calibration.sign[joint])
    return (
        f"{name} ({adapter.names[joint]}) turned the other way: its module is mounted reversed against "
        f"the calibration in use ({adapter.calibration.source}). Flip it in your calibration file "
        f'(COADAPT_JOINT_CALIBRATION=FILE.toml, a table ["{name}"] with sign = {-sign}; now {sign:+d}) '
        "and jog it again"
    )


def record_jog(project: Project, row: DesignRow, adapter_name: str, results: list[JogResult]) -> None:
    project.store.log_event(
        COMMAND,
        f"{', '.join(r.joint for r in results)} jogged and confirmed on {row.label} ({adapter_name})",
        {"design_id": row.id, "adapter": adapter_name, "jogs": [asdict(r) for r in results]},
    )


def jogged_limbs(project: Project, row: DesignRow, model: RobotModel) -> tuple[list[str], list[str]]:
    """(limbs whose every joint was jogged and confirmed on this design, the others)."""
    recorded = [json.loads(event["data"]) for event in project.store.events() if event["command"] == COMMAND]
    confirmed = {jog["joint"] for data in recorded if data.get("design_id") == row.id for jog in data["jogs"]}
    names = [limb.name for limb in model.limbs]
    done = [
        limb
        for i, limb in enumerate(names)
        if all(model.joint_names[j] in confirmed for j in model.limb_joints(i))
    ]
    return done, [limb for limb in names if limb not in done]
