"""The learner: the critic tells designs apart, buffers rebuild, resume is exact. (How well SAC
learns a control task is a benchmark: bench/learn_pendulum.py.)"""

import math

import numpy as np
import pytest
import torch

from coadapt_lab.episodes.episode import Episode
from coadapt_lab.learn.agent import CoadaptationAgent
from coadapt_lab.learn.buffers import EpisodeArrays, ReplayData
from coadapt_lab.learn.learner import Learner
from coadapt_lab.learn.sac import SAC, Batch
from coadapt_lab.project.config import SACConfig, ScheduleConfig, make_config
from coadapt_lab.project.directory import open_project, start_design


def synthetic_episode(rng, design, n_steps=10, n_obs=4, n_act=2):
    """A task whose reward is known: r = 1 - |design - 0.5|^2 (design in [-1, 1]^2), per step."""
    observations = rng.normal(size=(n_steps + 1, n_obs)).astype(np.float32)
    actions = rng.uniform(-1, 1, (n_steps, n_act)).astype(np.float32)
    reward = 1.0 - float(np.sum((design - 0.5) ** 2))
    rewards = np.full(n_steps, reward, np.float32)
    return observations, actions, rewards


def test_the_population_critic_ranks_designs_by_their_known_value():
    rng = np.random.default_rng(0)
    designs = {i: rng.uniform(-1, 1, 2).astype(np.float32) for i in range(1, 9)}
    sac = SACConfig(n_hidden_layers=2, hidden_size=64, batch_size=128, lr=1e-3, gamma=0.9, compile="off")
    agent = CoadaptationAgent(4, 2, 2, sac, ScheduleConfig(), seed=0)
    replay = ReplayData(4, 2, designs)
    for design_id, design in designs.items():
        for _ in range(20):
            obs, act, rew = synthetic_episode(rng, design)
            replay.add(EpisodeArrays(design_id, obs, act, rew, False))
    agent.activate_design(8)
    agent.train(replay, n_individual=0, n_population=1500)
    starts, _ = replay.start_states()
    x = torch.from_numpy(starts[:32])
    scores, truth = [], []
    for design in designs.values():
        xi = torch.from_numpy(np.tile(design, (32, 1)))
        inputs = torch.cat([x, xi], 1)
        with torch.no_grad():
            q = agent.population.qf(torch.cat([inputs, agent.population.actor.deterministic(inputs)], 1))
        scores.append(float(q.min(0).values.mean()))
        truth.append(1.0 - float(np.sum((design - 0.5) ** 2)))
    rank_corr = np.corrcoef(np.argsort(np.argsort(scores)), np.argsort(np.argsort(truth)))[0, 1]
    assert rank_corr > 0.9, (scores, truth)


# project-level learner ---------------------------------------------------------------------
TINY = {
    "individual_updates_per_episode": 6,
    "population_updates_per_episode": 3,
    "population_training_after_designs": 1,
}


def tiny_project(project):
    """Shrink the learner's budgets in coadapt.toml (the way a lab would)."""
    text = (project.root / "coadapt.toml").read_text()
    for key, value in TINY.items():
        text = (
            "\n".join(
                f"{key} = {value}" if line.startswith(f"{key} =") else line for line in text.splitlines()
            )
            + "\n"
        )
    text = text.replace("hidden_size = 200", "hidden_size = 32").replace(
        "batch_size = 256", "batch_size = 32"
    )
    (project.root / "coadapt.toml").write_text(text)
    return open_project(project.root)


def store_episode(project, design_id, seed, n_steps=12):
    rng = np.random.default_rng(seed)
    episode = Episode(
        observations=rng.normal(size=(n_steps + 1, 43)).astype(np.float32),
        actions=rng.uniform(-1, 1, (n_steps, 18)).astype(np.float32),
        rewards=rng.normal(size=n_steps).astype(np.float32),
        terminated=bool(seed % 2),
        truncated=not seed % 2,
    )
    return project.store.add_episode(design_id, episode)


def weights(learner):
    return torch.cat(
        [
            p.detach().flatten()
            for sac in (learner.agent.population, learner.agent.individual)
            for p in [*sac.actor.parameters(), *sac.qf.parameters()]
        ]
    )


