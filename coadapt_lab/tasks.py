"""Reward and termination computed from base poses: the same code for the simulation and the robot.

The Daisy task (paper appendix): walk forward without turning,
r = max(Δy, 0) / 0.066 - 0.25 * angle(q0, q), with Δy the step's displacement along the direction
the robot faced at the start and angle the rotation between the start and current orientations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coadapt_lab.robot import quat_to_matrix


def quaternion_angle(q0: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between unit quaternions (x, y, z, w); q may be (..., 4)."""
    dot = np.abs(np.sum(np.asarray(q0) * np.asarray(q), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def heading(quaternion: np.ndarray) -> np.ndarray:
    """Unit vector in the ground plane along the body's +x axis."""
    forward = quat_to_matrix(quaternion)[:, 0]
    flat = np.array([forward[0], forward[1], 0.0])
    return flat / max(np.linalg.norm(flat), 1e-9)


@dataclass(frozen=True)
class WalkForward:
    """Daisy's task. Poses are (x, y, z, qx, qy, qz, qw)."""

    step_scale: float = 0.066  # m per control step that earns reward 1
    turn_penalty: float = 0.25  # per rad of rotation from the start orientation
    flip_up_z: float = 0.3  # the body counts as flipped when its up axis' z falls below this

    def rewards(self, base_poses: np.ndarray) -> np.ndarray:
        """(T,) float32 rewards from (T+1, 7) base poses."""
        poses = np.asarray(base_poses, dtype=np.float64)
        direction = heading(poses[0, 3:7])
        progress = np.diff(poses[:, :3], axis=0) @ direction
        turn = quaternion_angle(poses[0, 3:7], poses[1:, 3:7])
        return (np.maximum(progress, 0.0) / self.step_scale - self.turn_penalty * turn).astype(np.float32)

    def flipped(self, base_pose: np.ndarray) -> bool:
        return bool(quat_to_matrix(base_pose[3:7])[2, 2] < self.flip_up_z)
