"""Physical plausibility of the simulated Daisy: these protect everything downstream."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from coadapt_lab.adapters.checker import check_adapter
from coadapt_lab.adapters.physics_probe import watch_random_actions
from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.adapters.registry import available_adapters, load_adapter
from coadapt_lab.errors import AdapterError, InvalidDesign
from coadapt_lab.project.config import SimConfig, make_config
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.gaits import Gait
from coadapt_lab.robots.tasks import heading

SPACE = DesignSpace.for_robot("daisy")
STAND_MIN_HEIGHT = 0.2  # m: the stock design stands with its chassis centre above this
UPRIGHT_TOLERANCE = 0.1  # rad of roll and pitch


@pytest.fixture(scope="module")
def sim():
    adapter = PyBulletSimAdapter()
    yield adapter
    adapter.close()


def rollout(sim, design, steps, policy):
    sim.mount(design)
    observation, info = sim.reset(0)
    poses, observations, torques = [info["base_pose"]], [observation], []
    for t in range(steps):
        observation, info = sim.step(policy(t))
        poses.append(info["base_pose"])
        observations.append(observation)
        torques.append(info["joint_torques"])
        if info["terminated"]:
            break
    return np.array(poses), np.array(observations), np.array(torques)


def test_the_stock_design_stands_for_five_seconds_on_the_zero_action(sim):
    poses, observations, _ = rollout(sim, SPACE.original(), 100, lambda t: np.zeros(18))
    assert len(poses) == 101, "terminated while standing"
    assert observations[-1, 42] > STAND_MIN_HEIGHT
    assert np.all(np.abs(observations[-1, 39:41]) < UPRIGHT_TOLERANCE)


DESIGNS_THAT_WALK = {
    "original": {},
    "short legs": {k: 0.25 for k in SPACE.names if k.endswith(("upper", "lower"))},
    "long lower legs": {k: 0.4 for k in SPACE.names if k.endswith("lower")},
}


@pytest.mark.parametrize("name", DESIGNS_THAT_WALK)
def test_a_scripted_tripod_gait_walks_forward_for_ten_seconds(sim, name):
    design = SPACE.from_mapping(DESIGNS_THAT_WALK[name], base=SPACE.original())
    poses, _, torques = rollout(sim, design, 200, lambda t: Gait.of("daisy").action(t, 20.0))
    assert len(poses) == 201, "terminated while walking"
    assert sim.task.rewards(poses, 20.0).sum() > 0
    assert (poses[-1, :3] - poses[0, :3]) @ heading(poses[0, 3:7]) > 0.3
    assert np.all(np.abs(torques) <= sim.model.effort_limits * (1 + 1e-6))


# the physics audit's drawn design 11: a short middle upper segment on a long lower one, whose
# shoulder is light only with the lower segment folded in (4.4 % chatter when the step was sized
# at the stand pose)
SHORT_MIDDLE_UPPER = [0.472, 0.488, 0.126, 0.448, 0.493, 0.484, -0.14, 0.189, 0.156]


@pytest.mark.parametrize("corner", ["low", "high", "mixed", "short middle upper"])
def test_designs_at_the_bounds_simulate_ten_seconds_of_random_actions_stably(corner):
    """The corners of the space under random actions: no joint chatters (its speed change
    flipping sign by over 1 rad/s each way on consecutive physics steps), no energy from nowhere,
    and the chassis of the all-short design, which its stand pose leaves on the ground (HEBI's
    shoulder axis is 0.1 m above the base axis), rests on it without sinking in (at 240 Hz it
    chattered on 99 % of steps)."""
    values = {
        "low": SPACE.low,
        "high": SPACE.high,
        "mixed": np.where(np.arange(9) % 2, SPACE.low, SPACE.high),
        "short middle upper": np.array(SHORT_MIDDLE_UPPER),
    }
    sim = PyBulletSimAdapter(SimConfig(episode_steps=200))
    sim.mount(SPACE.validate(values[corner]))
    probe, poses = watch_random_actions(sim, 0)
    clearance = sim.model.root_clearance(poses)
    sim.close()
    assert np.all(np.isfinite(poses))
    assert probe.chatter_share < 0.02
    assert probe.largest_excess < 1.0  # J in one control step beyond the motors' work
    if corner == "low":
        assert sim.model.standing_height() < 0.05  # the stand pose puts the chassis down
        assert clearance.min() > -0.002, "the chassis sank into the ground"


def test_the_physics_step_is_divided_only_where_a_design_needs_it():
    """The stock design keeps about the configured 240 Hz (and its speed); the all-short one,
    whose lower segments are light, gets a step fine enough for them."""
    sim = PyBulletSimAdapter(SimConfig())
    sim.mount(SPACE.original())
    stock = sim.physics_hz
    sim.mount(SPACE.validate(SPACE.low))
    short = sim.physics_hz
    sim.close()
    assert 240.0 <= stock <= 280.0  # its lightest joint over the working range: 260 Hz
    assert short > 4 * stock and short % 20.0 == 0.0  # whole physics steps per control step


ACTIONS = np.random.default_rng(7).uniform(-1, 1, (40, 18))


def test_same_seed_design_and_actions_give_the_identical_trajectory():
    design = SPACE.from_mapping({"middle_upper": 0.2}, base=SPACE.original())
    runs = []
    for _ in range(2):
        sim = PyBulletSimAdapter()
        runs.append(rollout(sim, design, 40, ACTIONS.__getitem__)[1])
        sim.close()
    assert np.array_equal(runs[0], runs[1])


def test_model_mass_and_lengths_match_pybullet(sim):
    design = SPACE.from_mapping({"front_upper": 0.45, "rear_lower": 0.15}, base=SPACE.original())
    sim.mount(design)
    sim.reset(0)
    assert sim.total_mass() == pytest.approx(sim.model.total_mass, rel=1e-9)
    frames = sim.link_world_frames()
    model_frames = sim.model.forward_kinematics(
        np.array([s[0] for s in sim._client.getJointStates(sim._body, sim._joint_ids)]),
        np.array(sum(map(list, sim._client.getBasePositionAndOrientation(sim._body)), [])),
    )
    for name, frame in frames.items():
        np.testing.assert_allclose(frame, model_frames[name], atol=1e-6)
    upper = frames["leg1/lower"][:3, 3] - frames["leg1/upper"][:3, 3]
    assert np.linalg.norm(upper) == pytest.approx(0.45, abs=1e-6)


def test_bad_input_gets_a_clear_error(sim):
    sim.close()
    fresh = PyBulletSimAdapter()
    with pytest.raises(AdapterError, match="before mount"):
        fresh.reset(0)
    fresh.mount(SPACE.original())
    with pytest.raises(AdapterError, match="step\\(\\) before reset"):
        fresh.step(np.zeros(18))
    fresh.reset(0)
    with pytest.raises(AdapterError, match="shape \\(18,\\)"):
        fresh.step(np.zeros(17))
    with pytest.raises(AdapterError, match="NaN"):
        fresh.step(np.full(18, np.nan))
    _, info = fresh.step(np.full(18, 3.0))
    assert info["n_clipped"] == 18
    with pytest.raises(InvalidDesign):
        fresh.mount(SPACE.original().__class__(SPACE, (0.9,) * 9))
    with pytest.raises(AdapterError, match="unknown adapter 'mars-rover'"):
        load_adapter("mars-rover")
    fresh.close()


def test_the_sim_passes_the_adapter_conformance_check():
    assert "daisy-sim" in available_adapters()
    adapter = load_adapter("daisy-sim")
    check_adapter(adapter, SPACE.original())
    adapter.close()


def test_the_gymnasium_environment_passes_check_env():
    import coadapt_lab.adapters.gymnasium_env  # noqa: F401  (registers the id)

    env = gym.make("coadapt/DaisyHexapod-v0", design={"front_upper": 0.3})
    check_env(env.unwrapped, skip_render_check=True)
    observation, _ = env.reset(seed=0, options={"design": {"rear_lower": 0.2}})
    assert observation.shape == (43,)
    env.close()


@pytest.mark.parametrize("robot", ["daisy", "half-cheetah", "walker", "hopper"])
def test_every_link_and_the_floor_have_the_intended_friction(robot):
    """Read back from PyBullet, not from our settings: 3.2.7 silently dropped a friction set in
    the same changeDynamics call as a joint's velocity cap, leaving its default 0.5. Daisy's rubber
    feet: 1.0 on 1.0; the planar robots: the paper's floor 0.8 and its links' 0.4 or 0.8."""
    sim = make_config(robot, 0, "paper").sim
    intended = {"daisy": (1.0, 1.0), "half-cheetah": (0.8, 0.4), "walker": (0.8, 0.8), "hopper": (0.8, 0.8)}
    assert (sim.floor_friction, sim.link_friction) == intended[robot]
    adapter = PyBulletSimAdapter(sim, robot)
    try:
        adapter.mount(DesignSpace.for_robot(robot).original())
        client, body = adapter._client, adapter._body
        frictions = {
            link: client.getDynamicsInfo(body, link)[1] for link in range(-1, client.getNumJoints(body))
        }
        assert frictions == pytest.approx(dict.fromkeys(frictions, sim.link_friction))
        assert client.getDynamicsInfo(adapter._plane, -1)[1] == pytest.approx(sim.floor_friction)
    finally:
        adapter.close()
