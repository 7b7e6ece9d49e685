"""Wall time of the paper's design search: PSO 700 particles x 250 iterations over the
Q-objective with 32 start states (and 256), Daisy sizes (43 obs, 18 actions, 9 design
parameters), networks 3 x 200; and, in the same run, the reference implementation's way of
scoring one particle at a time (700 separate forward passes per iteration), and the ratio.

    python bench/design_opt.py [--reference-iterations 5] [--iterations 250]

The one-at-a-time search is timed over a few iterations and scaled to 250 (it is linear in
them). `--iterations` shrinks every search (a smoke run); the targets hold at 250. Target (issue 5): the full budget in at most 4 s, at least 10x the one-at-a-time way.
Also the same search under the support check (issue 13: every leader must stand and hold a
tripod), with how many designs it checked and the best design's torque margin.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from coadapt_lab.learn.sac import SAC, compute_dtype
from coadapt_lab.project.config import SACConfig
from coadapt_lab.propose.objective import QObjective
from coadapt_lab.propose.pso import PSOSettings, pso_maximise
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.support import SupportOracle


def score_one_design(sac: SAC, states: np.ndarray, scaled_design: np.ndarray) -> float:
    """The reference implementation's way: one design per forward pass of the fp32 modules."""
    x = torch.from_numpy(
        np.concatenate([states, np.tile(scaled_design, (len(states), 1))], axis=1).astype(np.float32)
    )
    with torch.no_grad():
        q = sac.qf(torch.cat([x, sac.actor.deterministic(x)], dim=1)).min(0).values
    return float(q.mean())


def constrained_search(objective: QObjective, space: DesignSpace, settings: PSOSettings) -> None:
    """The same search when every would-be leader must pass the support check."""
    oracle = SupportOracle(space, "daisy", 0.05)
    calls = []

    def stands(x: np.ndarray) -> bool:
        calls.append(1)
        return oracle.stands(x)

    started = time.perf_counter()
    result = pso_maximise(objective, space.low, space.high, settings, np.random.default_rng(1), None, stands)
    constrained = time.perf_counter() - started
    check = oracle(result.best)
    print(
        f"32 start states, under the support check: {constrained:.2f} s, {len(calls)} leader checks "
        f"({oracle.n_checked} computed), best stands: {check.stands}, margin {check.torque_margin:.2f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--reference-iterations", type=int, default=5)
    parser.add_argument("--iterations", type=int, default=PSOSettings().n_iterations)
    args = parser.parse_args()
    full = PSOSettings(n_iterations=args.iterations)
    space = DesignSpace.for_robot("daisy")
    sac = SAC(43 + 9, 18, SACConfig(), torch.Generator().manual_seed(0))
    rng = np.random.default_rng(0)
    dtype = compute_dtype("auto")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, search matmuls in {dtype}")
    for n_states in (32, 256):
        states = rng.normal(size=(n_states, 43))
        objective = QObjective(sac, states, space.to_unit, dtype)
        started = time.perf_counter()
        result = pso_maximise(objective, space.low, space.high, full, np.random.default_rng(1))
        batched = time.perf_counter() - started
        print(
            f"{n_states} start states: batched PSO {full.n_particles} x {full.n_iterations} in {batched:.2f} s (best {result.best_value:.3f})"
        )
        if n_states != 32:
            continue
        constrained_search(objective, space, full)
        settings = PSOSettings(n_iterations=args.reference_iterations)
        started = time.perf_counter()
        pso_maximise(
            lambda x, states=states: np.array([score_one_design(sac, states, space.to_unit(p)) for p in x]),
            space.low,
            space.high,
            settings,
            np.random.default_rng(1),
        )
        per_iteration = (time.perf_counter() - started) / (args.reference_iterations + 1)
        reference = per_iteration * (full.n_iterations + 1)
        print(
            f"32 start states: one particle at a time, {full.n_particles} x {full.n_iterations} (scaled from "
            f"{args.reference_iterations} iterations): {reference:.1f} s"
        )
        print(f"ratio: {reference / batched:.1f}x  (target >= 10x; full budget target <= 4 s)")


if __name__ == "__main__":
    main()
