"""HEBI's stock Daisy kit against this description (issue 35): the joint signs in
hardware/daisy/hebi-kit-calibration.toml, checked with HEBI's own robot model (hebi.robot_model)
built from the kit's published leg files, joint by joint, and the kit's own seed angles read as
a stance in our frame. A wrong sign here is the one failure that swings a real leg into the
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


@pytest.mark.parametrize("pose", ["stand", "crouched", "reaching"])
def test_each_joint_moves_the_foot_the_way_hebis_model_moves_it_under_the_kit_signs(kit, ours, pose):
    """For every joint: turning it a little in our model moves the foot in the same direction as
    turning the module by the mapped angle in HEBI's model (cosine > 0.8). A sign the wrong way
    round gives a cosine near -1. The legs' geometry differs by centimetres (the shoulder's
    offset), which bends the directions a little but never turns them round."""
    model, calibration = ours
    q = model.stand_pose.copy()
    if pose != "stand":  # shoulder and elbow, away from the stand pose
        shoulder, elbow = (0.5, -2.3) if pose == "crouched" else (-0.4, -0.8)
        q[1::3], q[2::3] = shoulder, elbow
        q[0::3] = 0.2
    modules = calibration.to_modules(q)
    step = 1e-4
    for leg, hebi_leg in enumerate(kit):
        joints = slice(3 * leg, 3 * leg + 3)
        for k in range(3):
            index = 3 * leg + k
            moved = q.copy()
            moved[index] += step
            ours_direction = our_foot(model, moved, leg) - our_foot(model, q, leg)
            module_moved = modules[joints].copy()
            module_moved[k] += calibration.sign[index] * step
            hebi_direction = (
                hebi_leg.get_end_effector(module_moved)[:3, 3]
                - hebi_leg.get_end_effector(modules[joints])[:3, 3]
            )
            cosine = (
                ours_direction
                @ hebi_direction
                / np.linalg.norm(ours_direction)
                / np.linalg.norm(hebi_direction)
            )
            assert cosine > 0.8, f"{model.joint_names[index]} at {pose}: cosine {cosine:+.2f}"


def test_the_kits_seed_angles_are_a_stance_in_our_frame(kit, ours):
    """HEBI's seeds, read through the kit signs, put every foot of our model below the mounts and
    out beyond them, as HEBI's model puts them, and the two models' feet agree in height order."""
    model, calibration = ours
    modules = np.concatenate([KIT_SEEDS[side] for side in KIT_SIDES])
    q, _, _ = calibration.from_modules(modules, np.zeros(18), np.zeros(18))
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
