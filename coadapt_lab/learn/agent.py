"""The co-adaptation agent: population networks (all designs) and individual networks (one design).

Paper Section 4.2: the individual networks start as a copy of the population networks when a
design becomes active and train on that design's data, with a share of each batch (10 %) drawn
from the population buffer; the population networks train on every design's data.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch

from coadapt_lab.learn.buffers import ReplayData
from coadapt_lab.learn.input_scaling import InputScaling
from coadapt_lab.learn.sac import SAC
from coadapt_lab.project.config import SACConfig, ScheduleConfig

Progress = Callable[[int, int], None]  # (updates done, updates)
PROGRESS_EVERY = 25  # updates between progress reports


def _tell(progress: Progress | None, done: int, total: int) -> None:
    if progress is not None and (done % PROGRESS_EVERY == 0 or done == total):
        progress(done, total)


@contextmanager
def one_thread() -> Iterator[None]:
    """Act on one observation with one thread: a pool's threads, asleep between control steps,
    take about 9 ms to wake on a 2-core machine (a fifth of a 20 Hz period); one thread acts in
    about 1.5 ms (bench/hebi_loop.py). Training keeps every thread."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


class CoadaptationAgent:
    def __init__(
        self,
        n_obs: int,
        n_act: int,
        n_design: int,
        sac: SACConfig,
        schedule: ScheduleConfig,
        seed: int,
        input_scaling: InputScaling | None = None,
    ):
        self.sac_config, self.schedule = sac, schedule
        self.input_scaling = input_scaling  # what the networks see of an observation
        # to build a copy elsewhere
        self.init_args = (n_obs, n_act, n_design, sac, schedule, seed, input_scaling)
        self.generator = torch.Generator().manual_seed(seed)
        torch.manual_seed(seed)  # network initialisation
        self.rng = np.random.default_rng(seed)  # minibatch indices
        n_in = n_obs + n_design
        self.population = SAC(n_in, n_act, sac, self.generator)
        self.individual = SAC(n_in, n_act, sac, self.generator)
        self.individual.copy_from(self.population)
        self.design_id: int | None = None
        self.episodes_trained = 0

    # designs -----------------------------------------------------------------------------
    def activate_design(self, design_id: int) -> None:
        """Algorithm 1: pi_ind = pi_pop, Q_ind = Q_pop when a new design starts."""
        self.individual.copy_from(self.population)
        self.design_id = design_id

    @staticmethod
    def trial_noise(seed: int) -> torch.Generator:
        """A trial's own exploration noise, from its seed: a trial run again (after a stop, in
        another process) draws the same, and two trials never share it, trained on or not."""
        return torch.Generator().manual_seed(seed)

    def network_input(self, observations: np.ndarray) -> np.ndarray:
        """Observations (..., n_obs) in the robot's units as the networks see them."""
        return observations if self.input_scaling is None else self.input_scaling(observations)

    # training ----------------------------------------------------------------------------
    def train(
        self, replay: ReplayData, n_individual: int, n_population: int, progress: Progress | None = None
    ) -> dict[str, float]:
        """Run the individual then the population updates; returns the last losses of each.
        `progress` hears (updates done, updates) every PROGRESS_EVERY updates."""
        assert self.design_id is not None, "activate_design() first"
        sched, batch_size = self.schedule, self.sac_config.batch_size
        pop_start, pop_end = replay.population_indices(sched.population_buffer_capacity)
        ind = replay.individual_indices(self.design_id, sched.individual_buffer_capacity)
        metrics: dict[str, float] = {}
        if len(ind) and pop_end > pop_start:
            n_from_pop = int(round(sched.population_batch_fraction * batch_size))
            for done in range(n_individual):
                own = ind[self.rng.integers(0, len(ind), batch_size - n_from_pop)]
                shared = self.rng.integers(pop_start, pop_end, n_from_pop)
                batch = replay.batch(np.concatenate([own, shared]))
                metrics.update({f"ind_{k}": v for k, v in self.individual.update(batch).items()})
                _tell(progress, done + 1, n_individual + n_population)
        if pop_end > pop_start:
            for done in range(n_population):
                batch = replay.batch(self.rng.integers(pop_start, pop_end, batch_size))
                metrics.update({f"pop_{k}": v for k, v in self.population.update(batch).items()})
                _tell(progress, n_individual + done + 1, n_individual + n_population)
        return metrics

    # acting ------------------------------------------------------------------------------
    def act(
        self,
        observation: np.ndarray,
        scaled_design: np.ndarray,
        population: bool,
        deterministic: bool,
        noise: torch.Generator | None = None,
    ) -> np.ndarray:
        """(n_act,) action in [-1, 1] for one observation of the robot; a stochastic action
        draws from `noise` (a trial's own, `trial_noise`) or else the agent's generator."""
        sac = self.population if population else self.individual
        seen = self.network_input(observation)
        x = torch.from_numpy(np.concatenate([seen, scaled_design]).astype(np.float32))[None]
        with torch.no_grad(), one_thread():
            if deterministic:
                action = sac.actor.deterministic(x)
            else:
                action, _ = sac.actor.sample(x, noise or self.generator)
        return action[0].numpy().astype(np.float64)

    def is_finite(self) -> bool:
        return self.population.is_finite() and self.individual.is_finite()

    # persistence -------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "population": self.population.state_dict(),
            "individual": self.individual.state_dict(),
            "design_id": self.design_id,
            "episodes_trained": self.episodes_trained,
            "rng": {
                "torch_generator": self.generator.get_state(),
                "torch_global": torch.get_rng_state(),
                "numpy": self.rng.bit_generator.state,
                "python": random.getstate(),
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.population.load_state_dict(state["population"])
        self.individual.load_state_dict(state["individual"])
        self.design_id = state["design_id"]
        self.episodes_trained = int(state["episodes_trained"])
        self.generator.set_state(state["rng"]["torch_generator"])
        torch.set_rng_state(state["rng"]["torch_global"])
        self.rng.bit_generator.state = state["rng"]["numpy"]
        random.setstate(state["rng"]["python"])
