"""The optimisation-by-simulation baseline (paper Section 5): each candidate design is scored by
a rollout of the deterministic population policy on a simulation adapter that mounts it. Every
candidate starts from the same seeded start state, so their returns compare like for like."""

from __future__ import annotations

from typing import Any

import numpy as np

from coadapt_lab.adapters.base import HardwareAdapter
from coadapt_lab.adapters.rollout import run_episode
from coadapt_lab.learn.agent import CoadaptationAgent
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.tasks import Task


class SimObjective:
    def __init__(
        self,
        adapter: HardwareAdapter,
        agent: CoadaptationAgent,
        space: DesignSpace,
        task: Task,
        seed: int,
        pool: Any = None,
    ):
        """`pool` (a RolloutPool) runs the rollouts on Ray actors instead, with the same result."""
        self.adapter, self.agent, self.space, self.task, self.seed = adapter, agent, space, task, seed
        self.pool = pool
        self.n_rollouts = 0

    def __call__(self, designs: np.ndarray) -> np.ndarray:
        """(m, d) designs in SI units -> (m,) episode returns."""
        designs = np.asarray(designs)
        if self.pool is not None:
            self.n_rollouts += len(designs)
            return self.pool.returns(designs)
        return np.array([self._rollout(design) for design in designs])

    def _rollout(self, design: np.ndarray) -> float:
        self.adapter.mount(self.space.validate(design))
        scaled = self.space.to_unit(design).astype(np.float32)
        episode, interrupted = run_episode(
            self.adapter,
            lambda obs: self.agent.act(obs, scaled, population=True, deterministic=True),
            self.seed,
            self.task,
            purpose="eval",
        )
        if interrupted:
            raise KeyboardInterrupt  # Ctrl-C abandons the whole search, not one rollout
        self.n_rollouts += 1
        return episode.episode_return if episode is not None else 0.0
