"""`next-design`: choose the next prototype (Algorithm 1) and record it as the current design.

The schedule says which kind of design comes next; the strategy says how an exploitation is
found (`q`: maximise the population critic's Q-objective; `sim`: rollouts of the population
policy in the simulation; `random`: no optimisation at all). Every choice draws from the project
seed and the project's history, so the same project and commands give the same proposal.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from coadapt_lab.errors import ProposalRefused
from coadapt_lab.learn.learner import Learner
from coadapt_lab.learn.sac import compute_dtype
from coadapt_lab.project.config import episode_budget
from coadapt_lab.project.directory import Project, start_design
from coadapt_lab.project.store import DesignRow
from coadapt_lab.propose.cmaes import cmaes_maximise
from coadapt_lab.propose.constraints import Constraints
from coadapt_lab.propose.exploration import NoveltyObjective, random_design
from coadapt_lab.propose.objective import QObjective
from coadapt_lab.propose.pso import BatchObjective, PSOSettings, SearchResult, pso_maximise
from coadapt_lab.propose.rollout_pool import AUTO_MIN_ROLLOUTS, RolloutPool
from coadapt_lab.propose.schedule import Slot, initial_designs, next_slot
from coadapt_lab.propose.sim_objective import SimObjective
from coadapt_lab.ray_session import ray_session
from coadapt_lab.robots.support import SupportOracle

Progress = Callable[[int, int], None]
DISTINCT = 0.1  # scaled distance below which two candidates count as the same alternative
MAX_REDRAWS = 200  # random designs drawn at most to find one that stands


@dataclass(frozen=True)
class ProposalOptions:
    strategy: str  # q | sim | random
    optimizer: str  # pso | cmaes
    exploration: str  # random | novelty
    fixed: dict[str, float] = field(default_factory=dict)
    top_k: int = 3
    replace: bool = False
    force: bool = False
    adapter: str | None = None  # the simulation the `sim` strategy rolls out on (None: the robot's)
    workers: int | None = None  # Ray actors for the `sim` strategy's rollouts (0: serial; None: auto)
    address: str | None = None  # the Ray cluster they run on (None: RAY_ADDRESS, else a local Ray)


@dataclass
class Proposal:
    """What next-design reports; `proposer` is what the store keeps with the design."""

    design_id: int
    reused: bool  # an earlier proposal without episodes, returned again
    row: DesignRow

    def as_dict(self, project: Project) -> dict[str, Any]:
        def shown(params: dict[str, float]) -> dict[str, str]:
            return dict(project.design_space.from_mapping(params).display())

        alternatives = [
            {**a, "display": shown(a["params"])} for a in self.row.proposer.get("alternatives", [])
        ]
        return {
            "design_id": self.design_id,
            "label": self.row.label,
            "reused": self.reused,
            "origin": self.row.origin,
            "status": self.row.status,
            "params": self.row.params,
            "display": shown(self.row.params),
            "predicted_objective": self.row.predicted_objective,
            **self.row.proposer,
            "alternatives": alternatives,
        }


def propose_next(project: Project, options: ProposalOptions, progress: Progress | None = None) -> Proposal:
    store, schedule = project.store, project.config.schedule
    designs = store.designs()
    current = store.current_design()
    if current is not None:
        n_done = store.counts().get(current.id, (0, 0, None))[0]
        if n_done == 0 and not options.replace:
            ignored = {
                k: v for k, v in options.fixed.items() if not math.isclose(current.params.get(k, math.nan), v)
            }
            if ignored:
                name, value = next(iter(ignored.items()))
                raise ProposalRefused(
                    f"{current.label} is still the proposal (no episodes yet) and has {name} = "
                    f"{current.params.get(name)!r}, not --fix {name}={value:g}: add --replace to propose anew"
                )
            return Proposal(current.id, True, current)
        budget = episode_budget(current.origin, schedule)
        if 0 < n_done < budget and not options.replace:
            raise ProposalRefused(
                f"{current.label} has {n_done} of its {budget} training episodes; ingest the rest, "
                "or use --replace to propose now"
            )
        if n_done == 0:  # replaced: it will be abandoned, so its place in the schedule is free
            designs = [replace(d, status="abandoned") if d.id == current.id else d for d in designs]
    started = time.perf_counter()
    slot = next_slot(designs, schedule)
    rng = np.random.default_rng([project.seed, slot.index, len(designs)])
    constraints = Constraints(
        space=project.design_space,
        fixed=options.fixed,
        length_resolution=project.config.proposal.length_resolution,
        allowed_values=project.config.allowed_values,
        infeasible=np.array(
            [project.design_space.from_mapping(d.params).vector for d in designs if d.status == "infeasible"]
        ).reshape(-1, project.design_space.dim),
        keep_out=project.config.proposal.infeasible_distance,
    )
    search = DesignSearch(project, options, constraints, rng, progress)
    vector, origin, details = search.choose(slot, designs)
    details["seconds"] = round(time.perf_counter() - started, 3)
    params = dict(zip(project.design_space.names, map(float, vector)))
    design_id = start_design(
        project,
        params,
        origin,
        predicted_objective=details.get("predicted_objective"),
        proposer=details,
    )
    store.log_event(
        "next-design", f"design-{design_id:04d} proposed ({origin}, {details['strategy']})", details
    )
    return Proposal(design_id, False, store.design(design_id))


class DesignSearch:
    """One proposal's search; the learner is opened only when a critic or policy is needed."""

    def __init__(
        self,
        project: Project,
        options: ProposalOptions,
        constraints: Constraints,
        rng: np.random.Generator,
        progress: Progress | None,
    ):
        self.project, self.options, self.constraints = project, options, constraints
        self.config = project.config.proposal
        self.space = project.design_space
        self.rng, self.progress = rng, progress
        self._learner: Learner | None = None
        self._start_states: np.ndarray | None = None
        self._exact: QObjective | None = None
        self._support: SupportOracle | None = None

    @property
    def support(self) -> SupportOracle | None:
        """Whether a design stands and holds a tripod (`coadapt_lab.robots.support`), checked once each;
        None when proposal.support_check is off."""
        if not self.config.support_check:
            return None
        if self._support is None:
            robot = self.project.config.project.robot
            self._support = SupportOracle(self.space, robot, self.config.min_clearance)
        return self._support

    def _stands(self, free_values: np.ndarray) -> bool:
        support = self.support
        return support is None or support.stands(self.constraints.expand(free_values[None])[0])

    @property
    def learner(self) -> Learner:
        if self._learner is None:
            self._learner = Learner.open(self.project)
            self._learner.catch_up()
        return self._learner

    # the schedule ------------------------------------------------------------------------
    def choose(self, slot: Slot, designs: list[DesignRow]) -> tuple[np.ndarray, str, dict[str, Any]]:
        details: dict[str, Any] = {"slot": slot.index, "seed": self.project.seed}
        if slot.origin == "initial":
            vector = self._initial_design(slot.index)
            details.update(strategy="initial", support=self._support_report(vector))
            return vector, "initial", details  # no critic is consulted for the initial designs
        elif slot.origin == "exploit" and self.options.strategy == "q":
            vector = self._exploit_by_critic(details)
            origin = "exploit"
        elif slot.origin == "exploit" and self.options.strategy == "sim":
            vector = self._exploit_by_simulation(details)
            origin = "exploit"
        else:
            vector = self._explore(designs, details)
            origin = "explore" if slot.origin == "explore" else "baseline"
        if "predicted_objective" not in details:
            details["predicted_objective"] = self._critic_value(vector)
        details["current_design_objective"] = self._current_design_value(designs)
        details["support"] = self._support_report(vector)
        return vector, origin, details

    def _initial_design(self, index: int) -> np.ndarray:
        """The seed's initial design of this slot; a random one that cannot stand is drawn
        again (from the seed and the slot alone, so every project with the seed agrees)."""
        n = self.project.config.schedule.n_initial_designs
        vector = self.constraints.snap(
            self._with_fixed(initial_designs(self.space, self.project.seed, n)[index, None])
        )[0]
        redraw = np.random.default_rng([self.project.seed, 0x1417, index])
        for _ in range(MAX_REDRAWS):
            if index == 0 or self._stands(vector[self.constraints.free]):
                return vector
            vector = self.constraints.snap(self._with_fixed(self.space.sample(redraw, 1)))[0]
        raise ProposalRefused(f"no random initial design that stands in {MAX_REDRAWS} draws")

    def _support_report(self, vector: np.ndarray) -> dict[str, Any] | None:
        """The proposal's support check for the JSON; a design that fails it is never returned,
        except the original design: it is the robot the lab has, whatever the model says."""
        support = self.support
        if support is None:
            return None
        check = support(vector)
        if not check.stands and not np.array_equal(vector, self.space.original().vector):
            raise ProposalRefused(f"the proposed design cannot carry itself ({check.reason})")
        return check.as_dict()

    def _with_fixed(self, designs: np.ndarray) -> np.ndarray:
        return self.constraints.expand(designs[:, self.constraints.free])

    # exploitation ------------------------------------------------------------------------
    def _critic_ready(self) -> tuple[bool, str]:
        """(ready, why not and what to run)."""
        learner = self.learner
        n_seen = len(learner.episode_design)
        if learner.agent.population.n_updates == 0:
            after = self.project.config.schedule.population_training_after_designs
            return False, (
                f"the population critic is untrained: {n_seen} episodes are stored but it has had no "
                f"updates (it trains once {after} designs came before the current one, "
                "schedule.population_training_after_designs); run `coadapt-lab train --updates 1000` "
                "to train it on what is stored, then next-design again"
            )
        if n_seen < self.config.min_episodes_to_exploit:
            return False, (
                f"the population critic has trained on {n_seen} episodes "
                f"({learner.agent.population.n_updates} updates); exploitation needs at least "
                f"{self.config.min_episodes_to_exploit} (proposal.min_episodes_to_exploit); ingest more episodes"
            )
        return True, ""

    def _q_objective(self, dtype: torch.dtype) -> QObjective:
        """Eq. 5 over the one batch of start states drawn for this proposal, so the search, its
        re-scoring and every reported value compare like for like."""
        if self._start_states is None:
            states, _ = self.learner.replay.start_states()
            n = min(self.config.n_start_states, len(states))
            self._start_states = states[np.sort(self.rng.choice(len(states), n, replace=False))]
        return QObjective(self.learner.agent.population, self._start_states, self.space.to_unit, dtype)

    @property
    def exact(self) -> QObjective:
        """The fp32 objective every proposal and reported value is scored with."""
        if self._exact is None:
            self._exact = self._q_objective(torch.float32)
        return self._exact

    def _exploit_by_critic(self, details: dict[str, Any]) -> np.ndarray:
        ready, why = self._critic_ready()
        if not ready and not self.options.force:
            raise ProposalRefused(f"{why}; or use --force")
        if not ready:  # forced: say on the proposal that its critic was not ready
            details["warning"] = (
                f"untrained critic: {why.split(';')[0]}; its ranking of designs is not to be trusted"
            )
        search_dtype = compute_dtype(self.project.config.sac.matmul_precision)
        fast = self._q_objective(search_dtype)
        result = self._optimise(self._penalised(fast), self._pso_settings(), self.options.optimizer)
        details.update(
            strategy="q",
            optimizer=self.options.optimizer,
            search_dtype=str(search_dtype).removeprefix("torch."),
            n_start_states=len(fast.states),
        )
        return self._finish(result, self._penalised(self.exact), details)

    def _exploit_by_simulation(self, details: dict[str, Any]) -> np.ndarray:
        from coadapt_lab.adapters.registry import adapter_name_for, open_adapter

        config = self.project.config
        name = adapter_name_for(self.options.adapter, config.project.robot)
        adapter = open_adapter(name, config.project.robot, config.sim)
        n_rescored = 2 * self.options.top_k + 2
        n_workers = self._rollout_workers(
            self.config.sim_particles * (self.config.sim_iterations + 1) + n_rescored
        )
        try:
            if not adapter.spec.can_mount:
                raise ProposalRefused(
                    f"--strategy sim needs an adapter that mounts designs itself; {name} cannot"
                )
            with ExitStack() as resources:
                pool = None
                if n_workers:
                    ray = resources.enter_context(ray_session(self.options.address, num_cpus=n_workers))
                    pool = RolloutPool(
                        ray, n_workers, adapter_name=name, robot=config.project.robot, sim=config.sim,
                        agent_shape=self.learner.agent.init_args,
                        agent_state=self.learner.agent.state_dict(), space=self.space,
                        task=config.task, seed=self.project.seed,
                    )  # fmt: skip
                    resources.callback(pool.close)
                objective = SimObjective(
                    adapter, self.learner.agent, self.space, config.task, seed=self.project.seed, pool=pool
                )
                settings = PSOSettings(
                    self.config.sim_particles,
                    self.config.sim_iterations,
                    self.config.pso_c1,
                    self.config.pso_c2,
                    self.config.pso_w,
                )
                result = self._optimise(self._penalised(objective), settings, self.options.optimizer)
                details.update(strategy="sim", optimizer=self.options.optimizer, adapter=name)
                chosen = self._finish(result, self._penalised(objective), details, n_rescored=n_rescored)
                details.update(simulated_episodes=objective.n_rollouts, rollout_workers=n_workers)
                return chosen
        finally:
            adapter.close()

    def _rollout_workers(self, n_rollouts: int) -> int:
        """--workers N; by default Ray on every core where the rollouts repay its start, and
        serial inside a Ray worker (a study's member holds the cores it was given)."""
        if self.options.workers is not None:
            return self.options.workers
        cores = os.cpu_count() or 1
        if n_rollouts < AUTO_MIN_ROLLOUTS or cores < 2 or _in_ray_worker():
            return 0
        return cores

    def _pso_settings(self) -> PSOSettings:
        c = self.config
        return PSOSettings(c.pso_particles, c.pso_iterations, c.pso_c1, c.pso_c2, c.pso_w)

    def _penalised(self, objective: Callable[[np.ndarray], np.ndarray]) -> BatchObjective:
        """An objective of full designs as one of the free parameters, away from infeasible ones."""

        def score(free_values: np.ndarray) -> np.ndarray:
            designs = self.constraints.expand(free_values)
            return self.constraints.penalise(designs, objective(designs))

        return score

    def _optimise(self, objective: BatchObjective, settings: PSOSettings, optimizer: str) -> SearchResult:
        low, high = self.constraints.bounds()
        run = cmaes_maximise if optimizer == "cmaes" else pso_maximise
        feasible = self._stands if self.support is not None else None
        return run(objective, low, high, settings, self.rng, self.progress, feasible)

    def _finish(
        self,
        result: SearchResult,
        exact: BatchObjective,
        details: dict[str, Any],
        n_rescored: int | None = None,
    ) -> np.ndarray:
        """Snap the search's candidates to what can be built, re-score them exactly (fp32 for the
        critic), and keep the best and the top-k distinct alternatives."""
        free = self.constraints.free
        candidates = np.vstack([result.best[None], result.final_positions])
        order = np.argsort(-np.concatenate([[result.best_value], result.final_values]), kind="stable")
        candidates = candidates[order[:n_rescored]] if n_rescored else candidates[order]
        unsnapped_value = float(exact(candidates[:1])[0])
        snapped = self.constraints.snap(self.constraints.expand(candidates))
        snapped = np.unique(snapped, axis=0)
        values = exact(snapped[:, free])
        ranked = snapped[np.argsort(-values, kind="stable")]
        ranked_values = np.sort(values)[::-1]
        chosen: list[int] = []
        scaled = self.space.to_unit(ranked)
        for i in range(len(ranked)):
            distinct = all(np.linalg.norm(scaled[i] - scaled[j]) > DISTINCT for j in chosen)
            if distinct and self._stands(ranked[i, free]):  # snapping can undo a search's check
                chosen.append(i)
            if len(chosen) > self.options.top_k:
                break
        if not chosen:
            raise ProposalRefused(
                "the search found no design that can stand and hold a tripod within the "
                "constraints; loosen --fix or allowed_values, or set proposal.support_check = false"
            )
        best = ranked[chosen[0]]
        details.update(
            predicted_objective=float(ranked_values[chosen[0]]),
            unsnapped_objective=unsnapped_value,
            snapping_loss=unsnapped_value - float(ranked_values[chosen[0]]),
            history=[float(v) for v in result.history],
            evaluations=len(result.history) * len(result.final_positions) + len(result.final_positions),
            fixed=dict(self.options.fixed),
            alternatives=[
                {
                    "params": dict(zip(self.space.names, map(float, ranked[i]))),
                    "predicted_objective": float(ranked_values[i]),
                    "support": self._support_report(ranked[i]),
                }
                for i in chosen[1:]
            ],
        )
        return best

    # exploration -------------------------------------------------------------------------
    def _explore(self, designs: list[DesignRow], details: dict[str, Any]) -> np.ndarray:
        if self.options.strategy == "random":
            details.update(strategy="random")
            return random_design(self.constraints, self.rng, self._stands)
        details.update(strategy=f"explore-{self.options.exploration}")
        if self.options.exploration == "random":
            return random_design(self.constraints, self.rng, self._stands)
        chosen = np.array(
            [self.space.from_mapping(d.params).vector for d in designs if d.status != "abandoned"]
        ).reshape(-1, self.space.dim)
        if not len(chosen):
            return random_design(self.constraints, self.rng, self._stands)
        novelty = NoveltyObjective(self.constraints, chosen, self.config.novelty_neighbours)
        result = self._optimise(novelty, self._pso_settings(), "pso")
        best = self._finish(result, novelty, {}, n_rescored=self.options.top_k + 1)
        details["novelty"] = float(novelty(best[self.constraints.free][None])[0])
        return best

    # reporting ---------------------------------------------------------------------------
    def _critic_value(self, vector: np.ndarray) -> float | None:
        """The population critic's objective for a design, when it has been trained."""
        if self.learner.agent.population.n_updates == 0 or not len(self.learner.episode_design):
            return None
        return float(self.exact(vector[None])[0])

    def _current_design_value(self, designs: list[DesignRow]) -> dict[str, Any] | None:
        tested = [d for d in designs if d.status in ("active", "retired")]
        if not tested:
            return None
        latest = tested[-1]
        vector = self.space.from_mapping(latest.effective_params).vector
        return {"design_id": latest.id, "predicted_objective": self._critic_value(vector)}


def _in_ray_worker() -> bool:
    import sys

    ray = sys.modules.get("ray")  # imported only where Ray is in use
    return ray is not None and ray.is_initialized()