def store_scripted_episode(project, space, seed):
    """Episode `seed` of a script with three episodes per design."""
    design_id = 1 + seed // 3
    if project.store.current_design() is None or project.store.current_design().id < design_id:
        params = space.from_mapping({"front_upper": 0.2 + 0.05 * design_id}, base=space.original())
        start_design(project, params.as_dict(), "initial")
    return store_episode(project, design_id, seed)


def run_episodes(project, space, seeds, learner=None):
    learner = learner or Learner.open(project)
    for seed in seeds:
        episode_id = store_scripted_episode(project, space, seed)
        learner.add_stored_episode(episode_id, *project.store.episode_with_design(episode_id))
        learner.train_round(episode_id)
    return learner


def test_training_in_two_processes_with_a_stop_equals_training_in_one(tmp_path, space):
    from coadapt_lab.project.directory import init_project

    one = tiny_project(init_project(tmp_path / "one", "daisy", 1, "quick"))
    two = tiny_project(init_project(tmp_path / "two", "daisy", 1, "quick"))
    straight = run_episodes(one, space, range(8))
    run_episodes(two, space, range(5))
    two.close()
    resumed = run_episodes(open_project(tmp_path / "two"), space, range(5, 8))
    assert torch.equal(weights(straight), weights(resumed))
    assert straight.agent.population.n_updates == resumed.agent.population.n_updates > 0


def test_episodes_stored_after_the_last_checkpoint_are_trained_on_open(tmp_path, space):
    from coadapt_lab.project.directory import init_project

    one = tiny_project(init_project(tmp_path / "one", "daisy", 1, "quick"))
    two = tiny_project(init_project(tmp_path / "two", "daisy", 1, "quick"))
    straight = run_episodes(one, space, range(4))
    run_episodes(two, space, range(3))
    store_scripted_episode(two, space, 3)  # stored, then the process died before its training
    learner = Learner.open(open_project(tmp_path / "two"))
    assert learner.untrained_episodes() == [4]
    assert learner.catch_up() == 1
    assert torch.equal(weights(straight), weights(learner))


def test_a_corrupt_newest_checkpoint_falls_back_with_a_warning(project, space, caplog):
    project = tiny_project(project)
    learner = run_episodes(project, space, range(4))
    rows = project.store.checkpoints("agent")
    newest, previous = rows[0], rows[1]
    (project.networks_dir / newest["path"]).write_bytes(b"garbage")
    reopened = Learner.open(open_project(project.root))
    assert "corrupt" in caplog.text
    assert reopened.last_trained_episode == previous["after_episode_id"]
    assert reopened.untrained_episodes() == [4]
    reopened.catch_up()
    assert torch.equal(weights(reopened), weights(learner))


def test_checkpoints_keep_the_newest_few_and_one_per_finished_design(project, space):
    project = tiny_project(project)
    run_episodes(project, space, range(9))  # designs 1, 2, 3 with three episodes each
    rows = project.store.checkpoints("agent")
    keep = project.config.schedule.checkpoints_keep
    kept_designs = [r["design_id"] for r in rows]
    assert len(rows) == keep + 2
    assert kept_designs[:keep] == [3] * keep and sorted(kept_designs[keep:]) == [1, 2]
    files = sorted(p.name for p in project.networks_dir.iterdir())
    assert files == sorted(r["path"] for r in rows)


def test_buffers_rebuilt_from_the_store_equal_the_grown_ones(project, space):
    project = tiny_project(project)
    grown = run_episodes(project, space, range(7))
    rebuilt = Learner.open(open_project(project.root))
    assert rebuilt.replay.n_transitions == grown.replay.n_transitions == 7 * 12
    indices = np.arange(grown.replay.n_transitions)
    a, b = grown.replay.batch(indices), rebuilt.replay.batch(indices)
    for name in ("obs", "actions", "rewards", "next_obs", "dones"):
        assert torch.equal(getattr(a, name), getattr(b, name))
    assert float(a.dones.sum()) == 3  # seeds 1, 3, 5 terminated


def test_individual_batches_mix_in_the_population_share(project, space):
    project = tiny_project(project)
    learner = run_episodes(project, space, range(6))
    ind = learner.replay.individual_indices(2, 10**6)
    assert set(learner.replay.design_of.view[ind]) == {2}
    assert len(ind) == 3 * 12


