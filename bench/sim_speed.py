"""Control steps per second of each robot's simulation on one core, beside bare PyBullet stepping
of the same URDF through the same motion in the same run.

    python bench/sim_speed.py [--steps 2000] [--rounds 5] [--robots daisy,half-cheetah,walker,hopper]

The adapter runs a random policy at the robot's own rates (its description's [defaults.sim]).
Bare PyBullet steps the same body in the same client through the same motion: from the same start
states it applies the torques the adapter applied at every physics step and steps, with no
actuator model, no observation and no task. (The motion matters: a physics step's cost depends on
the contacts, so a baseline that holds the body still under constant torques measures something
else.) "bare+read" adds what any explicit actuator model needs on top, reading the joint states
after every physics step: the most an adapter on PyBullet's Python API can reach. Resets are timed
in none of them. The rounds alternate the three; figures are medians over rounds (the ratio the
median of each round's ratio).

Targets: Daisy at least 40x real time (800 control steps/s at 20 Hz, issue 3); every adapter at
least 0.85 of bare PyBullet (issue 14). The planar robots beside PyBullet's own environment of the
same task (pybullet_envs, which the paper's code builds on: HalfCheetahBulletEnv, Walker2DBulletEnv,
HopperBulletEnv) under random actions, resets not timed, in the same rounds; target: ours at least
as fast (issue 33). pybullet_envs needs gym 0.23 (`pip install -e '.[bench]'`); without it the
column says "-".

Then the cost of the physics step each design class gets (a design whose light joints need a
finer step than the configured one gets a divided one, coadapt_lab.robots.actuators.stable_substeps):
the original design, every parameter at its lower bound and at its upper bound, each with its
physics rate and control steps per second under the same random policy.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter, pybullet
from coadapt_lab.project.config import make_config
from coadapt_lab.resources import known_robots

Episode = tuple[int, list[list[list[float]]]]  # reset seed; each control step's physics steps' torques
REFERENCE_ENVS = {
    "half-cheetah": "HalfCheetahBulletEnv",
    "walker": "Walker2DBulletEnv",
    "hopper": "HopperBulletEnv",
}


def adapter_rate(
    adapter: PyBulletSimAdapter, steps: int, record: bool = False
) -> tuple[float, list[Episode]]:
    """Control steps per second of a random policy and its episodes, with each physics step's
    torques where `record` (a recording run's rate costs the recording: report the other's). Every
    call runs the same episodes: the policy's seed is fixed and the simulation deterministic."""
    rng = np.random.default_rng(0)
    applied: list[list[float]] = []
    calls = adapter._calls

    def recording(body: int, joints: list[int], mode: int, forces: list[float]) -> None:
        applied.append(forces)
        calls.apply_torques(body, joints, mode, forces=forces)

    if record:
        adapter._calls = calls._replace(apply_torques=recording)
    episodes: list[Episode] = []
    done, elapsed = 0, 0.0
    while done < steps:
        adapter.reset(done)
        episodes.append((done, []))
        for _ in range(min(adapter.spec.episode_steps, steps - done)):
            action = rng.uniform(-1, 1, adapter.spec.n_act)
            started = time.perf_counter()
            _, info = adapter.step(action)
            elapsed += time.perf_counter() - started
            if record:
                episodes[-1][1].append(applied[:])
                applied.clear()
            done += 1
            if info["terminated"]:
                break
    adapter._calls = calls
    return done / elapsed, episodes


def bare_rate(adapter: PyBulletSimAdapter, episodes: list[Episode], read_states: bool) -> float:
    """Control steps per second of PyBullet alone replaying the episodes' torques; with
    `read_states`, reading the joint states after every physics step too."""
    p, body, joints = adapter._client, adapter._body, adapter._joint_ids
    apply_torques, step_physics, joint_states = (
        p.setJointMotorControlArray,
        p.stepSimulation,
        p.getJointStates,
    )
    done, elapsed = 0, 0.0
    for seed, control_steps in episodes:
        adapter.reset(seed)
        started = time.perf_counter()
        for physics_steps in control_steps:
            for torques in physics_steps:
                apply_torques(body, joints, pybullet.TORQUE_CONTROL, forces=torques)
                step_physics()
                if read_states:
                    joint_states(body, joints)
        elapsed += time.perf_counter() - started
        done += len(control_steps)
    return done / elapsed


