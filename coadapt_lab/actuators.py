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

    # The two methods below run at every physics step of the simulation, joint by joint in plain
    # Python: for the 3 to 18 joints of a robot that is several times faster than numpy's calls.
    def torques(self, targets: Iterable[float], joint_states: Iterable[Sequence[float]]) -> list[float]:
        """Joint torques in N*m for targets (rad) and each joint's state (position in rad, speed in
        rad/s, anything after), as PyBullet's getJointStates gives them."""
        out = []
        for (kp, damping, limit, peak, top), target, (position, velocity, *_) in zip(
            self._per_joint, targets, joint_states
        ):
            wanted = min(max(kp * (target - position) - damping * velocity, -limit), limit)
            if velocity:
                direction = 1.0 if velocity > 0 else -1.0
                # most torque along the motion: the torque-speed line, negative (braking) past top speed
                along = max(peak * (1.0 - abs(velocity) / top), -limit)
                if wanted * direction > along:
                    wanted = direction * along
            out.append(wanted)
        return out

    def ramp(self, current: Iterable[float], commanded: Iterable[float], dt: float) -> list[float]:
        """The targets after `dt` seconds of moving from `current` towards `commanded` at no more
        than each joint's top speed."""
        out = []
        for (*_, top), now, wanted in zip(self._per_joint, current, commanded):
            step = top * dt
            out.append(now + min(max(wanted - now, -step), step))
        return out
