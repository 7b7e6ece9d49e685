"""Robot descriptions: a small robot parses and builds; each kind of bad description is one line
naming the file, the line and the key."""

import json
import textwrap

import numpy as np
import pytest

from coadapt_lab.errors import ConfigError
from coadapt_lab.resources import robot_description_path
from coadapt_lab.robots.description import parse_description
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.model import RobotModel

JOINT_BODY = 'actuator = "servo"\nlower = -1.0\nupper = 1.0\nstand = 0.0\naction_range = 0.5\n'
SMALL = textwrap.dedent(
    """
    [robot]
    name = "stick"
    simulation = "pybullet-sim"
    root = "body"

    [task]
    kind = "walk-forward"
    fall_height = 0.03

    [actuators.servo]
    mass = 0.2
    peak_torque = 5.0
    effort_limit = 4.0
    position_kp = 10.0
    damping = 0.1
    max_speed = 5.0
    radius = 0.02
    length = 0.04

    [materials.pla]
    density = 1240.0

    [observation]
    base = ["vx", "height"]

    [[links]]
    name = "body"
    [[links.parts]]
    shape = "box"
    size = [0.2, 0.1, 0.05]
    mass = 1.0

    [templates.arm]
    [[templates.arm.mount_parts]]
    actuator = "servo"
    visible = false
    collides = false
    [[templates.arm.links]]
    name = "bar"
    fabricated = true
    [[templates.arm.links.parts]]
    shape = "tube"
    outer_diameter = 0.02
    inner_diameter = 0.0
    material = "pla"
    [[templates.arm.links.parts]]
    name = "foot"
    shape = "sphere"
    size = [0.01]
    mass = 0.01
    at = 1.0
    [[templates.arm.joints]]
    name = "hinge"
    parent = "@mount"
    child = "bar"
    axis = [0.0, 0.0, 1.0]
    {JOINT_BODY}
    [[limbs]]
    name = "left"
    template = "arm"
    mount = "body"
    mount_radius = 0.1
    mount_angle_deg = 90.0

    [[limbs]]
    name = "right"
    template = "arm"
    mount = "body"
    mirrored = true
    mount_radius = 0.1
    mount_angle_deg = -90.0

    [[design]]
    name = "bar_length"
    unit = "m"
    low = 0.1
    high = 0.3
    original = 0.2
    sets = ["left/bar.length", "right/bar.length"]
    """
).replace("{JOINT_BODY}", JOINT_BODY)


def parsed(tmp_path, text=SMALL):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return parse_description("stick", path), path


def test_a_small_robot_parses_into_links_joints_and_a_mirrored_pair(tmp_path):
    description, _ = parsed(tmp_path)
    assert [link.name for link in description.links] == ["body", "left/bar", "right/bar"]
    assert [joint.name for joint in description.joints] == ["left/hinge", "right/hinge"]
    left, right = description.joints
    assert left.axis == (0.0, 0.0, 1.0) and right.axis == (0.0, 0.0, -1.0)  # reflected
    np.testing.assert_allclose(left.origin, (0.0, 0.1, 0.0), atol=1e-12)
    # the body carries both servos at the mount points
    assert len(description.link("body").parts) == 3
    assert description.parameters[0].sets[1].element == "right/bar"


def error_of(tmp_path, old, new):
    assert old in SMALL, old
    with pytest.raises(ConfigError) as caught:
        parsed(tmp_path, SMALL.replace(old, new, 1))
    message = str(caught.value)
    assert "\n" not in message
    return message


def cited_line(tmp_path, message):
    number = int(message.split(":")[1])
    return (tmp_path / "robot.toml").read_text().splitlines()[number - 1]


