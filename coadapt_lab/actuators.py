"""The position-controlled actuators of a robot, as the simulation runs them and a robot meets them.

Each joint follows HEBI's position controller (hardware/daisy/robot.toml, from Daisy's
gains18.xml): an explicit torque `kp * (target - q) - damping * dq`, clipped to the controller's
output limit and, in the direction the joint moves, to the motor's torque-speed line (peak torque
at rest, none at top speed, braking beyond it: a load cannot drive a geared motor much past its
top speed). Against the motion only the output limit applies. The commanded target itself moves towards
each new command at no more than the joint's top speed, as a real command stream would: a policy
cannot ask a joint to jump a radian in one 50 ms step.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from coadapt_lab.robot import RobotModel


@dataclass(frozen=True)
class PositionActuators:
    """Per-joint gains and limits, arrays of shape (n_joints,)."""

    kp: np.ndarray  # N*m/rad
    damping: np.ndarray  # N*m*s/rad
    effort_limit: np.ndarray  # N*m
    peak_torque: np.ndarray  # N*m
    max_speed: np.ndarray  # rad/s

    @classmethod
    def of(cls, model: RobotModel) -> PositionActuators:
        actuators = [j.actuator for j in model.joints]
        return cls(
            kp=np.array([a.position_kp for a in actuators]),
            damping=np.array([a.damping for a in actuators]),
            effort_limit=np.array([a.effort_limit for a in actuators]),
            peak_torque=np.array([a.peak_torque for a in actuators]),
            max_speed=np.array([a.max_speed for a in actuators]),
        )

    @functools.cached_property
    def _per_joint(self) -> tuple[tuple[float, float, float, float, float], ...]:
        """(kp, damping, output limit, peak torque, top speed) of each joint as Python floats."""
        columns = (self.kp, self.damping, self.effort_limit, self.peak_torque, self.max_speed)
        return tuple(zip(*(column.tolist() for column in columns)))

    # Runs at every physics step of the simulation, joint by joint in plain Python and in one pass:
    # for the 3 to 18 joints of a robot that is several times faster than numpy's calls.
    def follow(
        self,
        targets: Iterable[float],
        commanded: Iterable[float],
        joint_states: Iterable[Sequence[float]],
        dt: float,
    ) -> tuple[list[float], list[float]]:
        """One physics step of the controllers: each joint's target moved from `targets` towards
        `commanded` by at most `dt` seconds at its top speed, and the torque (N*m) each
        controller applies for that target at the joint's state (position in rad, speed in rad/s,
        anything after: PyBullet's getJointStates). Targets equal to the commands do not move."""
        moved, torques = [], []
        for (kp, damping, limit, peak, top), now, wanted, state in zip(
            self._per_joint, targets, commanded, joint_states
        ):
            change, reach = wanted - now, top * dt
            target = now + (reach if change > reach else -reach if change < -reach else change)
            position, velocity = state[0], state[1]
            torque = kp * (target - position) - damping * velocity
            torque = limit if torque > limit else -limit if torque < -limit else torque
            if velocity:
                # most torque along the motion: the torque-speed line, negative (braking) past top speed
                along = peak * (1.0 - abs(velocity) / top)
                along = -limit if along < -limit else along
                if velocity > 0 and torque > along:
                    torque = along
                elif velocity < 0 and torque < -along:
                    torque = -along
            moved.append(target)
            torques.append(torque)
        return moved, torques
