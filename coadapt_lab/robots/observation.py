"""The observation vector, one definition for every adapter (the simulation and the robot):
joint positions, joint velocities, then the base values the robot description lists, in the
units and frames of docs/conventions.md."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from coadapt_lab.robots.model import RobotModel


def _unit(q: Sequence[float]) -> tuple[float, float, float, float]:
    x, y, z, w = map(float, q)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    return x / norm, y / norm, z / norm, w / norm


def euler_from_quaternion(q: Sequence[float]) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of an (x, y, z, w) quaternion, R = Rz(yaw) Ry(pitch) Rx(roll), as
    PyBullet's getEulerFromQuaternion."""
    x, y, z, w = _unit(q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def wrap(angle: float) -> float:
    """An angle in [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def build_observation(
    model: RobotModel,
    positions: Sequence[float],
    velocities: Sequence[float],
    base_pose: Sequence[float],
    linear_velocity: Sequence[float],
    angular_velocity: Sequence[float],
    start_yaw: float,
) -> np.ndarray:
    """(n_obs,) float32. `base_pose` is x y z qx qy qz qw in the world; the velocities are the
    root's, in the world frame; yaw is reported from `start_yaw` (the heading at reset)."""
    # scalar maths: the simulation builds an observation at every control step
    orientation = base_pose[3:7]
    x, y, z, w = _unit(orientation)
    v = [float(c) for c in linear_velocity]
    # the world velocity in the body frame: R^T v, R the orientation's rotation matrix
    vx = (1 - 2 * (y * y + z * z)) * v[0] + 2 * (x * y + z * w) * v[1] + 2 * (x * z - y * w) * v[2]
    vy = 2 * (x * y - z * w) * v[0] + (1 - 2 * (x * x + z * z)) * v[1] + 2 * (y * z + x * w) * v[2]
    vz = 2 * (x * z + y * w) * v[0] + 2 * (y * z - x * w) * v[1] + (1 - 2 * (x * x + y * y)) * v[2]
    roll, pitch, yaw = euler_from_quaternion(orientation)
    base = {
        "vx": vx, "vy": vy, "vz": vz, "roll": roll, "pitch": pitch, "yaw": wrap(yaw - start_yaw),
        "height": base_pose[2], "forward_speed": linear_velocity[0], "vertical_speed": linear_velocity[2],
        "pitch_rate": angular_velocity[1],
    }  # fmt: skip
    base_values = [base[name] for name in model.description.observation_base]
    return np.array([*positions, *velocities, *base_values], dtype=np.float32)
