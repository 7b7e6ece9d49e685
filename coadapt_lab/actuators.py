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

    def torques(self, target: np.ndarray, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """(n,) joint torques in N*m for targets and measured positions (rad) and speeds (rad/s)."""
        wanted = np.clip(
            self.kp * (target - position) - self.damping * velocity, -self.effort_limit, self.effort_limit
        )
        direction = np.sign(velocity)
        # most torque along the motion: the torque-speed line, negative (braking) past top speed
        along = np.maximum(self.peak_torque * (1.0 - np.abs(velocity) / self.max_speed), -self.effort_limit)
        return np.where(wanted * direction > along, direction * along, wanted)

    def ramp(self, current: np.ndarray, commanded: np.ndarray, dt: float) -> np.ndarray:
        """The target after `dt` seconds of moving from `current` towards `commanded` at no more
        than each joint's top speed."""
        step = self.max_speed * dt
        return current + np.clip(commanded - current, -step, step)
