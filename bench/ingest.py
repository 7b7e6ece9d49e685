"""Ingest speed: the time to validate and store one 1000-step episode file without training
(target, issue 6: under 50 ms), and the training time per episode with the paper's schedule
(1000 individual + 250 population updates, networks 3 x 200, batch 256).

    python bench/ingest.py [--files 20]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from coadapt_lab.episodes.episode import Episode
from coadapt_lab.episodes.episode_file import EpisodeLayout, write_episode_file
from coadapt_lab.learn.learner import Learner
from coadapt_lab.project.directory import init_project, start_design
from coadapt_lab.trials.ingest import import_files


def episode(rng: np.random.Generator, layout: EpisodeLayout, n_steps: int = 1000) -> Episode:
    """Random observations within what ingest accepts of a real trial (its ranges)."""
    poses = np.zeros((n_steps + 1, 7), np.float32)
    poses[:, 6] = 1.0
    poses[:, 0] = np.cumsum(rng.uniform(0, 0.01, n_steps + 1))
    observations = rng.uniform(layout.observation_low, layout.observation_high, (n_steps + 1, layout.n_obs))
    if layout.yaw_index is not None:
        observations[0, layout.yaw_index] = 0.0  # yaw counts from the start's heading
    return Episode(
        observations=observations.astype(np.float32),
        actions=rng.uniform(-1, 1, (n_steps, 18)).astype(np.float32),
        rewards=np.zeros(n_steps, np.float32),
        terminated=False,
        truncated=True,
        base_poses=poses,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--files", type=int, default=20)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        with init_project(Path(tmp) / "lab", robot="daisy", seed=0, preset="paper") as project:
            start_design(project, project.design_space.original().as_dict(), "initial")
            layout = project.episode_layout()
            folder = Path(tmp) / "runs"
            folder.mkdir()
            paths = []
            for i in range(args.files):
                path = folder / f"episode-{i:03d}.npz"
                write_episode_file(
                    path, episode(rng, layout), {"robot": "daisy", "design_id": 1}, 20.0, with_rewards=False
                )
                paths.append(path)
            import_files(project, paths[:1], train=False)  # warm up imports and caches
            started = time.perf_counter()
            report = import_files(project, paths[1:], train=False)
            if not report.imported:
                raise SystemExit(f"no file was imported: {report.rejected[:1]}")
            per_file = (time.perf_counter() - started) / len(report.imported)
            print(
                f"validate + store a 1000-step episode file (no training): {per_file * 1e3:.1f} ms "
                f"(mean of {len(report.imported)}; target < 50 ms)"
            )
            learner = Learner.open(project)
            schedule = project.config.schedule
            pending = learner.untrained_episodes()
            n_collect = schedule.population_policy_episodes  # a design's first rounds only collect data
            for episode_id in pending[: n_collect + 1]:  # ... and the population does not train yet
                learner.train_round(episode_id)
            learner.schedule = replace(schedule, population_training_after_designs=0)
            started = time.perf_counter()
            learner.train_round(pending[n_collect + 1])
            seconds = time.perf_counter() - started
            print(
                f"training per episode, paper schedule ({schedule.individual_updates_per_episode} individual + "
                f"{schedule.population_updates_per_episode} population updates, checkpoint included): {seconds:.1f} s"
            )


if __name__ == "__main__":
    main()
