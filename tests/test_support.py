"""The support check: which bodies can carry themselves on their actuators, standing and on a
tripod, judged by their static equilibrium on pinned feet (and held against the simulation)."""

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
    check = check_support(lengths(space, 0.2), "daisy", CLEARANCE)
    assert check.stands and check.torque_margin > 0.5


def test_all_segments_at_half_a_metre_cannot_carry_a_tripod(space):
    check = check_support(lengths(space, 0.5), "daisy", CLEARANCE)
    assert not check.stands and check.torque_margin < 0
    assert (
        "elbow" in check.reason and "torque limit" in check.reason and "on leg1, leg4, leg5" in check.reason
    )


def test_long_upper_segments_on_short_lower_ones_sag_the_chassis_below_the_clearance(space):
    design = space.from_mapping(
        {n: 0.35 if n.endswith("upper") else 0.18 for n in space.names if n.endswith(("upper", "lower"))},
        base=space.original(),
    )
    check = check_support(design, "daisy", CLEARANCE)
    assert not check.stands and "sags" in check.reason and "min_clearance" in check.reason
    assert 0.0 < check.clearance_m < CLEARANCE
    assert check_support(design, "daisy", 0.0).reason != check.reason


# its longest (middle) legs and the rear ones take it first, its centre of mass just over them
ROCKS_FORWARD = {
    "front_upper": 0.5, "front_lower": 0.37, "middle_upper": 0.345, "middle_lower": 0.477,
    "rear_upper": 0.464, "rear_lower": 0.437, "front_base_offset": 0.192,
    "middle_base_offset": 0.185, "rear_base_offset": 0.15,
}  # fmt: skip
TILTED_BACK = {
    "front_upper": 0.484, "front_lower": 0.43, "middle_upper": 0.408, "middle_lower": 0.404,
    "rear_upper": 0.357, "rear_lower": 0.312, "front_base_offset": 0.038,
    "middle_base_offset": 0.138, "rear_base_offset": 0.04,
}  # fmt: skip


def test_a_foot_that_needs_more_friction_than_counted_on_is_refused(space, monkeypatch):
    """Standing on uneven legs a front foot pushes out at 0.04 of its load (the feed-forward
    carries the weight straight down, the loops' sag the rest): with less friction counted on,
    it would slide."""
    import coadapt_lab.robots.support as support

    monkeypatch.setattr(support, "FRICTION", 0.02)
    check = check_support(space.from_mapping(ROCKS_FORWARD), "daisy", CLEARANCE)
    assert not check.stands and "friction" in check.reason and "(counted on: 0.02)" in check.reason
    assert "standing on all legs" in check.reason


def test_a_body_on_uneven_legs_rocks_onto_the_feet_that_carry_it(space):
    """Under its weight it rocks forward onto the front feet and stands on all six (as PyBullet's
    body does): the check must not call it tipped over."""
    check = check_support(space.from_mapping(ROCKS_FORWARD), "daisy", CLEARANCE)
    assert "tips" not in check.reason and "standing on all legs" not in check.reason


@pytest.mark.parametrize("name", ["stock", "rocks forward", "tilted back"])
def test_standing_on_all_legs_the_chassis_settles_where_the_simulations_does(space, name):
    """Height within 1 cm and pitch within 1.5 degrees of PyBullet's body after 3 s of the zero
    action (measured: within 2-6 mm and 0.8 degrees; the set-down's pitch alone is 2-10 degrees
    off on the uneven designs)."""
    from coadapt_lab.robots.actuators import Actuators
    from coadapt_lab.robots.leg_statics import Legs
    from coadapt_lab.robots.model import RobotModel
    from coadapt_lab.robots.rotations import quat_to_matrix
    from coadapt_lab.robots.support import _rest

    design = {"stock": space.original(), "rocks forward": space.from_mapping(ROCKS_FORWARD)}.get(
        name
    ) or space.from_mapping(TILTED_BACK)
    model = RobotModel(design, "daisy")
    legs = Legs(model)
    rest = _rest(model, legs, Actuators.of(model), model.stand_pose[legs.index], tuple(range(6)))
    assert rest.failure == "" and len(rest.stance) == 6

    sim = PyBulletSimAdapter()
    sim.mount(design)
    sim.reset(0)
    for _ in range(60):
        _, info = sim.step(np.zeros(18))
    sim.close()
    rotation = quat_to_matrix(info["base_pose"][3:7])
    pitch = np.degrees(np.arctan2(-rest.rotation[2, 0], rest.rotation[2, 2]))
    assert rest.position[2] == pytest.approx(info["base_pose"][2], abs=0.01)
    assert pitch == pytest.approx(np.degrees(np.arctan2(-rotation[2, 0], rotation[2, 2])), abs=1.5)


@pytest.mark.parametrize("value", [0.18, 0.25, 0.325])
def test_the_equilibrium_loads_agree_with_the_simulation_holding_a_tripod(space, value):
    """Within 0.04 of a joint's limit where PyBullet's body holds the tripod on three feet
    (measured on HEBI's kit geometry: 0.41 against 0.44 at 0.18 m, 0.57 / 0.59 at 0.25 m, 0.74 /
    0.74 at the stock 0.325 m). Longer legs, lifted at once, come down onto a lifted foot in
    PyBullet and share the load the check puts on three (0.80 against 0.71 at 0.35 m)."""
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
    assert measured == pytest.approx(predicted, abs=0.04)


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
