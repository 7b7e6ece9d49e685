"""The leg-odometry pose source (issue 17) against the simulation's true base path: fed what the
modules would report (joint positions, efforts, each base module's IMU orientation in its own
mounting), it must find how far and which way the body went."""

import math

import numpy as np
import pytest

from coadapt_lab.adapters.leg_odometry import LegOdometryPoseSource
from coadapt_lab.adapters.pose_sources import PoseLost, open_pose_source
from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.errors import AdapterError
from coadapt_lab.project.config import SimConfig
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.gaits import Gait
from coadapt_lab.robots.rotations import quat_to_matrix


def _wxyz(matrix):
    """A rotation matrix as a w x y z quaternion (HEBI's order)."""
    w = math.sqrt(max(0.0, 1 + np.trace(matrix))) / 2
    x = math.copysign(
        math.sqrt(max(0.0, 1 + matrix[0, 0] - matrix[1, 1] - matrix[2, 2])) / 2, matrix[2, 1] - matrix[1, 2]
    )
    y = math.copysign(
        math.sqrt(max(0.0, 1 - matrix[0, 0] + matrix[1, 1] - matrix[2, 2])) / 2, matrix[0, 2] - matrix[2, 0]
    )
    z = math.copysign(
        math.sqrt(max(0.0, 1 - matrix[0, 0] - matrix[1, 1] + matrix[2, 2])) / 2, matrix[1, 0] - matrix[0, 1]
    )
    return np.array([w, x, y, z])


def _angle_between(a, b):
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(a.T @ b) - 1) / 2))))


def walk_and_measure(steps):
    """(true base poses, odometry poses) over `steps` steps of the tripod gait in the simulation;
    each module's IMU sits in the module at its own fixed rotation, unknown to the source."""
    sim = PyBulletSimAdapter(sim=SimConfig(control_hz=20.0, episode_steps=steps))
    try:
        sim.mount(DesignSpace.for_robot("daisy").original())
        observation, info = sim.reset(0)
        model, gait = sim.model, Gait.of("daisy")
        rng = np.random.default_rng(0)
        mounting = [np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in model.joint_names]
        mounting = [m * np.sign(np.linalg.det(m)) for m in mounting]
        source = LegOdometryPoseSource()
        source.begin_trial(model)
        n = model.n_joints
        true, measured = [], []
        for step in range(steps + 1):
            if step:
                observation, info = sim.step(gait.action(step, 20.0))
            body = quat_to_matrix(info["base_pose"][3:].astype(float))
            imus = np.array([_wxyz(body @ m) for m in mounting])
            source.feed(observation[:n].astype(float), info["joint_torques"], imus)
            true.append(info["base_pose"].astype(float))
            measured.append(source.pose())
        return np.array(true), np.array(measured)
    finally:
        sim.close()


def test_the_distance_walked_height_and_orientation_follow_the_true_path():
    true, measured = walk_and_measure(300)  # 15 s: on the kit's geometry the gait goes ~0.7 m in 10
    walked = true[-1, :2] - true[0, :2]
    found = measured[-1, :2] - measured[0, :2]
    assert np.linalg.norm(walked) > 0.6  # the gait walks: the comparison means something
    assert np.linalg.norm(found - walked) < 0.1 * np.linalg.norm(walked)
    # heights from the feet, once the simulation's start has dropped the body onto them (at most
    # 8 mm off on the kit's geometry, whose feet sit 44 mm beside the segments; 5 mm before)
    assert np.max(np.abs(measured[2:, 2] - true[2:, 2])) < 0.01
    start = quat_to_matrix(true[0, 3:])
    for pose, odometry in zip(true, measured):  # rotation since the start, from the IMUs alone
        turned = quat_to_matrix(pose[3:]) @ start.T
        assert _angle_between(turned, quat_to_matrix(odometry[3:])) < 0.5


def test_taking_every_low_foot_as_planted_would_not_do():
    """The swing feet of this gait drag low over the ground: grouping feet that move alike is
    what makes the estimate; a plain mean over low feet finds a fraction of the distance."""
    import coadapt_lab.adapters.leg_odometry as odometry

    original = odometry.AGREE_M
    odometry.AGREE_M = float("inf")  # every low foot agrees: the plain mean
    try:
        true, measured = walk_and_measure(100)
    finally:
        odometry.AGREE_M = original
    assert measured[-1, 0] - measured[0, 0] < 0.5 * (true[-1, 0] - true[0, 0])


def test_without_imu_readings_the_pose_is_lost_unless_the_body_is_taken_as_level():
    from coadapt_lab.robots.model import RobotModel

    model = RobotModel(DesignSpace.for_robot("daisy").original())
    no_imu = np.full((model.n_joints, 4), np.nan)
    source = open_pose_source("leg-odometry")
    source.begin_trial(model)
    source.feed(model.stand_pose, np.zeros(model.n_joints), no_imu)
    with pytest.raises(PoseLost, match="no orientation"):
        source.pose()
    level = open_pose_source("leg-odometry:level")
    level.begin_trial(model)
    level.feed(model.stand_pose, np.zeros(model.n_joints), no_imu)
    pose = level.pose()
    assert pose[2] == pytest.approx(model.standing_height(), abs=1e-6)
    assert np.allclose(pose[3:], [0, 0, 0, 1])
    with pytest.raises(AdapterError, match="leg-odometry:level"):
        open_pose_source("leg-odometry:tilted")
