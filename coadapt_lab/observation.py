"""The observation vector, one definition for every adapter (the simulation and the robot):
joint positions, joint velocities, then the base values the robot description lists, in the
units and frames of docs/conventions.md."""

from __future__ import annotations

import math

import numpy as np

from coadapt_lab.robot import RobotModel, quat_to_matrix


def euler_from_quaternion(q: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of an (x, y, z, w) quaternion, R = Rz(yaw) Ry(pitch) Rx(roll), as
    PyBullet's getEulerFromQuaternion."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def wrap(angle: float) -> float:
    """An angle in [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def build_observation(
    model: RobotModel,
    positions: np.ndarray,
    velocities: np.ndarray,
    base_pose: np.ndarray,
    linear_velocity: np.ndarray,
    angular_velocity: np.ndarray,
    start_yaw: float,
) -> np.ndarray:
    """(n_obs,) float32. `base_pose` is x y z qx qy qz qw in the world; the velocities are the
    root's, in the world frame; yaw is reported from `start_yaw` (the heading at reset)."""
    orientation = np.asarray(base_pose[3:7], dtype=float)
    vx, vy, vz = quat_to_matrix(orientation).T @ np.asarray(linear_velocity, dtype=float)
    roll, pitch, yaw = euler_from_quaternion(orientation)
    base = {
        "vx": vx, "vy": vy, "vz": vz, "roll": roll, "pitch": pitch, "yaw": wrap(yaw - start_yaw),
        "height": base_pose[2], "forward_speed": linear_velocity[0], "vertical_speed": linear_velocity[2],
        "pitch_rate": angular_velocity[1],
    }  # fmt: skip
    base_values = [base[name] for name in model.description.observation_base]
    return np.concatenate([positions, velocities, base_values]).astype(np.float32)
