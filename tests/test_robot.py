import numpy as np
import pytest
import yourdfpy
from hypothesis import given, settings
from hypothesis import strategies as st

from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.urdf import urdf_path, urdf_text

SPACE = DesignSpace.for_robot("daisy")
designs = st.tuples(*[st.floats(p.low, p.high) for p in SPACE.parameters]).map(SPACE.validate)


@given(designs)
@settings(max_examples=20, deadline=None)
def test_segment_lengths_come_from_the_design(design):
    model = RobotModel(design)
    values = design.as_dict()
    frames = model.forward_kinematics(np.zeros(18))
    for limb in model.limbs:
        upper, lower = values[f"{limb.group}_upper"], values[f"{limb.group}_lower"]
        assert model.link(f"{limb.name}/upper").length == upper
        assert model.link(f"{limb.name}/lower").length == lower
        shoulder_to_elbow = frames[f"{limb.name}/lower"][:3, 3] - frames[f"{limb.name}/upper"][:3, 3]
        assert np.linalg.norm(shoulder_to_elbow) == pytest.approx(upper, abs=1e-9)
        elbow_to_foot = frames[f"{limb.name}/foot"][:3, 3] - frames[f"{limb.name}/lower"][:3, 3]
        along_lower = frames[f"{limb.name}/lower"][:3, 0]  # the foot sits beside the segment's axis
        assert elbow_to_foot @ along_lower == pytest.approx(lower, abs=1e-9)


@given(designs)
@settings(max_examples=10, deadline=None)
def test_base_range_is_offset_by_the_design(design):
    model = RobotModel(design)
    for limb in model.limbs:
        joint = next(j for j in model.joints if j.name == f"{limb.name}/base")
        offset = design.as_dict()[f"{limb.group}_base_offset"]
        assert joint.lower == pytest.approx(-0.35 + offset)
        assert joint.upper == pytest.approx(0.35 + offset)


def test_actions_map_zero_to_stand_and_ends_to_the_working_range_within_the_limits():
    model = RobotModel(SPACE.original())
    np.testing.assert_allclose(model.action_to_positions(np.zeros(18)), model.stand_pose)
    ranges = np.array([j.action_range for j in model.joints])
    high = np.minimum(model.stand_pose + ranges, model.upper_limits)
    low = np.maximum(model.stand_pose - ranges, model.lower_limits)
    np.testing.assert_allclose(model.action_to_positions(np.ones(18)), high)
    np.testing.assert_allclose(model.action_to_positions(-np.ones(18)), low)
    # the base joints span their whole (design-offset) range
    np.testing.assert_allclose(high[0::3], model.upper_limits[0::3])
    assert np.all(low[1::3] > model.lower_limits[1::3]) and np.all(low[2::3] > model.lower_limits[2::3])
    a = np.random.default_rng(0).uniform(-1, 1, 18)
    np.testing.assert_allclose(model.positions_to_action(model.action_to_positions(a)), a, atol=1e-9)


def test_left_and_right_legs_are_mirror_images():
    model = RobotModel(SPACE.original())
    q = model.action_to_positions(np.random.default_rng(1).uniform(-1, 1, 18))
    for leg in range(3):  # give each right leg its left partner's joint angles
        q[3 * (2 * leg + 1) : 3 * (2 * leg + 2)] = q[3 * 2 * leg : 3 * (2 * leg + 1)]
    frames = model.forward_kinematics(q)
    for left, right in (("leg1", "leg2"), ("leg3", "leg4"), ("leg5", "leg6")):
        a, b = frames[f"{left}/foot"][:3, 3], frames[f"{right}/foot"][:3, 3]
        np.testing.assert_allclose(a * [1, -1, 1], b, atol=1e-12)


def test_urdf_is_accepted_by_an_independent_parser_with_the_same_lengths():
    design = SPACE.from_mapping({"front_upper": 0.41, "rear_lower": 0.17}, base=SPACE.original())
    model = RobotModel(design)
    urdf = yourdfpy.URDF.load(str(urdf_path(model)), load_meshes=False)
    assert len(urdf.robot.links) == len(model.links) and len(urdf.robot.joints) == 18
    elbow = urdf.joint_map["leg1_elbow"]
    assert elbow.origin[0, 3] == pytest.approx(0.41, abs=1e-6)
    mass = sum(link.inertial.mass for link in urdf.robot.links)
    assert mass == pytest.approx(model.total_mass, rel=1e-6)


def test_urdf_is_cached_per_design(tmp_path):
    a = RobotModel(SPACE.original())
    b = RobotModel(SPACE.from_mapping({"front_upper": 0.2}, base=SPACE.original()))
    assert urdf_path(a, tmp_path) == urdf_path(a, tmp_path)
    assert urdf_path(a, tmp_path) != urdf_path(b, tmp_path)
    assert urdf_path(a, tmp_path).read_text() == urdf_text(a)


@pytest.mark.parametrize("robot", ["daisy", "half-cheetah", "walker", "hopper"])
def test_the_root_clearance_is_the_distance_pybullet_finds_from_the_root_to_the_ground(robot):
    """An independent check of the root's shapes and of their URDF orientation (a pitched
    capsule once came out along x): at random root poses, the lowest point of the root's shapes
    is as far above the ground as PyBullet's closest points put the root link."""
    from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter

    sim = PyBulletSimAdapter(robot=robot)
    sim.mount(sim.design_space.original())
    sim.reset(0)
    p, rng = sim._client, np.random.default_rng(0)
    for _ in range(10):
        if sim.model.planar:
            for joint, q in zip(sim._planar_ids, (0.0, rng.uniform(0.1, 1.0), rng.uniform(-1.5, 1.5))):
                p.resetJointState(sim._body, joint, q, 0.0)
        else:
            tilt = p.getQuaternionFromEuler(rng.uniform(-0.8, 0.8, 3))
            p.resetBasePositionAndOrientation(sim._body, [0, 0, rng.uniform(0.05, 0.4)], tilt)
        position, orientation, _, _ = sim._root_state()
        clearance = sim.model.root_clearance(np.array([[*position, *orientation]]))[0]
        closest = p.getClosestPoints(sim._body, sim._plane, 2.0, linkIndexA=sim._root)
        assert clearance == pytest.approx(min(c[8] for c in closest), abs=0.002)
    sim.close()
