"""Algorithm 1's schedule of designs: the original and random initial designs, then
exploitation and exploration alternating (exploitation first)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from coadapt_lab.project.config import ScheduleConfig, episode_budget
from coadapt_lab.project.store import DesignRow
from coadapt_lab.robots.designs import DesignSpace

if TYPE_CHECKING:
    from coadapt_lab.project.directory import Project

SCHEDULED_ORIGINS = ("initial", "exploit", "explore")


@dataclass(frozen=True)
class Slot:
    """The next place in the schedule."""

    origin: str  # initial | exploit | explore
    index: int  # 0-based among the designs of the schedule


def initial_designs(space: DesignSpace, seed: int, n: int) -> np.ndarray:
    """(n, d): the original design, then n - 1 uniform random designs drawn from the project seed
    alone, so every project with that seed starts from the same prototypes."""
    rng = np.random.default_rng([seed, 0x1417])
    return np.vstack([space.original().vector[None], space.sample(rng, n - 1)])[:n]


def next_slot(designs: list[DesignRow], schedule: ScheduleConfig) -> Slot:
    """Abandoned designs (never built) give their place back. An infeasible initial design keeps
    its place (the next initial design follows it); an infeasible later design gives its place
    back, so the slot is proposed again, away from it. Manual designs are outside the schedule."""
    initial = [d for d in designs if d.origin == "initial" and d.status != "abandoned"]
    if len(initial) < schedule.n_initial_designs:
        return Slot("initial", len(initial))
    later = [
        d
        for d in designs
        if d.origin in ("exploit", "explore") and d.status not in ("abandoned", "infeasible")
    ]
    k = len(later)
    return Slot("exploit" if k % 2 == 0 else "explore", schedule.n_initial_designs + k)


def evaluations_owed(project: Project, design_id: int) -> int:
    """Evaluations the schedule owes a design: one after every `eval_every` training episodes,
    less those stored (a kill or Ctrl-C between a training episode and its evaluation leaves one
    owed, run first by the next trials)."""
    every = project.config.schedule.eval_every
    if not every:
        return 0
    summaries = project.store.episode_summaries(design_id)
    trained = sum(1 for s in summaries if s.purpose == "train")
    evaluated = sum(1 for s in summaries if s.purpose == "eval")
    return max(0, trained // every - evaluated)


def finished_designs(project: Project) -> list[int]:
    """Designs of the schedule whose training episodes reached their budget, with every
    evaluation they are owed."""
    counts, schedule = project.store.counts(), project.config.schedule
    return [
        row.id
        for row in project.store.designs()
        if row.origin in (*SCHEDULED_ORIGINS, "baseline")
        and row.status not in ("abandoned", "infeasible")
        and counts.get(row.id, (0, 0, None))[0] >= episode_budget(row.origin, schedule)
        and not evaluations_owed(project, row.id)
    ]
