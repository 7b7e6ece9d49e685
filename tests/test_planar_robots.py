"""The paper's three planar tasks (Half-Cheetah, Walker, Hopper) as robot descriptions: their
numbers against the paper and PyBullet's own MJCF models, their behaviour in the simulation,
their Gymnasium environments and the whole loop on each."""

from __future__ import annotations

import json
import math
from pathlib import Path
from xml.etree import ElementTree

import gymnasium as gym
import numpy as np
import pybullet
import pybullet_data
import pytest
import yourdfpy
from gymnasium.utils.env_checker import check_env

from coadapt_lab.adapters.gymnasium_env import environment_id
from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter, silenced
from coadapt_lab.project.config import make_config
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.gaits import Gait
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.tasks import RunForward
from coadapt_lab.robots.urdf import urdf_path
from tests.conftest import run_cli

# robot -> (states, actions, design dimensions) and the design's nominal lengths: the paper's
# appendix; the Half-Cheetah's front leg as the paper's code's half_cheetah.xml has it
PAPER = {
    "half-cheetah": ((17, 6, 6), (0.29, 0.3, 0.188, 0.266, 0.212, 0.14), (0.8, 2.0)),
    "walker": ((17, 6, 6), (0.45, 0.5, 0.2, 0.45, 0.5, 0.2), (0.5, 1.5)),
    "hopper": ((13, 4, 5), (0.7, 0.15, 0.33, 0.32, 0.25), (0.5, 2.0)),
}
ROBOTS = tuple(PAPER)
MJCF = {"half-cheetah": "half_cheetah.xml", "walker": "walker2d.xml", "hopper": "hopper.xml"}


def _adapter(robot: str) -> PyBulletSimAdapter:
    adapter = PyBulletSimAdapter(make_config(robot, 0, "paper").sim, robot)
    adapter.mount(adapter.design_space.original())
    return adapter


def _roll(adapter: PyBulletSimAdapter, actions, steps: int) -> np.ndarray:
    """(steps + 1, 7) base poses of one episode from seed 0."""
    _, info = adapter.reset(0)
    poses = [info["base_pose"]]
    for t in range(steps):
        _, info = adapter.step(actions(t))
        poses.append(info["base_pose"])
    return np.array(poses)


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_description_has_the_papers_dimensions_and_design(robot):
    (n_obs, n_act, n_design), lengths, (low, high) = PAPER[robot]
    adapter = PyBulletSimAdapter(make_config(robot, 0, "paper").sim, robot)
    space = DesignSpace.for_robot(robot)
    assert (adapter.spec.n_obs, adapter.spec.n_act, space.dim) == (n_obs, n_act, n_design)
    assert [p.unit for p in space.parameters] == ["×"] * n_design
    assert [t.scale for targets in space.targets for t in targets] == list(lengths)
    if robot == "hopper":  # the nose has its own bounds
        assert (space.low[0], space.high[0]) == (0.5, 4.0)
        assert np.all(space.low[1:] == low) and np.all(space.high[1:] == high)
    else:
        assert np.all(space.low == low) and np.all(space.high == high)
    # a factor scales exactly the segment it names
    model = RobotModel(space.from_mapping({space.names[1]: 1.5}, base=space.original()), robot)
    element = space.targets[1][0].element
    assert model.lengths[element] == pytest.approx(1.5 * lengths[1])
    # one action per 0.0165 s, held for 4 physics steps (the paper's code, PyBullet's envs)
    assert adapter.spec.episode_steps == 1000 and adapter.spec.control_hz == pytest.approx(1 / 0.0165)
    assert adapter.n_substeps == 4
    assert not make_config(robot, 0, "paper").sac.auto_alpha  # the paper's fixed alpha 0.01


def _links_in_pybullet(path: str) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """link -> (mass, principal inertia, centre of mass at the zero pose relative to the torso's)
    of the body in an MJCF (.xml) or URDF file, as PyBullet loads it."""
    with silenced():
        client = pybullet.connect(pybullet.DIRECT)
    try:
        if path.endswith(".xml"):
            (body,) = pybullet.loadMJCF(path, physicsClientId=client)
        else:
            flags = pybullet.URDF_USE_INERTIA_FROM_FILE
            body = pybullet.loadURDF(path, flags=flags, useFixedBase=True, physicsClientId=client)
        n = pybullet.getNumJoints(body, physicsClientId=client)
        for j in range(n):
            pybullet.resetJointState(body, j, 0.0, physicsClientId=client)
        links = {}
        for j in range(n):
            mass, _, principal = pybullet.getDynamicsInfo(body, j, physicsClientId=client)[:3]
            if mass > 1e-3:  # not a planar carriage or a joint's dummy link
                name = pybullet.getJointInfo(body, j, physicsClientId=client)[12].decode()
                com = pybullet.getLinkState(body, j, physicsClientId=client)[0]
                links[name] = (mass, np.sort(principal), np.array(com))
        torso = links["torso"][2]
        return {name: (mass, principal, com - torso) for name, (mass, principal, com) in links.items()}
    finally:
        pybullet.disconnect(client)


