"""An open-loop gait in action space, from the robot description's [gait] and its joints'
gait amplitudes: a sanity check that designs can walk at all (and the episode template's
motion). For Daisy it is a tripod gait: each tripod swings forward lifted, then pushes back
pressed onto the ground."""

from __future__ import annotations

import math

import numpy as np

from coadapt_lab.errors import ConfigError
from coadapt_lab.robots.description import RobotDescription, robot_description


class Gait:
    def __init__(self, description: RobotDescription):
        if description.gait is None:
            raise ConfigError(f"{description.path}: robot {description.name} has no [gait]")
        self.period = description.gait.period
        limb_index = {limb.name: i for i, limb in enumerate(description.limbs)}
        # the limbs of each group (a group of a robot without limbs names joints)
        self.groups = tuple(
            tuple(limb_index[name] for name in group if name in limb_index)
            for group in description.gait.groups
        )
        self.n_act = len(description.joints)
        # per group, its joints (or its limbs' joints), their (swing, lift, press) amplitudes and
        # their phase leads
        self._joints = [
            [
                (j, joint.gait_swing, joint.gait_lift, joint.gait_press, joint.gait_phase)
                for j, joint in enumerate(description.joints)
                if joint.name.split("/")[0] in group or joint.name in group
            ]
            for group in description.gait.groups
        ]

    @classmethod
    def of(cls, robot: str) -> Gait:
        return cls(robot_description(robot))

    def action(self, step: int, control_hz: float) -> np.ndarray:
        """(n_act,) action at `step`: group g is 2 pi g / n_groups behind the first in phase."""
        phase = 2 * math.pi * step / (self.period * control_hz)
        action = np.zeros(self.n_act)
        for g, joints in enumerate(self._joints):
            for j, swing, lift, press, lead in joints:
                phi = phase + 2 * math.pi * g / len(self._joints) + lead
                action[j] = (
                    swing * math.cos(phi) + lift * max(0.0, -math.sin(phi)) - press * max(0.0, math.sin(phi))
                )
        return action

    def hold_action(self, lift: float = 0.6) -> np.ndarray:
        """(n_act,) action that lifts every group but the first and leaves the first standing:
        the support a gait needs at every step."""
        action = np.zeros(self.n_act)
        for joints in self._joints[1:]:
            for j, _, lift_amplitude, _, _ in joints:
                if lift_amplitude > 0:
                    action[j] = lift
        return action
