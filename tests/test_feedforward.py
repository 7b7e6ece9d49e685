"""The feed-forward efforts of HEBI's Daisy controller (robots/feedforward.py): what they carry,
which feet carry it, and that both adapters send them."""

import numpy as np
import pytest

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.robots.feedforward import StanceFeedForward
from coadapt_lab.robots.leg_statics import Legs
from coadapt_lab.robots.model import RobotModel

LEVEL = np.array([0.0, 0.0, -9.81])


@pytest.fixture(scope="module")
def stock(space):
    return RobotModel(space.original(), "daisy")


def ground_forces(model: RobotModel, positions: np.ndarray, efforts: np.ndarray) -> np.ndarray:
    """(legs, 3) the force on each foot that the efforts balance, by each leg's statics."""
    legs = Legs(model)
    state = legs.state(positions[legs.index])
    torques = efforts[legs.index] + legs.gravity_torques(state, LEVEL)  # what the ground must cancel
    return -np.linalg.solve(state.jacobians(), torques[..., None])[..., 0]


def test_on_the_stand_pose_the_feet_carry_the_weight_over_all_six(stock):
    efforts = StanceFeedForward(stock).efforts(stock.stand_pose, LEVEL)
    forces = ground_forces(stock, stock.stand_pose, efforts)
    np.testing.assert_allclose(forces.sum(axis=0), [0.0, 0.0, stock.total_mass * 9.81], atol=1e-6)
    assert np.all(forces[:, 2] > 0.1 * stock.total_mass * 9.81)  # every foot a share
    # the middle feet, nearer the body's axis, carry more than the front ones (HEBI's rule)
    assert forces[2, 2] > forces[0, 2]


def test_a_lifted_leg_holds_only_its_own_weight(stock):
    """A foot 5 cm over the others carries nothing: its joints hold its links' weight only."""
    q = stock.stand_pose.copy()
    q[4] += 0.3  # leg2's shoulder raised
    efforts = StanceFeedForward(stock).efforts(q, LEVEL)
    forces = ground_forces(stock, q, efforts)
    assert np.linalg.norm(forces[1]) < 1e-6
    assert forces[[0, 2, 3, 4, 5], 2].sum() == pytest.approx(stock.total_mass * 9.81)
    legs = Legs(stock)
    own_weight = -legs.gravity_torques(legs.state(q[legs.index]), LEVEL)[1]
    np.testing.assert_allclose(efforts[3:6], own_weight, atol=1e-9)  # its links', not a share
    standing = StanceFeedForward(stock).efforts(stock.stand_pose, LEVEL)
    assert abs(efforts[4]) < abs(standing[4])  # its share of the body's gone


def test_a_body_on_its_chassis_puts_no_weight_on_its_feet(stock):
    """The elbows folded until the chassis is lower than the feet: the chassis carries it."""
    q = stock.stand_pose.copy()
    q[2::3] = -0.2  # lower segments swung up beside the body
    efforts = StanceFeedForward(stock).efforts(q, LEVEL)
    assert np.abs(ground_forces(stock, q, efforts)).max() < 1e-6


def test_the_simulated_stock_design_stands_at_its_nominal_height(space):
    """With the feed-forward the position loops carry the body without sagging: within 5 mm of
    the height the stand pose gives it (57 mm below without)."""
    sim = PyBulletSimAdapter()
    sim.mount(space.original())
    sim.reset(0)
    for _ in range(40):
        _, info = sim.step(np.zeros(18))
    sim.close()
    assert info["base_pose"][2] == pytest.approx(sim.model.standing_height(), abs=0.005)