def _scaled_mjcf(path: str, name: str, factor: float, folder: Path) -> str:
    """A copy of an MJCF file with body `name`'s segment scaled by `factor`, as the paper's code
    scales it: its capsule's half-length and position, and where its child body starts."""

    def scaled(vector: str) -> str:
        return " ".join(str(float(v) * factor) for v in vector.split())

    tree = ElementTree.parse(path)
    body = next(b for b in tree.iter("body") if b.get("name") == name)
    geom = body.find("geom")
    radius, half_length = geom.get("size").split()
    geom.set("size", f"{radius} {float(half_length) * factor}")
    geom.set("pos", scaled(geom.get("pos")))
    for child in body.findall("body"):
        child.set("pos", scaled(child.get("pos")))
    out = folder / Path(path).name
    tree.write(out)
    return str(out)


@pytest.mark.parametrize("robot", ("half-cheetah", "walker"))
def test_every_link_is_spread_as_pybullets_own_mjcf_loader_spreads_it(robot, tmp_path):
    """PyBullet's environments (and the paper's code) load these bodies with loadMJCF, which puts
    each link's mass at its joint with a box's inertia over its shapes' bounds (robot.py,
    mjcf_loader_inertial): ours match it link by link, on the original design and with a
    segment scaled (the Half-Cheetah's MJCF geoms are the paper's; PyBullet's file gives the
    feet other masses, so the inertia is compared per kilogram)."""
    space = DesignSpace.for_robot(robot)
    mjcf = f"{pybullet_data.getDataPath()}/mjcf/{MJCF[robot]}"
    cases = [(space.original(), mjcf)]
    if robot == "half-cheetah":  # the Walker's MJCF is in world coordinates: the original only
        scaled = space.from_mapping({"bthigh": 1.5}, base=space.original())
        cases.append((scaled, _scaled_mjcf(mjcf, "bthigh", 1.5, tmp_path)))
    for design, path in cases:
        model = RobotModel(design, robot)
        theirs = _links_in_pybullet(path)
        ours = _links_in_pybullet(str(urdf_path(model)))
        assert set(ours) == set(theirs)
        for name, (mass, principal, com) in ours.items():
            their_mass, their_principal, their_com = theirs[name]
            np.testing.assert_allclose(
                principal / mass, their_principal / their_mass, rtol=2e-3, err_msg=name
            )
            # the Half-Cheetah's joints sit up to 3 cm from the MJCF's (robot.toml), 4 cm with a
            # segment at 1.5x; a mass at its capsule's centre, not its joint, is 7-22 cm off
            atol = 0.05 if robot == "half-cheetah" else 1e-3
            np.testing.assert_allclose(com, their_com, atol=atol, err_msg=name)
    model = RobotModel(space.original(), robot)
    assert model.link("torso").inertial.mass == pytest.approx(theirs["torso"][0], rel=1e-4)
    if robot == "half-cheetah":  # the paper's own half_cheetah.xml, loaded by PyBullet (issue 33)
        assert model.total_mass == pytest.approx(21.2, abs=0.05)
        assert model.link("bfoot").inertial.mass == pytest.approx(1.66, abs=0.005)
        assert model.link("ffoot").inertial.mass == pytest.approx(1.34, abs=0.005)
    else:
        for link in model.links:
            assert link.inertial.mass == pytest.approx(theirs[link.name][0], rel=1e-4)


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_urdf_passes_an_independent_parser_with_a_planar_root(robot):
    space = DesignSpace.for_robot(robot)
    model = RobotModel(space.from_mapping({space.names[-1]: 1.3}, base=space.original()), robot)
    urdf = yourdfpy.URDF.load(str(urdf_path(model)), load_meshes=False)
    kinds = {joint.name: joint.type for joint in urdf.robot.joints}
    assert [kinds[name] for name in ("planar_x", "planar_z", "planar_pitch")] == [
        "prismatic",
        "prismatic",
        "continuous",
    ]
    assert sum(kind == "revolute" for kind in kinds.values()) == model.n_joints
    mass = sum(link.inertial.mass for link in urdf.robot.links)
    assert mass == pytest.approx(model.total_mass, abs=1e-4)  # the carriages weigh 1 mg each


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_zero_action_comes_to_rest_on_the_ground(robot):
    adapter = _adapter(robot)
    start_height = adapter.model.standing_height() + adapter.config.start_drop_height
    poses = _roll(adapter, lambda t: np.zeros(adapter.spec.n_act), 300)
    adapter.close()
    assert poses[:, 2].max() <= start_height + 0.02  # nothing launches it
    assert poses[:, 2].min() > 0.0
    assert np.abs(poses[-30:, 0] - poses[-1, 0]).max() < 0.02  # still for the last half second
    assert np.allclose(poses[:, 1], 0.0, atol=1e-9)  # it stays in its plane


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_scripted_gait_moves_forward(robot):
    """The description's gait (one torque sinusoid per joint): the Half-Cheetah gallops for 5 s
    without falling; the Walker and the Hopper, which no open loop keeps up under torque control,
    lunge forward before they fall."""
    adapter = _adapter(robot)
    gait = Gait.of(robot)
    poses = _roll(adapter, lambda t: gait.action(t, adapter.spec.control_hz), 300)
    adapter.close()
    task = adapter.task
    fallen = np.nonzero(poses[:, 2] < task.fall_height)[0]
    if robot != "half-cheetah":
        assert len(fallen) and poses[fallen[0], 0] > {"walker": 0.08, "hopper": 0.25}[robot]
    else:
        assert not task.summary(poses).fell and poses[-1, 0] > 1.8
        rewards = task.rewards(poses, adapter.spec.control_hz)
        assert rewards.sum() > 0


