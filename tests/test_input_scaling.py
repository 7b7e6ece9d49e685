"""What the networks see (sac.observation_scaling): the planar robots' networks see joint
positions over their ranges and speeds x 0.1, as the paper's code feeds them, while the store
keeps rad and rad/s; Daisy's see the observation as it is; the exported policy scales as the
agent does."""

import numpy as np
import torch
from conftest import assert_user_error, configure, run_cli

from coadapt_lab.episodes.episode import Episode
from coadapt_lab.learn.export_policy import DeployedPolicy
from coadapt_lab.learn.learner import Learner
from coadapt_lab.project.directory import init_project, start_design
from coadapt_lab.robots.model import RobotModel


def _stored_episode(project, rng):
    model = RobotModel(project.design_space.original(), project.config.project.robot)
    n_obs, n = len(model.observation_names), model.n_joints
    observations = rng.normal(size=(6, n_obs)).astype(np.float32)
    observations[:, :n] = rng.uniform(model.lower_limits, model.upper_limits, (6, n))
    observations[:, n : 2 * n] = rng.uniform(-12, 12, (6, n))  # rad/s
    episode = Episode(
        observations=observations,
        actions=rng.uniform(-1, 1, (5, n)).astype(np.float32),
        rewards=np.zeros(5, np.float32),
        terminated=False,
        truncated=True,
    )
    design_id = start_design(project, project.design_space.original().as_dict(), "initial")
    episode_id = project.store.add_episode(design_id, episode)
    return model, observations, episode_id


def test_the_half_cheetahs_networks_see_joints_over_their_ranges_and_the_store_keeps_rad(tmp_path):
    with init_project(tmp_path / "lab", robot="half-cheetah", seed=0, preset="quick") as project:
        assert project.config.sac.observation_scaling == "joint-ranges"  # the robot's default
        model, raw, episode_id = _stored_episode(project, np.random.default_rng(0))
        n = model.n_joints
        learner = Learner.open(project)
        seen = learner.replay.batch(np.arange(5)).obs.numpy()[:, : raw.shape[1]]
        middle = (model.lower_limits + model.upper_limits) / 2
        half_range = (model.upper_limits - model.lower_limits) / 2
        np.testing.assert_allclose(seen[:, :n], (raw[:5, :n] - middle) / half_range, rtol=1e-5, atol=1e-6)
        assert np.all(np.abs(seen[:, :n]) <= 1 + 1e-6)
        np.testing.assert_allclose(seen[:, n : 2 * n], 0.1 * raw[:5, n : 2 * n], rtol=1e-5)
        np.testing.assert_array_equal(seen[:, 2 * n :], raw[:5, 2 * n :])  # base values as they are
        np.testing.assert_array_equal(project.store.episode(episode_id).observations, raw)

        design = learner.scaled_design(1)
        agent = learner.agent
        acted = agent.act(raw[0], design, population=True, deterministic=True)
        x = torch.from_numpy(np.concatenate([seen[0], design]).astype(np.float32))[None]
        with torch.no_grad():
            expected = agent.population.actor.deterministic(x)[0].numpy()
        np.testing.assert_allclose(acted, expected, rtol=1e-6)


def test_daisys_networks_see_the_observation_as_it_is(project):
    assert project.config.sac.observation_scaling == "none"
    _, raw, _ = _stored_episode(project, np.random.default_rng(1))
    seen = Learner.open(project).replay.batch(np.arange(5)).obs.numpy()[:, : raw.shape[1]]
    np.testing.assert_array_equal(seen, raw[:5])


def test_the_exported_policy_scales_the_observation_as_the_agent_does(project):
    project = configure(project, sac__observation_scaling="joint-ranges", sac__hidden_size=16)
    model, raw, _ = _stored_episode(project, np.random.default_rng(2))
    learner = Learner.open(project)
    design = learner.scaled_design(1)
    policy = DeployedPolicy(learner.agent.population.actor, design, model, 20.0, learner.agent.input_scaling)
    action = learner.agent.act(raw[0], design, population=True, deterministic=True)
    wanted = model.stand_pose + np.where(
        action >= 0,
        action * (model.action_high - model.stand_pose),
        action * (model.stand_pose - model.action_low),
    )
    with torch.no_grad():
        targets = policy(torch.from_numpy(raw[:1]), torch.from_numpy(wanted[None].astype(np.float32)))
    np.testing.assert_allclose(targets[0].numpy(), wanted, rtol=1e-5, atol=1e-5)


def test_an_unknown_scaling_is_one_line(project):
    text = (project.root / "coadapt.toml").read_text()
    (project.root / "coadapt.toml").write_text(
        text.replace('observation_scaling = "none"', 'observation_scaling = "unit"')
    )
    assert_user_error(run_cli("status", "-p", str(project.root)), "sac.observation_scaling", "joint-ranges")
