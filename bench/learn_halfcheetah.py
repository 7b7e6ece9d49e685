"""Does the learner learn the paper's Half-Cheetah as the paper's own code does? On the original
design, per seed: 3 population-policy episodes, then 12 trained episodes of 1,000 steps with
1,000 individual + 250 population updates each, batch 256, a deterministic evaluation after every
training episode; then the design the q strategy proposes from that critic.

    python bench/learn_halfcheetah.py [--seeds 0,1,2] [--trained 12] [--jobs 3] [--out DIR]
                                      [--updates I,P] [--set SECTION.KEY=VALUE ...]

Prints every evaluation (return, metres forward) and each seed's proposal. Targets (issue 33, from
the paper's code on this machine class: 101-127 return, 15-20 m): the mean of the last six
evaluations >= 100 return and >= 15 m on at least 2 of 3 seeds, and no evaluation after trained
episode 6 below half of the best so far. Exits 3 when it misses. About 5 minutes per seed at
the full budget on 2 cores; `--trained 1 --updates 5,2` is a smoke run.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

from learning import parse_setting, run_seeds, seeds_verdict

POPULATION_EPISODES = 3
TARGET_RETURN, TARGET_FORWARD_M, LAST_N = 100.0, 15.0, 6
TARGET_SHARE = 2 / 3  # of the seeds
STEADY_AFTER = 6  # trained episodes after which no evaluation falls below half the best so far


def steady(rows: list[dict]) -> bool:
    """No evaluation after trained episode STEADY_AFTER below half of the best return before it."""
    best = -math.inf
    for row in rows:
        if row["train_episodes"] - POPULATION_EPISODES > STEADY_AFTER and row["return"] < best / 2:
            return False
        best = max(best, row["return"])
    return True


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--trained", type=int, default=12, help="trained episodes after the population ones")
    parser.add_argument("--updates", type=lambda s: tuple(map(int, s.split(","))), default=(1000, 250))
    parser.add_argument("--jobs", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None, help="folder for the projects and results.json")
    parser.add_argument(
        "--set", action="append", default=[], help="SECTION.KEY=VALUE, a coadapt.toml override"
    )
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    episodes = POPULATION_EPISODES + args.trained
    settings = {
        "schedule.n_initial_designs": 1,
        "schedule.population_training_after_designs": 0,  # the population learns from the start
        "schedule.episodes_initial_design": episodes,
        "schedule.population_policy_episodes": POPULATION_EPISODES,
        "schedule.individual_updates_per_episode": args.updates[0],
        "schedule.population_updates_per_episode": args.updates[1],
        "schedule.eval_every": 1,
        "proposal.min_episodes_to_exploit": episodes,
        "sac.batch_size": 256,
        "sim.episode_steps": 1000,
    }
    settings.update(parse_setting(s) for s in args.set)
    root = args.out or Path(tempfile.mkdtemp(prefix="learn-halfcheetah-"))
    results = run_seeds("half-cheetah", seeds, episodes, settings, root, args.jobs, propose=True)

    print(f"\nseed  mean return (last {LAST_N})  mean forward m  steady  proposal")
    n_learning = 0
    for result in results:
        trained = [r for r in result["rows"] if r["train_episodes"] > POPULATION_EPISODES]
        last = trained[-LAST_N:]
        mean_return = sum(r["return"] for r in last) / max(len(last), 1)
        mean_forward = sum(r["forward_m"] for r in last) / max(len(last), 1)
        is_steady = steady(result["rows"])
        n_learning += mean_return >= TARGET_RETURN and mean_forward >= TARGET_FORWARD_M and is_steady
        proposal = " ".join(f"{k}={v:.2f}" for k, v in result.get("proposal", {}).items())
        print(
            f"{result['seed']:>4}  {mean_return:>22.1f}  {mean_forward:>14.2f}  {str(is_steady):>6}  {proposal}"
        )
    return seeds_verdict(
        n_learning,
        len(seeds),
        TARGET_SHARE,
        f"with >= {TARGET_RETURN:g} return and >= {TARGET_FORWARD_M:g} m over the last {LAST_N}, steady",
    )


if __name__ == "__main__":
    sys.exit(main())
