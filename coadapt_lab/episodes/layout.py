"""What an episode of a robot may hold: its observation and action sizes and the range of each
observation a real trial can reach (docs/episode-format.md), against which ingest checks every
episode file."""

from __future__ import annotations

import math

import numpy as np

from coadapt_lab.episodes.episode_file import EpisodeLayout
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.model import RobotModel


def episode_layout(robot: str, space: DesignSpace, max_steps: int, control_hz: float) -> EpisodeLayout:
    """The layout of the robot's episodes (its adapter spec), over its whole design space."""
    model = RobotModel(space.original(), robot)
    names = model.observation_names
    low, high = observation_ranges(model, space)
    return EpisodeLayout(
        robot=robot,
        n_obs=len(names),
        n_act=model.n_joints,
        max_steps=max_steps,
        control_hz=control_hz,
        yaw_index=names.index("base/yaw") if "base/yaw" in names else None,
        observation_low=tuple(low),
        observation_high=tuple(high),
        observation_names=names,
    )


JOINT_MARGIN = 0.5  # rad beyond a joint's limits (any design's) that a measured position may reach
SPEED_FACTOR = 10.0  # times a joint's top speed
BASE_RANGES = {  # docs/episode-format.md: what no trial of a legged robot reaches
    "vx": 20.0, "vy": 20.0, "vz": 20.0, "forward_speed": 20.0, "vertical_speed": 20.0,
    "roll": math.pi + 0.01, "pitch": math.pi + 0.01, "yaw": math.pi + 0.01, "pitch_rate": 100.0,
}  # fmt: skip


def observation_ranges(model: RobotModel, space: DesignSpace) -> tuple[np.ndarray, np.ndarray]:
    """(n_obs,) low and high of each observation a real trial can have: every joint within its
    limits under any design's offset, with a margin; speeds within a factor of the top speed;
    base values within BASE_RANGES, heights between -1 and 20 m."""
    shift_low = dict.fromkeys(model.joint_names, 0.0)
    shift_high = dict.fromkeys(model.joint_names, 0.0)
    for parameter, targets in zip(space.parameters, space.targets):
        for target in targets:
            if target.attribute == "offset":
                shift_low[target.element] = min(shift_low[target.element], parameter.low * target.scale)
                shift_high[target.element] = max(shift_high[target.element], parameter.high * target.scale)
    spec = {j.name: j for j in model.description.joints}
    lower = [spec[n].lower + shift_low[n] - JOINT_MARGIN for n in model.joint_names]
    upper = [spec[n].upper + shift_high[n] + JOINT_MARGIN for n in model.joint_names]
    speed = list(SPEED_FACTOR * model.max_speeds)
    base = model.description.observation_base
    base_low = [-1.0 if b == "height" else -BASE_RANGES[b] for b in base]
    base_high = [20.0 if b == "height" else BASE_RANGES[b] for b in base]
    return (
        np.array(lower + [-s for s in speed] + base_low),
        np.array(upper + speed + base_high),
    )