def reference_rate(robot: str, steps: int) -> float | None:
    """Control steps per second of PyBullet's own environment of this robot's task under random
    actions (resets not timed); None where there is none or gym is not installed."""
    if robot not in REFERENCE_ENVS:
        return None
    try:
        from pybullet_envs import gym_locomotion_envs
    except ImportError:
        return None
    env = getattr(gym_locomotion_envs, REFERENCE_ENVS[robot])()
    rng = np.random.default_rng(0)
    env.reset()
    done, elapsed = 0, 0.0
    while done < steps:
        action = rng.uniform(-1, 1, env.action_space.shape[0])
        started = time.perf_counter()
        _, _, terminated, _ = env.step(action)
        elapsed += time.perf_counter() - started
        done += 1
        if terminated:
            env.reset()
    env.close()
    return done / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--robots", default=",".join(known_robots()))
    args = parser.parse_args()
    print(
        f"{'robot':<14} {'rate':>6} {'adapter':>8} {'bare':>7} {'bare+read':>10} {'ratio':>6} "
        f"{'read ceiling':>13} {'real time':>10} {'pybullet_envs':>14} {'ours/it':>8}   (control steps/s)"
    )
    for robot in args.robots.split(","):
        sim = make_config(robot, 0, "paper").sim
        adapter = PyBulletSimAdapter(sim, robot)
        adapter.mount(adapter.design_space.original())
        rounds, references = [], []
        for _ in range(args.rounds):
            ours, _ = adapter_rate(adapter, args.steps)
            _, episodes = adapter_rate(adapter, args.steps, record=True)  # recording costs time
            rounds.append((ours, bare_rate(adapter, episodes, False), bare_rate(adapter, episodes, True)))
            references.append(reference_rate(robot, args.steps))
        adapter.close()
        ours, bare, read = (float(np.median(column)) for column in zip(*rounds))
        ratio = float(np.median([a / b for a, b, _ in rounds]))
        ceiling = float(np.median([r / b for _, b, r in rounds]))
        if None in references:
            reference = "-".rjust(14) + "-".rjust(9)
        else:
            against = float(np.median([a / r for (a, _, _), r in zip(rounds, references)]))
            reference = f"{float(np.median(references)):>14.0f} {against:>8.2f}"
        print(
            f"{robot:<14} {sim.control_hz:>4.0f}Hz {ours:>8.0f} {bare:>7.0f} {read:>10.0f} {ratio:>6.2f} "
            f"{ceiling:>13.2f} {ours / sim.control_hz:>9.1f}x {reference}"
        )
    print(
        "targets: ratio >= 0.85 for every robot; daisy >= 800 steps/s (40x real time); "
        "ours/it >= 1 (the planar robots against pybullet_envs)"
    )
    print(f"\n{'robot':<14} {'design':<9} {'physics':>8} {'steps/s':>8} {'cost':>6}   (against the original)")
    for robot in args.robots.split(","):
        sim = make_config(robot, 0, "paper").sim
        adapter = PyBulletSimAdapter(sim, robot)
        space = adapter.design_space
        classes = {
            "original": space.original(),
            "all low": space.validate(space.low),
            "all high": space.validate(space.high),
        }
        rates = {}
        for name, design in classes.items():
            adapter.mount(design)
            rates[name] = float(np.median([adapter_rate(adapter, args.steps)[0] for _ in range(args.rounds)]))
            print(
                f"{robot:<14} {name:<9} {adapter.physics_hz:>6.0f}Hz {rates[name]:>8.0f} "
                f"{rates['original'] / rates[name]:>5.1f}x"
            )
        adapter.close()


if __name__ == "__main__":
    main()
