"""The actuator model: HEBI's position controller with its output limit, the motor's
torque-speed line, and targets that move no faster than the joint can."""

import numpy as np
import pytest

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.robots.actuators import Actuators
from coadapt_lab.robots.model import RobotModel


def _at_rest(n: int) -> list[tuple[float, float]]:
    """(position, speed) of n joints at zero, standing still."""
    return [(0.0, 0.0)] * n


def _torques(actuators, targets, joint_states) -> list[float]:
    """The controllers' torques for targets already reached (the commands equal the targets)."""
    targets = list(targets)
    moved, torques = actuators.follow(targets, targets, joint_states, 1 / 240)
    assert moved == targets
    return torques


@pytest.fixture(scope="module")
def actuators(space):
    return Actuators.of(RobotModel(space.original()))


def test_the_gains_and_limits_are_hebi_s_for_base_shoulder_and_elbow(actuators):
    assert actuators.kp[:3].tolist() == [15.0, 30.0, 15.0]
    assert actuators.effort_limit[:3].tolist() == [10.0, 20.0, 10.0]


def test_a_small_error_gets_the_proportional_torque_and_a_large_one_the_limit(actuators):
    n = len(actuators.kp)
    small = _torques(actuators, np.full(n, 0.1), _at_rest(n))
    np.testing.assert_allclose(small, 0.1 * actuators.kp)
    large = _torques(actuators, np.full(n, -3.0), _at_rest(n))
    np.testing.assert_allclose(large, -actuators.effort_limit)


def test_a_motor_at_top_speed_cannot_drive_further_but_brakes_with_its_full_limit(actuators):
    n = len(actuators.kp)
    at_speed = actuators.max_speed.copy()
    driving = _torques(actuators, np.full(n, 3.0), zip(np.zeros(n), at_speed))
    np.testing.assert_allclose(driving, 0.0, atol=1e-12)
    braking = _torques(actuators, np.full(n, -3.0), zip(np.zeros(n), at_speed))
    np.testing.assert_allclose(braking, -actuators.effort_limit)


def test_between_rest_and_top_speed_the_torque_along_the_motion_follows_the_torque_speed_line(actuators):
    """Random targets, positions and speeds in both directions against the model written as
    array maths: the output limit everywhere, the line only along the motion."""
    n = len(actuators.kp)
    rng = np.random.default_rng(5)
    for _ in range(200):
        targets, positions = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
        speeds = rng.uniform(-1.3, 1.3, n) * actuators.max_speed
        wanted = np.clip(
            actuators.kp * (targets - positions) - actuators.damping * speeds,
            -actuators.effort_limit,
            actuators.effort_limit,
        )
        line = np.maximum(
            actuators.peak_torque * (1 - np.abs(speeds) / actuators.max_speed), -actuators.effort_limit
        )
        along = wanted * np.sign(speeds)
        expected = np.where(along > line, np.sign(speeds) * line, wanted)
        got = _torques(actuators, targets, zip(positions, speeds))
        np.testing.assert_array_equal(got, expected)


def test_a_target_ramps_towards_a_command_at_the_joint_s_top_speed(actuators):
    n = len(actuators.kp)
    target, torques = actuators.follow(np.zeros(n), np.full(n, 1.0), _at_rest(n), 0.01)
    np.testing.assert_allclose(target, actuators.max_speed * 0.01)
    np.testing.assert_allclose(
        torques, np.minimum(actuators.kp * target, actuators.effort_limit)
    )  # towards the ramped target
    target, _ = actuators.follow(np.zeros(n), np.full(n, 1e-4), _at_rest(n), 0.01)
    assert np.array_equal(target, np.full(n, 1e-4))


def test_in_the_simulation_joints_stay_near_their_top_speed_and_within_their_torque_limit(space):
    sim = PyBulletSimAdapter()
    sim.mount(space.original())
    observation, _ = sim.reset(0)
    rng = np.random.default_rng(0)
    speeds = []
    for _ in range(40):
        observation, info = sim.step(rng.choice([-1.0, 1.0], 18))  # the harshest commands
        assert np.all(np.abs(info["joint_torques"]) <= sim.model.effort_limits + 1e-9)
        speeds.append(np.abs(observation[18:36]) / sim.model.max_speeds)
    sim.close()
    # impacts and the robot's weight can back-drive a joint past its top speed for a moment (a
    # middle shoulder to 1.77 times it on the first step, the body dropping onto that leg); the
    # motor brakes it back
    assert np.quantile(speeds, 0.95) <= 1.05 and np.max(speeds) < 2.0