@pytest.mark.parametrize(
    "old,new,needles",
    [
        ('child = "bar"', 'child = "nowhere"', ["missing link", "left/nowhere"]),
        ('sets = ["left/bar.length", "right/bar.length"]', "sets = []", ["design.sets", "at least one"]),
        ('sets = ["left/bar.length", "right/bar.length"]', 'sets = ["left/arm.length"]', ["left/arm.length"]),
        ("original = 0.2", "original = 0.5", ["design.original", "within [low, high]"]),
        ("mass = 1.0", "mass = -1.0", ["links.parts.mass", "positive"]),
        ("size = [0.2, 0.1, 0.05]", "size = [0.2, -0.1, 0.05]", ["links.parts.size", "positive"]),
        ('actuator = "servo"\nlower', 'actuator = "motor"\nlower', ["joints.actuator", "servo"]),
        ('template = "arm"', 'template = "leg"', ["limbs.template", "arm"]),
        ("axis = [0.0, 0.0, 1.0]", "axis = [0.0, 0.0, 2.0]", ["joints.axis", "unit vector"]),
        ('root = "body"', 'root = "torso"', ["robot.root", "a link name"]),
        ("low = 0.1", "low = 0.4", ["design.low", "less than high"]),
        ('root = "body"', 'inertials = "mujoco"\nroot = "body"', ["robot.inertials", "mjcf-loader"]),
        ('root = "body"', 'feedforward = "gravity"\nroot = "body"', ["robot.feedforward", "stance-weight"]),
        (
            'root = "body"',
            'inertials = "mjcf-loader"\nroot = "body"',
            ["link body has a box part", "capsules only"],
        ),
        (
            "mass = 0.2\npeak_torque",
            'control = "velocity"\nmass = 0.2\npeak_torque',
            ["actuators.servo.control", "torque"],
        ),
        # issue 36: every key known, every name unique, every number physical
        ("mass = 1.0", "mass = 1e308", ["links.parts.mass", "<= 10000"]),
        ("mass = 1.0", "mass = 1e-300", ["links.parts.mass", ">= 1e-06"]),
        ("low = 0.1", "low = -0.1", ["design.low", "a length above 0"]),
        ("stand = 0.0", "stand = 2.0", ["joints.stand", "within the joint's limits"]),
        ("mount_radius = 0.1", "mount_radius = 7.0", ["limbs.mount_radius", "a mount on the body"]),
        (
            "fall_height = 0.03",
            "fall_hieght = 0.05\nfall_height = 0.03",
            ["task.fall_hieght", "a parameter of"],
        ),
        ("density = 1240.0", "colour = 'red'\ndensity = 1240.0", ["materials.pla.colour", "unknown key"]),
        ('shape = "box"', 'rpy_deg = [0, 0, 90]\nshape = "box"', ["links.parts.rpy_deg", "unknown key"]),
        ('unit = "m"', 'units = "m"\nunit = "m"', ["design.units", "unknown key"]),
    ],
)
def test_a_bad_description_is_one_line_naming_the_file_line_and_key(tmp_path, old, new, needles):
    message = error_of(tmp_path, old, new)
    assert message.startswith(f"{tmp_path / 'robot.toml'}:"), message
    for needle in needles:
        assert needle in message, message
    if "." in needles[0]:  # a key's error cites the key's own line
        assert cited_line(tmp_path, message).strip() == new.split("\n")[0], message


def test_two_design_parameters_or_links_with_one_name_are_refused(tmp_path):
    second = SMALL[SMALL.index("[[design]]") :]
    message = error_of(tmp_path, second, second + "\n" + second)
    assert "two design parameters are named 'bar_length'" in message
    message = error_of(
        tmp_path,
        "[templates.arm]",
        '[[links]]\nname = "body"\n[[links.parts]]\nshape = "sphere"\nsize = [0.01]\nmass = 0.1\n\n[templates.arm]',
    )
    assert "two links are named 'body'" in message


def test_joints_that_form_a_cycle_are_refused(tmp_path):
    extra = (
        '\n[[joints]]\nname = "loop"\nparent = "left/bar"\nchild = "body"\naxis = [0.0, 1.0, 0.0]\n'
        + JOINT_BODY
    )
    with pytest.raises(ConfigError, match="two parents|cycle"):
        parsed(tmp_path, SMALL + extra)


def test_the_model_of_a_design_takes_its_lengths_masses_and_feet_from_the_description(tmp_path, monkeypatch):
    description, _ = parsed(tmp_path)
    monkeypatch.setattr("coadapt_lab.robots.model.robot_description", lambda robot: description)
    monkeypatch.setattr("coadapt_lab.robots.designs.robot_description", lambda robot: description)
    space = DesignSpace.for_robot("stick")
    model = RobotModel(space.from_mapping({"bar_length": 0.3}), "stick")
    bar = model.link("left/bar")
    tube_mass = np.pi * 0.01**2 * 0.3 * 1240.0
    assert bar.length == 0.3
    assert bar.inertial.mass == pytest.approx(tube_mass + 0.01)
    assert model.link("body").inertial.mass == pytest.approx(1.0 + 2 * 0.2)
    frames = model.forward_kinematics(np.zeros(2))
    # each bar points outwards along its mount angle: +y on the left, -y on the right
    np.testing.assert_allclose(frames["left/foot"][:3, 3], (0.0, 0.4, 0.0), atol=1e-12)
    np.testing.assert_allclose(frames["right/foot"][:3, 3], (0.0, -0.4, 0.0), atol=1e-12)
    assert model.observation_names[-2:] == ("base/vx", "base/height")


