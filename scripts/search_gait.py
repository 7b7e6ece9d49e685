"""Search a planar robot's scripted gait: one sinusoid per joint (the description's gait_swing and
gait_phase_deg, at its [gait] period), drawn at random, judged on the original design by the least
distance run in 5 s over the start states of `--seeds` (0, 1, 2), none of them falling: a gait
that only one start state carries breaks at the next change. With `--lunge`, for a body no open
loop keeps up (the Walker and the Hopper under torque control), by the distance it makes before it
falls. Prints the best as the lines to put in robot.toml.

    python scripts/search_gait.py ROBOT [--samples 150] [--seed 0] [--seeds 0,1,2] [--lunge]

A sanity gait for tests (that a design can move at all), not a controller: rerun it when the
physics changes, and say in the commit what it found.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.project.config import make_config
from coadapt_lab.robots.description import robot_description

STEPS = 300  # 5 s at 60 Hz


def distance(
    adapter: PyBulletSimAdapter,
    swings: np.ndarray,
    leads: np.ndarray,
    period: float,
    seed: int,
    lunge: bool = False,
) -> float:
    """Forward metres after STEPS control steps from `seed`'s start, or -inf where the body fell
    (with `lunge`, the metres it made until it fell)."""
    rate = adapter.spec.control_hz
    _, info = adapter.reset(seed)
    poses = [info["base_pose"]]
    for t in range(STEPS):
        phase = 2 * math.pi * t / (period * rate)
        _, info = adapter.step(swings * np.cos(phase + leads))
        poses.append(info["base_pose"])
    poses = np.array(poses)
    down = np.flatnonzero(adapter.task.fallen(poses, adapter.model.root_clearance(poses)))
    if len(down) and lunge:
        poses = poses[: down[0] + 1]
    elif len(down):
        return -math.inf
    return adapter.task.summary(poses).forward_m


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("robot")
    parser.add_argument("--samples", type=int, default=150)
    parser.add_argument("--seed", type=int, default=0, help="of the search")
    parser.add_argument("--seeds", default="0,1,2", help="start states each gait is judged from")
    parser.add_argument("--lunge", action="store_true", help="judge by the distance before a fall")
    args = parser.parse_args()
    seeds = tuple(int(s) for s in args.seeds.split(","))
    description = robot_description(args.robot)
    adapter = PyBulletSimAdapter(make_config(args.robot, 0, "paper").sim, args.robot)
    adapter.mount(adapter.design_space.original())
    rng = np.random.default_rng(args.seed)
    n = adapter.spec.n_act
    best = (-math.inf, np.zeros(n), np.zeros(n))
    for _ in range(args.samples):
        # judged as robot.toml will hold them: swings to 0.01, phases to 0.1 deg
        swings = rng.uniform(-1, 1, n).round(2)
        leads = np.radians(np.degrees(rng.uniform(0, 2 * math.pi, n)).round(1))
        found = min(
            distance(adapter, swings, leads, description.gait.period, seed, args.lunge) for seed in seeds
        )
        if found > best[0]:
            best = (found, swings, leads)
    adapter.close()
    metres, swings, leads = best
    print(
        f"# best of {args.samples}: at least {metres:.2f} m in {STEPS / 60:.0f} s from seeds {seeds}, "
        + ("before a fall" if args.lunge else "no fall")
    )
    for joint, swing, lead in zip(description.joints, swings, leads):
        print(f"{joint.name}: gait_swing = {swing:.2f}, gait_phase_deg = {math.degrees(lead):.1f}")


if __name__ == "__main__":
    main()
