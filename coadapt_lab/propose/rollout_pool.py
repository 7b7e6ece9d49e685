"""The simulation baseline's rollouts on Ray actors (`next-design --strategy sim --workers N`).

Each actor builds its own simulation (a PyBullet client lives in its process and does not
pickle) and its own copy of the agent from the proposer's state, on one torch thread, and scores
the designs it is sent with the serial path's own code (SimObjective: the same seed, the same
start state, the deterministic population policy), so the returns equal the serial ones.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coadapt_lab.project.config import SACConfig, ScheduleConfig, SimConfig
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.tasks import Task

# below this many rollouts a local Ray's start (seconds) costs more than the cores it adds
AUTO_MIN_ROLLOUTS = 200


class RolloutWorker:
    """One simulation and one agent in a Ray actor's process."""

    def __init__(
        self,
        adapter_name: str,
        robot: str,
        sim: SimConfig,
        agent_shape: tuple[int, int, int, SACConfig, ScheduleConfig, int],
        agent_state: dict[str, Any],
        space: DesignSpace,
        task: Task,
        seed: int,
    ):
        import torch

        from coadapt_lab.adapters.registry import open_adapter
        from coadapt_lab.learn.agent import CoadaptationAgent
        from coadapt_lab.propose.sim_objective import SimObjective

        torch.set_num_threads(1)
        agent = CoadaptationAgent(*agent_shape)
        agent.load_state_dict(agent_state)
        self.adapter = open_adapter(adapter_name, robot, sim)
        self.objective = SimObjective(self.adapter, agent, space, task, seed)

    def returns(self, designs: np.ndarray) -> np.ndarray:
        return self.objective(designs)


class RolloutPool:
    """`n_workers` RolloutWorker actors; `returns(designs)` splits a swarm between them."""

    def __init__(self, ray: Any, n_workers: int, **worker_args: Any):
        actor = ray.remote(num_cpus=1)(RolloutWorker)
        self.ray = ray
        self.workers = [actor.remote(**worker_args) for _ in range(n_workers)]

    def returns(self, designs: np.ndarray) -> np.ndarray:
        chunks = [c for c in np.array_split(np.asarray(designs), len(self.workers)) if len(c)]
        pending = [w.returns.remote(c) for w, c in zip(self.workers, chunks)]
        return np.concatenate(self.ray.get(pending))

    def close(self) -> None:
        for worker in self.workers:
            self.ray.kill(worker)
