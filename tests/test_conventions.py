"""The simulation obeys docs/conventions.md: the Euler order, yaw from the start's heading,
body-frame velocities, height above the floor, joint zeros and signs on both sides."""

import math

import numpy as np
import pytest

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.rotations import matrices_to_quats, quat_to_matrix, rpy_matrix

SPACE = DesignSpace.for_robot("daisy")
BASE = slice(36, 43)  # vx vy vz roll pitch yaw height


@pytest.fixture(scope="module")
def walked():
    """Observations and base poses of a random-action episode from a start turned by the seed."""
    sim = PyBulletSimAdapter()
    sim.mount(SPACE.original())
    observation, info = sim.reset(3)
    observations, poses, velocities = [observation], [info["base_pose"]], [sim._root_state()[2]]
    rng = np.random.default_rng(0)
    for _ in range(40):
        observation, info = sim.step(rng.uniform(-1, 1, 18))
        observations.append(observation)
        poses.append(info["base_pose"])
        velocities.append(sim._root_state()[2])
    sim.close()
    return np.array(observations, dtype=np.float64), np.array(poses), np.array(velocities)


def test_yaw_counts_from_the_heading_at_the_start(walked):
    observations, poses, _ = walked
    start_yaw = math.atan2(*quat_to_matrix(poses[0, 3:7])[[1, 0], 0])
    assert abs(start_yaw) > 0.01  # the seed turned the start
    assert observations[0, 41] == 0.0


def test_roll_pitch_yaw_rebuild_the_orientation_as_rz_ry_rx(walked):
    observations, poses, _ = walked
    start_yaw = math.atan2(*quat_to_matrix(poses[0, 3:7])[[1, 0], 0])
    for observation, pose in zip(observations[::8], poses[::8]):
        roll, pitch, yaw = observation[39:42]
        rebuilt = rpy_matrix((roll, pitch, yaw + start_yaw))
        np.testing.assert_allclose(rebuilt, quat_to_matrix(pose[3:7]), atol=1e-5)


def test_velocities_are_in_the_base_frame_and_height_is_above_the_floor(walked):
    observations, poses, velocities = walked
    for observation, pose, world in zip(observations[1:], poses[1:], velocities[1:]):
        body = quat_to_matrix(pose[3:7]).T @ world
        np.testing.assert_allclose(observation[36:39], body, atol=1e-5)
        assert observation[42] == pytest.approx(pose[2], abs=1e-6)


def _feet(q: np.ndarray) -> dict[str, np.ndarray]:
    frames = RobotModel(SPACE.original()).forward_kinematics(q)
    return {f"leg{k}": frames[f"leg{k}/foot"][:3, 3] for k in range(1, 7)}


def test_all_zeros_put_every_leg_straight_out_and_level():
    """Both segments straight out along the mount's own direction from the chassis centre, level
    with the shoulder axis (the actuators' widths offset them sideways, HEBI's kit geometry)."""
    model = RobotModel(SPACE.original())
    frames = model.forward_kinematics(np.zeros(18))
    feet = _feet(np.zeros(18))
    for limb in model.description.limbs:
        mount = frames[f"{limb.name}/hip"][:3, 3]
        outward = feet[limb.name] - frames[f"{limb.name}/upper"][:3, 3]
        assert outward[2] == pytest.approx(0.0, abs=1e-12)
        along = outward[:2] @ mount[:2] / np.linalg.norm(mount[:2])
        assert along == pytest.approx(2 * 0.325, abs=1e-9)


@pytest.mark.parametrize("joint, axis, sign", [("shoulder", 2, 1), ("elbow", 2, 1), ("base", 0, 1)])
def test_a_positive_angle_does_the_same_motion_on_left_and_right_legs(joint, axis, sign):
    """From the zeros, shoulder and elbow raise the foot, the base swings it forward, on all
    six legs."""
    model = RobotModel(SPACE.original())
    rest = np.zeros(18)
    moved = rest.copy()
    for leg in range(6):
        moved[model.joint_names.index(f"leg{leg + 1}/{joint}")] += 0.2
    before, after = _feet(rest), _feet(moved)
    for name in before:
        assert sign * (after[name][axis] - before[name][axis]) > 0.005, name


def test_rotation_matrices_turn_into_the_quaternions_they_came_from():
    """matrices_to_quats (the recordings' link rotations) inverts quat_to_matrix on random
    rotations and on the half turns and the identity, where a naive formula divides by zero."""
    rng = np.random.default_rng(0)
    quats = rng.normal(size=(500, 4))
    quats[:4] = [[0, 0, 0, 1], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    matrices = np.stack([quat_to_matrix(q) for q in quats])
    back = matrices_to_quats(matrices)
    np.testing.assert_allclose(np.stack([quat_to_matrix(q) for q in back]), matrices, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(back * quats, axis=1)), 1.0, atol=1e-12)  # q or -q
    assert np.all(back[:, 3] >= 0)
