"""Particle Swarm Optimisation over a box, for objectives that score a whole swarm at once.

The reference implementation scores one particle at a time; here the objective takes every
particle, (n_particles, d), and returns (n_particles,) values, so a learned critic scores the
swarm in one batched pass. Maximises.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

BatchObjective = Callable[[np.ndarray], np.ndarray]  # (n, d) -> (n,)
Feasible = Callable[[np.ndarray], bool]  # (d,) -> the design passes a costly check (it stands)
MAX_CHECKS_PER_ROUND = 5  # failed leader checks per iteration before the rest wait a round


@dataclass(frozen=True)
class PSOSettings:
    n_particles: int = 700
    n_iterations: int = 250
    c1: float = 0.5  # cognitive: pull towards each particle's own best
    c2: float = 0.3  # social: pull towards the swarm's best
    w: float = 0.9  # inertia


@dataclass
class SearchResult:
    best: np.ndarray  # (d,)
    best_value: float
    history: list[float] = field(default_factory=list)  # swarm best after each iteration
    final_positions: np.ndarray | None = None  # (n, d) particles' own bests
    final_values: np.ndarray | None = None  # (n,)


def discard_infeasible_leaders(
    x: np.ndarray,
    values: np.ndarray,
    floor: float,
    feasible: Feasible | None,
    max_failures: int | None = MAX_CHECKS_PER_ROUND,
) -> np.ndarray:
    """`values` with every candidate that would lead the search (beat `floor`) but fails
    `feasible` set to -inf. Candidates are checked best first and the first feasible one ends the
    walk, so the check runs only for would-be leaders: the search's best is always feasible.
    After `max_failures` failures the remaining would-be leaders are set aside unchecked for this
    round, which bounds the cost where a swarm presses against the feasible region's edge."""
    if feasible is None:
        return values
    values = np.array(values, dtype=float, copy=True)
    n_failed = 0
    for i in np.argsort(-values, kind="stable"):
        if not values[i] > floor:
            break
        if (max_failures is None or n_failed < max_failures) and feasible(x[i]):
            break
        values[i] = -np.inf
        n_failed += 1
    return values


def pso_maximise(
    objective: BatchObjective,
    low: np.ndarray,
    high: np.ndarray,
    settings: PSOSettings,
    rng: np.random.Generator,
    progress: Callable[[int, int], None] | None = None,
    feasible: Feasible | None = None,
) -> SearchResult:
    """Global-best PSO; positions are clipped to [low, high] so every evaluation is in bounds.
    With `feasible`, the swarm's best is only ever a design that passes it."""
    low, high = np.asarray(low, float), np.asarray(high, float)
    span = high - low
    n, d = settings.n_particles, len(low)
    x = rng.uniform(low, high, (n, d))
    v = rng.uniform(-span, span, (n, d)) * 0.1
    # the swarm's best is kept apart from the particles' own bests, which are never checked
    values = discard_infeasible_leaders(x, objective(x), -np.inf, feasible, max_failures=None)
    own_best, own_value = x.copy(), values.copy()
    g = int(np.argmax(values))
    best, best_value = x[g].copy(), float(values[g])
    history = []
    for iteration in range(settings.n_iterations):
        r1, r2 = rng.random((n, d)), rng.random((n, d))
        v = settings.w * v + settings.c1 * r1 * (own_best - x) + settings.c2 * r2 * (best - x)
        v = np.clip(v, -span, span)
        x = np.clip(x + v, low, high)
        values = discard_infeasible_leaders(x, objective(x), best_value, feasible)
        improved = values > own_value
        own_best[improved], own_value[improved] = x[improved], values[improved]
        g = int(np.argmax(values))
        if values[g] > best_value:  # the best candidate above the old best passed the check
            best, best_value = x[g].copy(), float(values[g])
        history.append(best_value)
        if progress:
            progress(iteration + 1, settings.n_iterations)
    return SearchResult(best, best_value, history, own_best, own_value)