def test_the_planar_rewards_are_the_papers():
    # Half-Cheetah: max(v / 10, 0), v the forward speed
    cheetah = RunForward(scale=0.1)
    upright = [0.0, 0.0, 0.0, 1.0]
    poses = np.array([[0.0, 0, 0.6, *upright], [0.05, 0, 0.6, *upright], [0.02, 0, 0.6, *upright]])
    np.testing.assert_allclose(cheetah.rewards(poses, 60.0), [0.05 * 60 / 10, 0.0], rtol=1e-6)
    # Walker: (h > 0.8) * (max(v, 0) + 1) / 10 - 0.01 |pitch|
    walker = RunForward(scale=0.1, alive_bonus=1.0, min_height=0.8, pitch_penalty=0.1)
    pitched = [0.0, math.sin(0.1), 0.0, math.cos(0.1)]  # 0.2 rad about +y
    poses = np.array([[0.0, 0, 1.2, *upright], [0.03, 0, 1.2, *pitched], [0.06, 0, 0.7, *upright]])
    expected = [(0.03 * 60 + 1) / 10 - 0.01 * 0.2, 0.0]
    np.testing.assert_allclose(walker.rewards(poses, 60.0), expected, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_gymnasium_environment_passes_check_env(robot):
    import coadapt_lab.adapters.gymnasium_env  # noqa: F401  (registers the ids)

    (n_obs, n_act, _), _, _ = PAPER[robot]
    env = gym.make(environment_id(robot))
    check_env(env.unwrapped, skip_render_check=True)
    first = DesignSpace.for_robot(robot).names[0]
    observation, _ = env.reset(seed=0, options={"design": {first: 1.4}})
    assert observation.shape == (n_obs,) and env.action_space.shape == (n_act,)
    assert env.unwrapped.adapter.model.lengths == RobotModel(env.unwrapped.design, robot).lengths
    env.close()


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_whole_loop_runs_on_the_quick_preset(robot, tmp_path):
    """init, three designs of `run` (an exploitation among them), status, report; export-parts
    says there is nothing to fabricate."""
    lab = tmp_path / "lab"
    assert run_cli("init", str(lab), "--robot", robot, "--preset", "quick").returncode == 0
    config = lab / "coadapt.toml"
    text = config.read_text()
    for key, value in (
        ("episodes_initial_design", 3),
        ("episodes_per_design", 3),
        ("episode_steps", 40),
        ("min_episodes_to_exploit", 4),
        # what this test holds is the loop, not the learning: a tenth of the preset's updates
        ("individual_updates_per_episode", 15),
        ("population_updates_per_episode", 5),
        (
            "settle_steps",
            20,
        ),  # the settled start is test_the_half_cheetah_starts_as_the_papers_code_starts_it
    ):
        text = text.replace(f"\n{key} = ", f"\n{key} = {value}\n# was ", 1)
    config.write_text(text)
    ran = run_cli("run", "-p", str(lab), "--designs", "3", "--no-record", timeout=600)  # ~15 s when quiet
    assert ran.returncode == 0, ran.stderr
    status = json.loads(run_cli("status", "-p", str(lab), "--json").stdout)
    assert len(status["designs"]) == 3 and all(d["episodes"] >= 3 for d in status["designs"])
    assert any(d["origin"] == "exploit" for d in status["designs"])
    assert run_cli("report", "-p", str(lab), "--out", str(tmp_path / "report")).returncode == 0
    parts = run_cli("export-parts", "-p", str(lab), "1")
    assert parts.returncode == 1 and "no fabricated links" in parts.stderr and "Traceback" not in parts.stderr


@pytest.mark.parametrize("robot", ROBOTS)
def test_actions_are_torques_as_the_papers_code_applies_them(robot):
    """torque = effort_limit * clip(a, -1, 1) on every joint, held over the control step (the
    Half-Cheetah's 0.9 x gear: 108 N*m on the back thigh at a = 1)."""
    adapter = _adapter(robot)
    adapter.reset(0)
    action = np.linspace(-1.5, 1.5, adapter.spec.n_act)
    _, info = adapter.step(action)
    adapter.close()
    assert all(name.endswith("/torque") for name in adapter.spec.action_names)
    assert np.allclose(info["joint_torques"], adapter.model.effort_limits * np.clip(action, -1, 1))
    if robot == "half-cheetah":
        assert adapter.model.effort_limits.tolist() == [108.0, 81.0, 54.0, 81.0, 54.0, 27.0]


def _mjcf_joint_damping(robot: str, joint: str) -> float:
    """A joint's damping as the MJCF states it: its own, else the file's default (the Hopper's
    pelvis joint, the paper's addition, is not in hopper.xml)."""
    root = ElementTree.parse(f"{pybullet_data.getDataPath()}/mjcf/{MJCF[robot]}").getroot()
    default = root.find("default/joint").get("damping", 0.0)
    stated = root.find(f".//joint[@name='{joint}']")
    return float(default if stated is None else stated.get("damping", default))


@pytest.mark.parametrize("robot", ROBOTS)
def test_each_joint_keeps_the_damping_its_mjcf_states(robot):
    """PyBullet's MJCF loader drops joint damping; without it a light link in flight spun past its
    limit and the limit's correction added energy (the Hopper gained 162 J in one control step)."""
    model = RobotModel(DesignSpace.for_robot(robot).original(), robot)
    for name, joint in zip(model.joint_names, model.joints):
        assert joint.actuator.damping == _mjcf_joint_damping(robot, name), name


@pytest.mark.parametrize("robot", ["half-cheetah", "hopper"])  # the Walker's 0.1 hardly shows in 20 ms
def test_the_simulation_applies_each_joints_damping(robot):
    """In zero gravity, a joint spun alone at 1 rad/s (away from its nearer limit) loses speed over
    20 ms as its damping c predicts, (1 - c h / I) per physics step of h seconds, I its effective
    inertia with the rest of the body free; without damping it would keep nearly all of it."""
    adapter = _adapter(robot)
    p, body = adapter._client, adapter._body
    p.setGravity(0, 0, 0)
    inertias = adapter._effective_inertias()  # at the stand pose
    h = 1.0 / adapter.physics_hz
    steps = round(0.02 / h)
    x, z, pitch = adapter._planar_ids
    checked = []
    for i, (j, joint) in enumerate(zip(adapter._joint_ids, adapter.model.joints)):
        for other, position in zip(adapter._joint_ids, adapter.model.stand_pose):
            p.resetJointState(body, other, position, 0.0)
        for planar, position in ((x, 0.0), (z, 3.0), (pitch, 0.0)):  # in the air, at rest
            p.resetJointState(body, planar, position, 0.0)
        stand = adapter.model.stand_pose[i]
        direction = 1.0 if stand < (joint.lower + joint.upper) / 2 else -1.0
        p.resetJointState(body, j, stand, direction)
        for _ in range(steps):
            p.stepSimulation()
        predicted_loss = 1.0 - (1.0 - adapter.actuators.damping[i] * h / inertias[i]) ** steps
        if predicted_loss > 0.2:
            loss = 1.0 - direction * p.getJointState(body, j)[1]
            assert loss == pytest.approx(predicted_loss, rel=0.3), adapter.model.joint_names[i]
            checked.append(joint.name)
    adapter.close()
    assert len(checked) >= 3


@pytest.mark.parametrize("robot", ["walker", "hopper"])
def test_no_start_state_puts_the_body_into_the_ground(robot):
    """The start's joint noise can lower a foot below the stand pose's: the body then starts
    higher, not in the ground, whose contact threw it out (the Hopper's first physics step gained
    up to 290 J so). Five drawn designs, four start states each: nothing deeper than 0.1 mm."""
    adapter = PyBulletSimAdapter(make_config(robot, 0, "paper").sim, robot)
    space = adapter.design_space
    deepest = 0.0
    for values in space.sample(np.random.default_rng(0), 5):
        adapter.mount(space.validate(values))
        for seed in range(4):
            adapter.reset(seed)
            adapter._client.performCollisionDetection()  # contacts as the start pose has them
            contacts = adapter._client.getContactPoints(adapter._body)
            deepest = min([deepest, *(c[8] for c in contacts)])  # contactDistance: < 0 overlaps
    adapter.close()
    assert deepest > -1e-4


@pytest.mark.parametrize("corner", ["original", "low"])
def test_the_hopper_stays_on_the_ground_under_random_actions(corner):
    """It stands at 1.13 m; PyBullet's velocity cap once launched it to 3-14 m, and on short
    segments a 242 Hz step gained hundreds of kJ. Its peak stays within 0.87 m of its stance."""
    from coadapt_lab.adapters.physics_probe import watch_random_actions

    adapter = PyBulletSimAdapter(make_config("hopper", 0, "paper").sim, "hopper")
    space = adapter.design_space
    adapter.mount(space.original() if corner == "original" else space.validate(space.low))
    _, poses = watch_random_actions(adapter, 0)
    standing = adapter.model.standing_height()
    adapter.close()
    assert np.all(np.isfinite(poses))
    assert poses[:, 2].max() < standing + 0.87


def test_the_half_cheetah_starts_as_the_papers_code_starts_it():
    """Each joint drawn within +-0.5 rad, the body dropped and settled at low gravity with its
    joints held: the episode starts at rest on the ground, in a different pose for each seed."""
    adapter = _adapter("half-cheetah")
    starts = []
    for seed in range(3):
        observation, info = adapter.reset(seed)
        n = adapter.model.n_joints
        # drawn within +-0.5 rad; a held joint may yield a little as the body lands
        assert np.all(np.abs(observation[:n] - adapter.model.stand_pose) <= 0.5 + 0.15)
        assert np.abs(observation[n : 2 * n]).max() < 0.5  # at rest
        assert 0.0 < adapter.model.root_clearance(info["base_pose"][None])[0] < 0.6  # down, not hanging
        starts.append(observation[:n])
    adapter.close()
    assert np.ptp(np.array(starts), axis=0).max() > 0.2


def test_a_torque_controlled_robot_refuses_a_policy_export_and_a_csv_trial_with_one_line(tmp_path):
    """Both speak of a robot's joint position targets, which a torque-controlled robot's actions
    are not: one line each, nothing written."""
    from coadapt_lab.episodes.episode_csv import episode_from_csv
    from coadapt_lab.errors import InvalidEpisode, LabError
    from coadapt_lab.learn.export_policy import export_design_policy
    from coadapt_lab.project.directory import init_project, start_design

    with init_project(tmp_path / "lab", robot="half-cheetah", seed=0, preset="quick") as project:
        start_design(project, project.design_space.original().as_dict(), "initial")
        out = tmp_path / "policy.onnx"
        with pytest.raises(LabError, match="torque-controlled") as refused:
            export_design_policy(project, None, "onnx", out)
        assert "\n" not in str(refused.value) and not out.exists()
        model = RobotModel(project.design_space.original(), "half-cheetah")
        with pytest.raises(InvalidEpisode, match="torque-controlled"):
            episode_from_csv(tmp_path / "trial.csv", model, 60.0, project.config.task)
