"""Can a design carry itself? A quasi-static check from the robot model and its actuators, run
before any design is proposed (and when the lab records one).

Two supports are checked: standing on all legs, and on the first group of the robot's gait (for
Daisy a tripod, the other three legs lifted), the support a walking gait needs at every step. For each, the feet carry the robot's
weight by statics (vertical forces from the balance of forces and moments), and each stance foot
may push inwards with a common friction force up to `FRICTION` times its load (for a tripod or
six legs spread evenly around the body these inward forces cancel, so statics allows them); the
force is chosen to spare the joints most. Each joint then needs a torque; its position controller
delivers it by sagging (torque / kp) below its target, and the sagged pose is solved again
until it settles. A design fails when a joint needs more than its controller's output limit, the
tripod would tip (the centre of mass outside its feet), or the chassis sags below the clearance.

Held against the simulation (tests/test_support.py): the stock design's tripod needs 0.84 of a
joint's limit here and 0.75 in PyBullet holding the same tripod (0.38 and 0.33 with 0.15 m
segments): the check errs on the side of caution.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from coadapt_lab.robots.actuators import Actuators
from coadapt_lab.robots.designs import Design
from coadapt_lab.robots.gaits import Gait
from coadapt_lab.robots.model import RobotModel

GRAVITY = 9.81  # m/s^2
FRICTION = 0.6  # friction coefficient counted on: rubber feet on a lab floor, below the sim's 1.0
N_FRICTION_STEPS = 25  # inward friction forces tried, from 0 to the most allowed
N_SAG_ITERATIONS = 4  # re-solves of the sagged pose


@dataclass(frozen=True)
class SupportCheck:
    stands: bool
    torque_margin: float  # 1 - the highest share of its limit a joint needs (<= 0: cannot hold)
    clearance_m: float  # gap under the chassis, holding the tripod in the sagged pose
    reason: str  # why it fails ("" when it stands)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _triple(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """a . (b x c) for 3-vectors (np.cross costs more than the whole check at this size)."""
    return float(
        a[0] * (b[1] * c[2] - b[2] * c[1])
        + a[1] * (b[2] * c[0] - b[0] * c[2])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
    )


def _support_loads(
    model: RobotModel, actuators: Actuators, legs: tuple[int, ...]
) -> tuple[np.ndarray, float, str]:
    """(per-joint load as a share of its limit, chassis height, "" or why it tips) for the
    robot standing on `legs`, in the pose its controllers sag to."""
    weight = model.total_mass * GRAVITY
    pose = model.stand_pose.copy()
    loads = np.zeros(model.n_joints)
    height = 0.0
    for _ in range(N_SAG_ITERATIONS):
        frames = model.forward_kinematics(pose)
        feet = np.array([frames[f"{model.limbs[k].name}/foot"][:3, 3] for k in legs])
        height = model.foot_radius - feet[:, 2].min()
        # vertical forces: sum f = W and no moment about the centre of mass (at the origin)
        balance = np.vstack([np.ones(len(legs)), feet[:, 0], feet[:, 1]])
        vertical = balance.T @ np.linalg.solve(balance @ balance.T, [weight, 0.0, 0.0])
        if vertical.min() <= 0:
            return loads, height, "the centre of mass lies outside its feet"
        # each joint's torque is linear in the foot forces: per unit of vertical load and of inward push
        per_vertical, per_inward = np.zeros(model.n_joints), np.zeros(model.n_joints)
        for k, leg in enumerate(legs):
            inward = np.array([*(-feet[k, :2] / np.linalg.norm(feet[k, :2])), 0.0])
            for j in model.limb_joints(leg):
                joint, frame = model.joints[j], frames[model.joints[j].child]
                axis, lever = frame[:3, :3] @ np.asarray(joint.axis), feet[k] - frame[:3, 3]
                # the motor holds against the ground's moment (lever x force) about its axis
                per_vertical[j] = -vertical[k] * (lever[1] * axis[0] - lever[0] * axis[1])
                per_inward[j] = -_triple(axis, lever, inward)
        pushes = np.linspace(0.0, FRICTION * vertical.min(), N_FRICTION_STEPS)[:, None]
        candidates = per_vertical + pushes * per_inward  # (pushes, joints)
        best = int((np.abs(candidates) / actuators.effort_limit).max(axis=1).argmin())
        torques = candidates[best]
        loads = np.abs(torques) / actuators.effort_limit
        if loads.max() > 1.0:
            break
        pose = model.stand_pose - torques / actuators.kp
    return loads, height, ""


def check_support(design: Design, robot: str, min_clearance: float) -> SupportCheck:
    """Standing on all legs and on the gait's first group, quasi-statically (module docstring)."""
    model = RobotModel(design, robot)
    actuators = Actuators.of(model)
    half_height = 0.5 * model.chassis_size[2]
    worst, clearance, why = 0.0, np.inf, ""
    phases = [("standing on all legs", tuple(range(len(model.limbs))))]
    if model.description.gait is not None:  # the support a gait needs at every step: its first group
        group = Gait(model.description).groups[0]
        phases.append((f"standing on {', '.join(model.limbs[k].name for k in group)}", group))
    for phase, legs in phases:
        loads, height, tips = _support_loads(model, actuators, legs)
        worst = max(worst, float(loads.max()))
        clearance = min(clearance, height - half_height)
        if why:
            continue
        if tips:
            why = f"{phase}, {tips}"
        elif loads.max() > 1.0:
            joint = model.joint_names[int(loads.argmax())]
            why = f"{joint} needs {loads.max():.0%} of its torque limit {phase}"
        elif height - half_height < min_clearance:
            why = (
                f"the chassis sags to {max(height - half_height, 0.0) * 1000:.0f} mm above the ground "
                f"{phase} (proposal.min_clearance = {min_clearance * 1000:.0f} mm)"
            )
    return SupportCheck(not why, round(1.0 - worst, 4), round(float(clearance), 4), why)


NEAR_FAILURE = 0.02  # scaled distance to a failed design within which the search skips the check


class SupportOracle:
    """`check_support` for many design vectors, each checked once (a search asks repeatedly).
    For the search (`stands`), a design within NEAR_FAILURE (scaled units) of one that failed
    fails without a check: a swarm probes the edge of the feasible region densely."""

    def __init__(self, space: Any, robot: str, min_clearance: float):
        self.space, self.robot, self.min_clearance = space, robot, min_clearance
        self._seen: dict[bytes, SupportCheck] = {}
        self._failed: list[np.ndarray] = []  # scaled designs that failed

    def __call__(self, vector: np.ndarray) -> SupportCheck:
        key = np.round(np.asarray(vector, float), 9).tobytes()
        if key not in self._seen:
            check = check_support(self.space.validate(vector), self.robot, self.min_clearance)
            self._seen[key] = check
            if not check.stands:
                self._failed.append(self.space.to_unit(np.asarray(vector, float)))
        return self._seen[key]

    @property
    def n_checked(self) -> int:
        """Designs checked so far (a design near a failed one is refused without a check)."""
        return len(self._seen)

    def stands(self, vector: np.ndarray) -> bool:
        if self._failed:
            scaled = self.space.to_unit(np.asarray(vector, float))
            if np.linalg.norm(np.asarray(self._failed) - scaled, axis=1).min() < NEAR_FAILURE:
                return False
        return self(vector).stands
