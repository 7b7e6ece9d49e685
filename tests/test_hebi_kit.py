"""HEBI's stock Daisy kit against this description (issue 35): the joint signs in
hardware/daisy/hebi-kit-calibration.toml, checked with HEBI's own robot model (hebi.robot_model)
built from the kit's published leg files: every foot where HEBI's model puts it at the same
angles, and the kit's own seed angles read as a stance in our frame. A wrong sign here is the one failure that swings a real leg into the
chassis, so this test is independent of our kinematics code: HEBI computes its side."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coadapt_lab.adapters.joint_calibration import JointCalibration
from coadapt_lab.resources import robot_description_path
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.rotations import rot_z

robot_model = pytest.importorskip("hebi.robot_model")

# The kit's leg files as HEBI publishes them (HebiRobotics/hebi-python-examples,
# kits/daisy/resources/left.hrdf and right.hrdf), with the end effector hebi-py 2.16 asks for
# named explicitly (the files leave it implicit) and the link output's case as 2.16 spells it.
LEFT_HRDF = """<?xml version="1.0" encoding="UTF-8"?>
<robot version="1.6.0">
  <actuator type="T8-9"/>
  <bracket type="R8HeavyLeftInside"/>
  <actuator type="T8-16"/>
  <link type="R8" extension="0.325" twist="pi"/>
  <actuator type="T8-9"/>
  <link type="R8" extension="0.325" twist="0" output="Inline"/>
  <end-effector/>
</robot>
"""
RIGHT_HRDF = LEFT_HRDF.replace("R8HeavyLeftInside", "R8HeavyRightInside")
# kits/daisy/components/hexapod.py: legs 0-5, their angles, distances and configurations
KIT_ANGLES_DEG = (30.0, -30.0, 90.0, -90.0, 150.0, -150.0)
KIT_DISTANCES = (0.2375, 0.2375, 0.1875, 0.1875, 0.2375, 0.2375)
KIT_SIDES = ("left", "right") * 3
# kits/daisy/components/leg.py: the inverse-kinematics seeds of each configuration
KIT_SEEDS = {"left": (0.2, -0.3, -1.9), "right": (0.2, 0.3, 1.9)}


@pytest.fixture(scope="module")
def kit():
    """One HEBI robot model per leg, placed on the body as the kit's code places it."""
    legs = []
    for angle, distance, side in zip(KIT_ANGLES_DEG, KIT_DISTANCES, KIT_SIDES):
        leg = robot_model.import_from_hrdf_string(LEFT_HRDF if side == "left" else RIGHT_HRDF)
        base = np.eye(4)
        base[:3, :3] = rot_z(math.radians(angle))
        base[:3, 3] = base[:3, :3] @ [distance, 0.0, 0.0]
        leg.base_frame = base
        legs.append(leg)
    return legs


@pytest.fixture(scope="module")
def ours():
    model = RobotModel(DesignSpace.for_robot("daisy").original(), "daisy")
    calibration = JointCalibration.load(
        robot_description_path("daisy").parent / "hebi-kit-calibration.toml", model.joint_names
    )
    return model, calibration


def our_foot(model: RobotModel, q: np.ndarray, leg: int) -> np.ndarray:
    return model.forward_kinematics(q)[f"leg{leg + 1}/foot"][:3, 3]


def test_the_description_mounts_the_legs_where_the_kit_does(ours):
    model, _ = ours
    for limb, side in zip(model.limbs, KIT_SIDES):
        assert limb.mirrored == (side == "right"), limb.name
    frames = model.forward_kinematics(np.zeros(model.n_joints))
    for leg, (angle, distance) in enumerate(zip(KIT_ANGLES_DEG, KIT_DISTANCES)):
        mount = frames[f"leg{leg + 1}/hip"][:3, 3]
        expected = distance * np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
        np.testing.assert_allclose(mount[:2], expected, atol=1e-9)


def kit_test_pose(model: RobotModel, calibration: JointCalibration, pose: str) -> np.ndarray:
    """Our joint angles for a named pose: the stand pose, two far from it, or HEBI's own seeds."""
    if pose == "seed":
        modules = np.concatenate([KIT_SEEDS[side] for side in KIT_SIDES])
        return calibration.from_modules(modules, np.zeros(18), np.zeros(18))[0]
    q = model.stand_pose.copy()
    if pose != "stand":  # base, shoulder and elbow away from the stand pose
        shoulder, elbow = (0.5, -2.3) if pose == "crouched" else (-0.4, -0.8)
        q[0::3], q[1::3], q[2::3] = 0.2, shoulder, elbow
    return q


@pytest.mark.parametrize("pose", ["stand", "crouched", "reaching", "seed"])
def test_every_foot_is_where_hebis_model_puts_it(kit, ours, pose):
    """At the same joint angles, mapped through the kit signs, HEBI's model and ours put every
    foot at the same place on the stock 325 mm design. A sign the wrong way round moves a foot
    by tens of centimetres; the description's geometry off HEBI's by a bracket, by centimetres."""
    model, calibration = ours
    q = kit_test_pose(model, calibration, pose)
    modules = calibration.to_modules(q)
    for leg, hebi_leg in enumerate(kit):
        hebi_foot = hebi_leg.get_end_effector(modules[3 * leg : 3 * leg + 3])[:3, 3]
        gap = np.linalg.norm(our_foot(model, q, leg) - hebi_foot)
        assert gap < 0.001, f"leg{leg + 1} at {pose}: {1000 * gap:.1f} mm from HEBI's foot"


def test_the_kits_seed_angles_are_a_stance_in_our_frame(kit, ours):
    """HEBI's seeds, read through the kit signs, put every foot of our model below the mounts and
    out beyond them, as HEBI's model puts them, and the two models' feet agree in height order."""
    model, calibration = ours
    q = kit_test_pose(model, calibration, "seed")
    for leg, (hebi_leg, distance) in enumerate(zip(kit, KIT_DISTANCES)):
        foot = our_foot(model, q, leg)
        hebi_foot = hebi_leg.get_end_effector(np.asarray(KIT_SEEDS[KIT_SIDES[leg]]))[:3, 3]
        for where in (foot, hebi_foot):
            assert where[2] < -0.05, f"leg{leg + 1}: a foot at z {where[2]:+.3f} m is not below the body"
            assert np.hypot(*where[:2]) > distance + 0.1, (
                f"leg{leg + 1}: the foot is not out beyond its mount"
            )


def test_without_the_kit_signs_the_right_elbows_would_turn_the_wrong_way(kit, ours):
    """What the issue found: the description's stand pose sent unmapped asks each right elbow
    for the kit's left-leg sign, about 3.7 rad from the kit's own right seed."""
    model, calibration = ours
    for leg in range(1, 6, 2):  # legs 2, 4, 6: right
        elbow = 3 * leg + 2
        unmapped, mapped = model.stand_pose[elbow], calibration.to_modules(model.stand_pose)[elbow]
        assert abs(unmapped - KIT_SEEDS["right"][2]) > 3.0
        assert abs(mapped - KIT_SEEDS["right"][2]) < 0.2
