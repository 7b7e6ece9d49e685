"""Learning that can fail: a few trained episodes of the paper's SAC on the simulated stock
Daisy, and the evaluation policy must stay up and out-walk standing still. (The full learning
curve is bench/learn_to_walk.py; this is the budget CI can afford.)"""

import numpy as np
from conftest import configure

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.ingest import run_trials
from coadapt_lab.project import init_project, start_design
from coadapt_lab.rollout import run_episode

N_EPISODES = 10  # training episodes before the evaluation that is judged
MARGIN_M = 0.1  # forward distance beyond the zero action's


def test_after_a_few_trained_episodes_the_evaluation_policy_stands_and_beats_standing_still(tmp_path):
    with init_project(tmp_path / "lab", robot="daisy", seed=0, preset="paper") as project:
        project = configure(project, schedule__eval_every=N_EPISODES)
        start_design(project, project.design_space.original().as_dict(), "initial")
        adapter = PyBulletSimAdapter(project.config.sim)
        adapter.mount(project.design_space.original())
        with project.lock():
            report = run_trials(project, adapter, "daisy-sim", N_EPISODES)
        task = project.config.task
        (evaluation,) = [e for e in project.store.episode_summaries() if e.purpose == "eval"]
        seed = project.store.episode(evaluation.id).metadata["seed"]
        standing, _ = run_episode(adapter, lambda obs: np.zeros(18), seed, task)
        adapter.close()
    assert len([e for e in report.episodes if e["purpose"] == "train"]) == N_EPISODES
    walk, still = evaluation.walk, task.summary(standing.base_poses)
    assert not walk.fell, walk
    assert walk.forward_m > still.forward_m + MARGIN_M, (walk, still)
