"""CMA-ES (Hansen, the `cma` package) over a box, with the same batched objective and result as
the PSO, for `--optimizer cmaes`. Searches in [0, 1]^d so one step size suits every parameter."""

from __future__ import annotations

from collections.abc import Callable

import cma
import numpy as np

from coadapt_lab.propose.pso import BatchObjective, PSOSettings, SearchResult


def cmaes_maximise(
    objective: BatchObjective,
    low: np.ndarray,
    high: np.ndarray,
    settings: PSOSettings,
    rng: np.random.Generator,
    progress: Callable[[int, int], None] | None = None,
) -> SearchResult:
    """The PSO's budget: population = n_particles, generations = n_iterations."""
    low, high = np.asarray(low, float), np.asarray(high, float)
    d = len(low)
    options = {
        "bounds": [np.zeros(d).tolist(), np.ones(d).tolist()],
        "popsize": settings.n_particles,
        "maxiter": settings.n_iterations,
        "seed": int(rng.integers(1, 2**31 - 1)),
        "verbose": -9,
    }
    strategy = cma.CMAEvolutionStrategy(rng.uniform(0, 1, d).tolist(), 0.3, options)
    best, best_value, history = None, -np.inf, []
    last_x, last_values = None, None
    for iteration in range(settings.n_iterations):
        unit = np.clip(np.asarray(strategy.ask()), 0.0, 1.0)
        x = low + unit * (high - low)
        values = objective(x)
        strategy.tell(list(unit), list(-values))  # cma minimises
        i = int(np.argmax(values))
        if values[i] > best_value:
            best, best_value = x[i].copy(), float(values[i])
        history.append(best_value)
        last_x, last_values = x, values
        if progress:
            progress(iteration + 1, settings.n_iterations)
        if strategy.stop() and "maxiter" not in strategy.stop():
            break
    assert best is not None
    return SearchResult(best, best_value, history, last_x, last_values)
