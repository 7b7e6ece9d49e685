"""Control steps per second of the simulated Daisy on one core with a random policy.

    python bench/sim_speed.py [--steps 4000]

Target (issue 3): at least 40x real time at the default rates (800 control steps/s).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.designs import DesignSpace


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=4000)
    args = parser.parse_args()
    sim = PyBulletSimAdapter()
    space = DesignSpace.for_robot("daisy")
    sim.mount(space.original())
    rng = np.random.default_rng(0)
    steps = 0
    started = time.perf_counter()
    while steps < args.steps:
        sim.reset(steps)
        for _ in range(sim.spec.episode_steps):
            _, info = sim.step(rng.uniform(-1, 1, sim.spec.n_act))
            steps += 1
            if info["terminated"]:
                break
    elapsed = time.perf_counter() - started
    rate = steps / elapsed
    print(f"control steps: {steps}  wall: {elapsed:.2f} s")
    print(f"control steps/s: {rate:.0f}  (target 800)")
    print(f"real-time factor: {rate / sim.spec.control_hz:.1f}x  (target 40x)")


if __name__ == "__main__":
    main()
