"""Design exploration (paper Section 4.3): uniform random designs, or novelty search, which
maximises the mean distance to the m nearest designs chosen so far (in the scaled space)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from coadapt_lab.errors import ProposalRefused
from coadapt_lab.propose.constraints import Constraints

MAX_DRAWS = 10_000


def random_design(
    constraints: Constraints,
    rng: np.random.Generator,
    stands: Callable[[np.ndarray], bool] = lambda free_values: True,
) -> np.ndarray:
    """(d,) a uniform random design, snapped, clear of every infeasible design, and one that
    `stands` (given the free parameters: it can carry itself)."""
    low, high = constraints.bounds()
    free = constraints.free
    for _ in range(MAX_DRAWS // 100):
        candidates = constraints.snap(constraints.expand(rng.uniform(low, high, (100, len(low)))))
        for i in np.flatnonzero(constraints.intrusion(candidates) == 0):
            if stands(candidates[i, free]):
                return candidates[i]
    raise ProposalRefused(
        f"no random design in {MAX_DRAWS} draws is clear of the infeasible designs and stands; "
        "lower proposal.infeasible_distance or loosen the constraints"
    )


class NoveltyObjective:
    """Mean scaled distance from each candidate to its m nearest chosen designs."""

    def __init__(self, constraints: Constraints, chosen: np.ndarray, n_neighbours: int):
        self.constraints = constraints
        self.chosen = constraints.space.to_unit(np.asarray(chosen, dtype=float))
        self.m = max(1, min(n_neighbours, len(self.chosen)))

    def __call__(self, free_values: np.ndarray) -> np.ndarray:
        designs = self.constraints.expand(free_values)
        scaled = self.constraints.space.to_unit(designs)
        distance = np.linalg.norm(scaled[:, None, :] - self.chosen[None, :, :], axis=2)
        nearest = np.partition(distance, self.m - 1, axis=1)[:, : self.m]
        return self.constraints.penalise(designs, nearest.mean(axis=1))
