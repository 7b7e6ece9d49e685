"""The hebi-daisy control loop's timing against HEBI's imitation group (issue 17): does it hold
its rate with the policy's inference and the command inside each period? Prints the period's
jitter and the worst step over N steps, with the project's actor network (population policy of
a fresh agent: the same arithmetic as a trained one) choosing every action.

    python bench/hebi_loop.py [--steps 10000] [--hz 20]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from coadapt_lab.adapters.hebi_daisy import HebiDaisyImitation
from coadapt_lab.learn.agent import CoadaptationAgent
from coadapt_lab.project.config import SACConfig, ScheduleConfig, SimConfig
from coadapt_lab.robots.designs import DesignSpace


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--hz", type=float, default=20.0)
    args = parser.parse_args()
    adapter = HebiDaisyImitation(
        sim=SimConfig(control_hz=args.hz, episode_steps=args.steps), soft_start_s=0.5
    )
    space = DesignSpace.for_robot("daisy")
    adapter.mount(space.original())
    agent = CoadaptationAgent(
        adapter.spec.n_obs, adapter.spec.n_act, space.dim, SACConfig(), ScheduleConfig(), 0
    )
    scaled = space.to_unit(space.original().vector).astype(np.float32)
    observation, _ = adapter.reset(0)
    stamps, busy = [time.monotonic()], []
    try:
        for _ in range(args.steps):
            started = time.monotonic()
            action = agent.act(observation, scaled, population=True, deterministic=False)
            busy.append(time.monotonic() - started)
            observation, info = adapter.step(action)
            stamps.append(time.monotonic())
    finally:
        adapter.close()
    periods = np.diff(stamps) * 1000
    target = 1000 / args.hz
    inference = np.array(busy) * 1000
    print(
        f"hebi-daisy loop on the imitation group, {args.steps} steps at {args.hz:g} Hz (period {target:.1f} ms):"
    )
    print(
        f"  period: median {np.median(periods):.2f} ms, p99 {np.percentile(periods, 99):.2f} ms, worst {periods.max():.2f} ms"
    )
    print(
        f"  jitter (|period - target|): median {np.median(np.abs(periods - target)):.3f} ms, worst {np.abs(periods - target).max():.2f} ms"
    )
    print(f"  policy inference: median {np.median(inference):.3f} ms, worst {inference.max():.2f} ms "
          f"(margin at the worst: {target - inference.max():.1f} ms of {target:.0f})")  # fmt: skip


if __name__ == "__main__":
    main()
