"""The robot loop with training (issue 39 item 5): the wall time of N trials on the simulated
Daisy, paced to its control rate as a real robot runs, with the paper's training budget after
each, trained between the trials (--sync, the paper's order) against beside them (a worker
process), and the share of the overlapped run's time the robot stood waiting for the learner.
Target: under 10 % waiting. Exit 3 when missed.

    python bench/trial_loop.py [--trials 10] [--updates I,P] [--steps 200] [--no-pace]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from learning import configure

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.project.directory import Project, init_project, start_design
from coadapt_lab.trials.ingest import run_trials

TARGET_WAITING = 0.10


class PacedAdapter:
    """The simulation at the robot's pace: each step ends one control period after the last."""

    def __init__(self, adapter: PyBulletSimAdapter):
        self.adapter, self.spec = adapter, adapter.spec
        self._next = 0.0

    def mount(self, design: Any) -> None:
        self.adapter.mount(design)

    def reset(self, seed: int) -> Any:
        self._next = time.monotonic()
        return self.adapter.reset(seed)

    def step(self, action: Any) -> Any:
        result = self.adapter.step(action)
        self._next += 1.0 / self.spec.control_hz
        time.sleep(max(0.0, self._next - time.monotonic()))
        return result

    def close(self) -> None:
        self.adapter.close()


def timed_run(
    root: Path, settings: dict[str, Any], trials: int, overlap: bool, pace: bool
) -> dict[str, float]:
    init_project(root, "daisy", 0, "paper").close()
    configure(root, settings)
    project = Project(root)
    start_design(project, project.design_space.original().as_dict(), "initial")
    simulation = PyBulletSimAdapter(project.config.sim)
    adapter = PacedAdapter(simulation) if pace else simulation
    started = time.monotonic()
    try:
        report = run_trials(project, adapter, "pybullet-sim", trials, overlap=overlap)
    finally:
        adapter.close()
        project.close()
    wall = time.monotonic() - started
    return {"wall_s": wall, "waited_s": report.waited_s}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--updates", default=None, help="I,P individual and population updates per episode")
    parser.add_argument(
        "--steps", type=int, default=None, help="control steps per trial (default: the project's)"
    )
    parser.add_argument("--no-pace", action="store_true", help="run the simulation as fast as it goes")
    args = parser.parse_args()
    settings: dict[str, Any] = {"schedule.eval_every": 0}  # trials and training only
    if args.updates:
        individual, population = (int(n) for n in args.updates.split(","))
        settings |= {
            "schedule.individual_updates_per_episode": individual,
            "schedule.population_updates_per_episode": population,
        }
    if args.steps:
        settings["sim.episode_steps"] = args.steps
    with tempfile.TemporaryDirectory() as scratch:
        between = timed_run(
            Path(scratch) / "sync", settings, args.trials, overlap=False, pace=not args.no_pace
        )
        beside = timed_run(
            Path(scratch) / "overlap", settings, args.trials, overlap=True, pace=not args.no_pace
        )
    share = beside["waited_s"] / beside["wall_s"]
    print(f"{args.trials} trials on the simulated Daisy{'' if args.no_pace else ' at the robot pace'} with "
          f"training, paper schedule{' (updates ' + args.updates + ')' if args.updates else ''}; {os.cpu_count()} CPUs:")  # fmt: skip
    print(f"  trained between the trials (--sync): {between['wall_s']:.1f} s")
    print(
        f"  trained beside them (worker):        {beside['wall_s']:.1f} s  ({between['wall_s'] / beside['wall_s']:.2f}x faster)"
    )
    print(
        f"  the robot waited for the learner:    {beside['waited_s']:.1f} s, {share:.0%} of the run (target under {TARGET_WAITING:.0%})"
    )
    verdict = share < TARGET_WAITING
    print(f"verdict: {'PASS' if verdict else 'FAIL'}")
    return 0 if verdict else 3


if __name__ == "__main__":
    sys.exit(main())
