"""Control steps per second of each robot's simulation on one core, beside bare PyBullet stepping
of the same URDF in the same run.

    python bench/sim_speed.py [--steps 4000] [--robots daisy,half-cheetah,walker,hopper]

The adapter runs a random policy at the robot's own rates (its description's [defaults.sim]).
Bare PyBullet loads the same URDF the same way and, per control step, applies torques and steps
the physics as many times, with no actuator model, no observation and no task. Targets: Daisy at
least 40x real time (800 control steps/s at 20 Hz, issue 3); every adapter at least 0.85 of bare
PyBullet (issue 14).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter, pybullet
from coadapt_lab.config import make_config
from coadapt_lab.resources import known_robots


def adapter_rate(adapter: PyBulletSimAdapter, steps: int) -> float:
    rng = np.random.default_rng(0)
    done = 0
    started = time.perf_counter()
    while done < steps:
        adapter.reset(done)
        for _ in range(min(adapter.spec.episode_steps, steps - done)):
            _, info = adapter.step(rng.uniform(-1, 1, adapter.spec.n_act))
            done += 1
            if info["terminated"]:
                break
    return done / (time.perf_counter() - started)


def bare_rate(adapter: PyBulletSimAdapter, steps: int) -> float:
    """The same body in the same client, stepped by PyBullet alone."""
    p, body, joints = adapter._client, adapter._body, adapter._joint_ids
    adapter.reset(0)
    torques = (0.2 * adapter.actuators.effort_limit).tolist()
    started = time.perf_counter()
    for _ in range(steps):
        for _ in range(adapter.n_substeps):
            p.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL, forces=torques)
            p.stepSimulation()
    return steps / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--robots", default=",".join(known_robots()))
    args = parser.parse_args()
    print(
        f"{'robot':<14} {'rate':>6} {'adapter steps/s':>16} {'bare steps/s':>13} {'ratio':>6} {'real time':>10}"
    )
    for robot in args.robots.split(","):
        sim = make_config(robot, 0, "paper").sim
        adapter = PyBulletSimAdapter(sim, robot)
        adapter.mount(adapter.design_space.original())
        rates = [(adapter_rate(adapter, args.steps), bare_rate(adapter, args.steps)) for _ in range(3)]
        ours, bare = (float(np.median(column)) for column in zip(*rates))
        adapter.close()
        print(
            f"{robot:<14} {sim.control_hz:>4.0f}Hz {ours:>16.0f} {bare:>13.0f} {ours / bare:>6.2f} "
            f"{ours / sim.control_hz:>9.1f}x"
        )
    print("targets: ratio >= 0.85 for every robot; daisy >= 800 steps/s (40x real time)")


if __name__ == "__main__":
    main()
