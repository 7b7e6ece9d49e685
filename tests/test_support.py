"""The support check: which bodies can carry themselves on their actuators, standing and on a
tripod, judged quasi-statically from the robot model (and held against the simulation)."""

import numpy as np
import pytest

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.robots.gaits import Gait
from coadapt_lab.robots.support import SupportOracle, check_support

CLEARANCE = 0.05  # m, the default proposal.min_clearance


def lengths(space, value, which=("upper", "lower")):
    return space.from_mapping({n: value for n in space.names if n.endswith(which)}, base=space.original())


def test_the_stock_design_stands_and_holds_a_tripod_with_torque_to_spare(space):
    check = check_support(space.original(), "daisy", CLEARANCE)
    assert check.stands and check.reason == ""
    assert 0.05 < check.torque_margin < 0.5
    assert check.clearance_m > 0.1


def test_short_legs_stand_easily(space):
    check = check_support(lengths(space, 0.15), "daisy", CLEARANCE)
    assert check.stands and check.torque_margin > 0.5


def test_all_segments_at_half_a_metre_cannot_carry_a_tripod(space):
    check = check_support(lengths(space, 0.5), "daisy", CLEARANCE)
    assert not check.stands and check.torque_margin < 0
    assert (
        "shoulder" in check.reason
        and "torque limit" in check.reason
        and "on leg1, leg4, leg5" in check.reason
    )


def test_long_upper_segments_sag_the_chassis_below_the_clearance(space):
    check = check_support(lengths(space, 0.5, ("upper",)), "daisy", CLEARANCE)
    assert not check.stands and "sags" in check.reason and "min_clearance" in check.reason
    assert check_support(lengths(space, 0.5, ("upper",)), "daisy", 0.0).reason != check.reason


@pytest.mark.parametrize("value", [0.15, 0.325])
def test_the_quasi_static_loads_agree_with_the_simulation_holding_a_tripod(space, value):
    design = lengths(space, value)
    predicted = 1 - check_support(design, "daisy", CLEARANCE).torque_margin
    sim = PyBulletSimAdapter()
    sim.mount(design)
    sim.reset(0)
    for _ in range(20):
        sim.step(np.zeros(18))
    loads = []
    for _ in range(30):
        _, info = sim.step(Gait.of("daisy").hold_action())
        loads.append(np.abs(info["joint_torques"]) / sim.model.effort_limits)
    sim.close()
    measured = np.median(np.asarray(loads[-10:]), axis=0).max()
    assert measured == pytest.approx(predicted, abs=0.2)


def test_the_oracle_checks_each_design_once(space, monkeypatch):
    import coadapt_lab.robots.support as support

    calls = []
    real = support.check_support
    monkeypatch.setattr(support, "check_support", lambda *a: calls.append(a) or real(*a))
    oracle = SupportOracle(space, "daisy", CLEARANCE)
    vector = space.original().vector
    assert oracle.stands(vector) and oracle.stands(vector.copy())
    assert not oracle.stands(lengths(space, 0.5).vector)
    assert len(calls) == 2