@pytest.mark.parametrize("deterministic", [True, False])
def test_actions_are_bounded(deterministic):
    agent = CoadaptationAgent(43, 18, 9, SACConfig(hidden_size=16), ScheduleConfig(), seed=0)
    action = agent.act(np.ones(43, np.float32) * 100, np.zeros(9, np.float32), True, deterministic)
    assert action.shape == (18,) and np.all(np.abs(action) <= 1)


@pytest.mark.parametrize(("robot", "spread"), [("daisy", math.exp(-1.5)), ("half-cheetah", 1.0)])
def test_a_new_policy_explores_around_action_zero_with_its_robot_s_spread(robot, spread):
    """The paper's torque-driven bodies start as rlkit's networks do (std 1 before the tanh: on
    the Half-Cheetah this start doubled how far the learner ran, docs/task.md); a new Daisy policy
    stays near its stand pose."""
    sac_config = make_config(robot, 0, "paper").sac
    sac = SAC(20, 6, sac_config, torch.Generator().manual_seed(0))
    observations = torch.randn(2048, 20)
    with torch.no_grad():
        mean, raw_log_std = sac.actor.head(observations)
        drawn = sac.actor.draw(mean, raw_log_std, torch.randn(mean.shape))
        q = sac.qf(torch.cat([observations, drawn.action], 1))
    assert float(mean.abs().max()) < 0.05
    assert torch.allclose(drawn.std, torch.tensor(spread), rtol=0.02)
    pre_tanh = torch.atanh(drawn.action.clamp(-0.999999, 0.999999))
    assert abs(float(pre_tanh.std()) - spread) < 0.05 * spread + 0.01
    # rlkit's critics start with outputs within +-3e-3 of 0 (ours: nn.Linear's, ~0.1)
    assert (float(q.abs().max()) < 0.01) == (sac_config.network_init == "rlkit")


@pytest.mark.parametrize("entropy_in_target", [True, False])
def test_the_critic_s_target_counts_the_next_action_s_entropy_only_where_configured(entropy_in_target):
    """r + gamma min Q'(s', a') - alpha log pi(a'|s') (the SAC paper), or without the entropy
    term as rlkit's 2019 trainer, which the paper's code runs."""
    config = SACConfig(
        n_hidden_layers=1, hidden_size=16, batch_size=8, compile="off", auto_alpha=False, alpha=0.5,
        entropy_in_target=entropy_in_target,
    )  # fmt: skip
    sac = SAC(5, 2, config, torch.Generator().manual_seed(0))
    rng = torch.Generator().manual_seed(1)
    batch = Batch(
        obs=torch.randn(8, 5, generator=rng), actions=torch.rand(8, 2, generator=rng) * 2 - 1,
        rewards=torch.randn(8, 1, generator=rng), next_obs=torch.randn(8, 5, generator=rng),
        dones=torch.zeros(8, 1),
    )  # fmt: skip
    with torch.no_grad():  # the update's first draw is the next action
        next_actions, next_log_pi = sac.actor.sample(
            batch.next_obs, torch.Generator().set_state(sac.generator.get_state())
        )
        next_q = sac.qf_target(torch.cat([batch.next_obs, next_actions], -1)).min(0).values
        if entropy_in_target:
            next_q = next_q - 0.5 * next_log_pi
        target = batch.rewards + config.gamma * next_q
        q = sac.qf(torch.cat([batch.obs, batch.actions], -1))
        expected = float((q - target).pow(2).mean(dim=(1, 2)).sum())
    assert float(next_log_pi.abs().mean()) > 0.1  # the two targets differ
    assert sac.update(batch)["qf_loss"] == pytest.approx(expected, rel=1e-5)


def test_the_first_episodes_of_a_design_act_with_the_population_policy(project, space):
    project = tiny_project(project)
    learner = run_episodes(project, space, range(2))  # design 1 has two episodes
    n = project.config.schedule.population_policy_episodes
    assert learner.acts_with_population(1) == (2 < n)
    assert learner.acts_with_population(99)


def test_a_design_s_population_policy_episodes_only_collect_data(project, space):
    project = tiny_project(project)
    n = project.config.schedule.population_policy_episodes
    learner = run_episodes(project, space, range(n))
    assert learner.agent.individual.n_updates == 0 and learner.agent.population.n_updates == 0
    run_episodes(project, space, [n], learner)
    assert learner.agent.individual.n_updates == TINY["individual_updates_per_episode"]
