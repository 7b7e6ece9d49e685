"""Whether the simulation can be trusted on every design: each robot's original design, the two
corners of its design space (every parameter at its lower bound, every one at its upper bound)
and designs drawn uniformly across it, each driven by random actions at the robot's control rate
(its description's [defaults.sim]) and by its open-loop gait.

    python bench/physics_audit.py [--designs 20] [--robots daisy,half-cheetah,walker,hopper]

Per design, over one random-action episode, watched at every physics step:
- chatter: the share of physics steps at which some joint's speed change flips sign by more than
  1 rad/s each way from the step before (a step too coarse for the joint). Target < 2 %.
- excess: the most energy (kinetic + potential of every link) the body gains in one control step
  beyond the work the motors did on it (sum of torque x joint displacement): energy from
  nowhere. Target < 1 J.
- peak: the highest the root's frame rises (m); the Hopper's may rise at most 0.87 m above where
  the design stands (the stock one stands at 1.13 m: a peak below 2 m).
- speed: the fastest any joint turned, over its own top speed.
- gait: the distance of the open-loop gait (coadapt_lab.robots.gaits) in one episode at the physics rate
  the adapter runs the design at (`hz`), against twice that rate. Target: within 10 %, or within
  0.1 m (on a design the gait hardly moves, a tenth of nothing is noise).
Exit status 0 when every design meets every target, 3 otherwise.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, replace

import numpy as np
from learning import VERDICT_FAILED

from coadapt_lab.adapters.physics_probe import watch_random_actions
from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.project.config import Config, SimConfig, make_config
from coadapt_lab.resources import known_robots
from coadapt_lab.robots.designs import Design
from coadapt_lab.robots.gaits import Gait
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.tasks import Task

TARGET_CHATTER = 0.02
TARGET_EXCESS = 1.0  # J per control step
TARGET_GAIT_CHANGE = 0.10  # of the distance at the finer step
GAIT_TOLERANCE = 0.1  # m: a difference this small passes whatever the ratio
RISE_LIMITS = {"hopper": 0.87}  # m above the design's standing height


@dataclass
class DesignAudit:
    label: str
    physics_hz: float
    chatter: float  # share of physics steps
    excess: float  # J, the most in one control step
    peak: float  # m
    standing: float  # m, the root's height standing
    speed: float  # fastest joint over its top speed
    gait: float  # m at the adapter's physics rate
    gait_fine: float  # m at twice that rate
    seconds: float

    @property
    def gait_change(self) -> float:
        """The gait's distance at the adapter's rate against twice it, as a share of the latter."""
        return abs(self.gait - self.gait_fine) / max(abs(self.gait_fine), 1e-9)

    def failures(self, robot: str) -> list[str]:
        found = []
        if self.chatter >= TARGET_CHATTER:
            found.append("chatter")
        if self.excess >= TARGET_EXCESS:
            found.append("excess")
        if self.peak - self.standing >= RISE_LIMITS.get(robot, np.inf):
            found.append("peak")
        if self.gait_change > TARGET_GAIT_CHANGE and abs(self.gait - self.gait_fine) > GAIT_TOLERANCE:
            found.append("gait")
        return found


def gait_distance(sim: SimConfig, robot: str, design: Design, task: Task) -> tuple[float, float]:
    """Forward metres of the open-loop gait in one episode, and the physics rate it ran at."""
    adapter = PyBulletSimAdapter(sim, robot)
    adapter.mount(design)
    gait = Gait.of(robot)
    poses = [adapter.reset(0)[1]["base_pose"]]
    for step in range(adapter.spec.episode_steps):
        poses.append(adapter.step(gait.action(step, sim.control_hz))[1]["base_pose"])
    adapter.close()
    return task.summary(np.array(poses)).forward_m, adapter.physics_hz


def audit(robot: str, label: str, design: Design, config: Config, seed: int) -> DesignAudit:
    started = time.perf_counter()
    sim = config.sim
    adapter = PyBulletSimAdapter(sim, robot)
    adapter.mount(design)
    probe, poses = watch_random_actions(adapter, seed)
    adapter.close()
    gait, physics_hz = gait_distance(sim, robot, design, config.task)
    fine, _ = gait_distance(replace(sim, physics_hz=2 * physics_hz), robot, design, config.task)
    return DesignAudit(
        label,
        physics_hz,
        probe.chatter_share,
        probe.largest_excess,
        float(poses[:, 2].max()),
        RobotModel(design, robot).standing_height(),
        probe.fastest,
        gait,
        fine,
        time.perf_counter() - started,
    )


def designs_of(robot: str, n_drawn: int, seed: int) -> list[tuple[str, Design]]:
    space = PyBulletSimAdapter(robot=robot).design_space
    drawn = space.sample(np.random.default_rng(seed), n_drawn)
    return [
        ("original", space.original()),
        ("all low", space.validate(space.low)),
        ("all high", space.validate(space.high)),
        *((f"drawn {i + 1}", space.validate(v)) for i, v in enumerate(drawn)),
    ]


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--designs", type=int, default=20, help="designs drawn across each space")
    parser.add_argument("--robots", default=",".join(known_robots()))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set-physics-hz", type=float, help="run every design at this configured rate")
    args = parser.parse_args()
    failed = 0
    print(
        f"{'robot':<13} {'design':<10} {'hz':>5} {'chatter':>8} {'excess J':>9} {'peak m':>7} "
        f"{'speed':>6} {'gait m':>7} {'at 2x':>7} {'change':>7} {'s':>5}  verdict"
    )
    for robot in args.robots.split(","):
        config = make_config(robot, 0, "paper")
        if args.set_physics_hz:
            config = replace(config, sim=replace(config.sim, physics_hz=args.set_physics_hz))
        results = []
        for label, design in designs_of(robot, args.designs, args.seed):
            result = audit(robot, label, design, config, args.seed)
            results.append(result)
            failures = result.failures(robot)
            failed += bool(failures)
            print(
                f"{robot:<13} {label:<10} {result.physics_hz:>5.0f} {100 * result.chatter:>7.2f}% "
                f"{result.excess:>9.2f} {result.peak:>7.2f} {result.speed:>6.2f} {result.gait:>7.2f} "
                f"{result.gait_fine:>7.2f} {100 * result.gait_change:>6.1f}% {result.seconds:>5.1f}  "
                f"{'FAIL: ' + ', '.join(failures) if failures else 'ok'}",
                flush=True,
            )
        rates = np.array([r.physics_hz for r in results])
        print(
            f"{robot}: physics rate {rates.min():.0f}-{rates.max():.0f} Hz (median {np.median(rates):.0f}); "
            f"{np.mean(rates > rates[0]):.0%} of designs above the original's {rates[0]:.0f} Hz"
        )
    print(
        f"targets: chatter < {TARGET_CHATTER:.0%}, excess < {TARGET_EXCESS:g} J per control step, "
        f"gait within {TARGET_GAIT_CHANGE:.0%} or {GAIT_TOLERANCE:g} m at 2x, hopper rise < 0.87 m; "
        f"designs failing: {failed}; verdict: {'pass' if not failed else 'FAIL'}"
    )
    return VERDICT_FAILED if failed else 0


if __name__ == "__main__":
    sys.exit(main())
