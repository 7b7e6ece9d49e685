"""CMA-ES (Hansen, the `cma` package) over a box, with the same batched objective and result as
the PSO, for `--optimizer cmaes`. Searches in [0, 1]^d so one step size suits every parameter."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from coadapt_lab.propose.pso import (
    BatchObjective,
    Feasible,
    PSOSettings,
    SearchResult,
    discard_infeasible_leaders,
)


def cmaes_maximise(
    objective: BatchObjective,
    low: np.ndarray,
    high: np.ndarray,
    settings: PSOSettings,
    rng: np.random.Generator,
    progress: Callable[[int, int], None] | None = None,
    feasible: Feasible | None = None,
) -> SearchResult:
    """The PSO's budget: population = n_particles, generations = n_iterations. With `feasible`,
    the best is only ever a design that passes it."""
    import cma  # here: it imports matplotlib's pyplot, 1.5 s that a PSO proposal need not pay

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
        raw = objective(x)
        # every would-be leader is checked: a candidate set aside unchecked would mislead the update
        values = discard_infeasible_leaders(x, raw, best_value, feasible, max_failures=None)
        # a failed leader ranks just below the incumbent: the edge of the feasible region still
        # draws the search, which a last place would push away from an optimum on that edge
        floor = best_value if np.isfinite(best_value) else raw.min()
        ranked = np.where(np.isfinite(values), values, floor - 1e-9)
        strategy.tell(list(unit), list(-ranked))  # cma minimises
        i = int(np.argmax(values))
        if values[i] > best_value:
            best, best_value = x[i].copy(), float(values[i])
        history.append(best_value)
        last_x, last_values = x, values
        if progress:
            progress(iteration + 1, settings.n_iterations)
        if strategy.stop() and "maxiter" not in strategy.stop():
            break
    if best is None:  # no feasible design was met
        return SearchResult(x[0].copy(), -np.inf, history, last_x, last_values)
    return SearchResult(best, best_value, history, last_x, last_values)