def test_adding_a_robot_is_a_data_only_change(tmp_path):
    """A robot defined in a folder of the lab's own goes through init, next-design and an
    episode on the simulation without any code knowing its name."""
    from conftest import run_cli

    robots = tmp_path / "robots"
    (robots / "stick").mkdir(parents=True)
    (robots / "stick" / "robot.toml").write_text(SMALL)
    env = {"COADAPT_LAB_ROBOTS": str(robots)}
    lab = tmp_path / "lab"
    assert run_cli("init", str(lab), "--robot", "stick", "--preset", "quick", env=env).returncode == 0
    toml = (lab / "coadapt.toml").read_text()
    (lab / "coadapt.toml").write_text(toml.replace("support_check = true", "support_check = false"))
    proposed = run_cli("next-design", "-p", str(lab), "--json", "--no-record", env=env)
    assert proposed.returncode == 0, proposed.stderr
    ran = run_cli(
        "ingest-episodes",
        "-p",
        str(lab),
        "--adapter",
        "pybullet-sim",
        "--episodes",
        "1",
        "--no-record",
        "--sync",  # the robot is the subject; training beside the trial is test_background_training's
        env=env,
    )
    assert ran.returncode == 0, ran.stderr
    status = json.loads(run_cli("status", "-p", str(lab), "--json", env=env).stdout)
    assert status["robot"] == "stick" and status["totals"]["episodes"] == 1, status
    exported = run_cli("export-parts", "-p", str(lab), "--out", str(tmp_path / "parts"), "--json", env=env)
    assert exported.returncode == 0, exported.stderr
    assert sorted(part["part"] for part in json.loads(exported.stdout)["segments"]) == [
        "left-bar",
        "right-bar",
    ]
    unknown = run_cli("init", str(tmp_path / "other"), "--robot", "spot", env=env)
    assert "stick" in unknown.stderr and "daisy" in unknown.stderr


def test_a_gait_names_limbs_of_the_robot(tmp_path):
    good = SMALL + '\n[gait]\nperiod = 1.0\ngroups = [["left"], ["right"]]\n'
    description, _ = parsed(tmp_path, good)
    assert description.gait.groups == (("left",), ("right",))
    with pytest.raises(ConfigError) as caught:
        parsed(tmp_path, good.replace('[["left"], ["right"]]', '[["left", "middle"]]'))
    assert "gait.groups" in str(caught.value) and "'middle' is not one of left, right" in str(caught.value)


def test_a_torque_actuator_needs_no_controller_and_a_robot_takes_one_control(tmp_path):
    """control = "torque": an effort at |action| 1 and a top speed, no gains; a robot whose
    joints mixed position and torque actuators would give an action two meanings."""
    torque = '[actuators.motor]\ncontrol = "torque"\neffort_limit = 3.0\nmax_speed = 8.0\n\n[materials.pla]'
    text = SMALL.replace("[materials.pla]", torque, 1).replace(
        'actuator = "servo"\nlower', 'actuator = "motor"\nlower'
    )
    description, _ = parsed(tmp_path, text)
    assert description.control == "torque"
    assert {j.actuator.effort_limit for j in description.joints} == {3.0}
    position_joint = (
        '\n[[joints]]\nname = "extra"\nparent = "body"\nchild = "tail"\naxis = [0.0, 1.0, 0.0]\n'
        + JOINT_BODY
        + '\n[[links]]\nname = "tail"\n[[links.parts]]\nshape = "sphere"\nsize = [0.01]\nmass = 0.01\n'
    )
    with pytest.raises(ConfigError, match="mix controls"):
        parsed(tmp_path, text + position_joint)


def test_the_feed_forward_is_refused_on_a_robot_without_position_controlled_feet(tmp_path):
    """HEBI's stance feed-forward shares a body's weight over its feet through position loops:
    on the torque-driven Half-Cheetah it names the key and what it needs, in one line."""
    text = robot_description_path("half-cheetah").read_text()
    path = tmp_path / "robot.toml"
    path.write_text(text.replace("[robot]\n", '[robot]\nfeedforward = "stance-weight"\n', 1))
    with pytest.raises(ConfigError) as caught:
        parse_description("half-cheetah", path)
    message = str(caught.value)
    assert "\n" not in message and "robot.feedforward" in message and "feet" in message
