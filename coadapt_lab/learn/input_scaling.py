"""What the networks see of an observation (`sac.observation_scaling`).

Stored episodes keep the robot's units (rad, rad/s, m: docs/conventions.md) whatever the
networks see. `joint-ranges` is the paper's code's view (ksluck/Coadaptation,
Environments/pybullet_evo/robot_bases.py, `current_relative_position`): each joint's position
mapped over its range to [-1, 1] and its speed times 0.1; the base values pass unchanged.
`none` feeds the observation as it is (Daisy's projects).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from coadapt_lab.robots.model import RobotModel

JOINT_SPEED_SCALE = 0.1  # the paper's code's joint speed factor


@dataclass(frozen=True)
class InputScaling:
    """network input = (observation - offset) * scale, per observation value."""

    offset: np.ndarray  # (n_obs,)
    scale: np.ndarray  # (n_obs,)

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        return ((observations - self.offset) * self.scale).astype(np.float32)


def input_scaling(kind: str, model: RobotModel) -> InputScaling | None:
    """The scaling `kind` (one of config.OBSERVATION_SCALINGS, checked when the configuration is
    read) names for this robot's observation (None: the observation as it is). The joint ranges
    are the original design's: the networks serve every design."""
    if kind == "none":
        return None
    n_joints, n_obs = model.n_joints, len(model.observation_names)
    lower, upper = model.lower_limits, model.upper_limits
    offset, scale = np.zeros(n_obs), np.ones(n_obs)
    offset[:n_joints] = (lower + upper) / 2
    scale[:n_joints] = 2 / (upper - lower)
    scale[n_joints : 2 * n_joints] = JOINT_SPEED_SCALE
    return InputScaling(offset, scale)
