"""A reference controller for a policy written by `coadapt-lab export-policy`: the loop a robot's
controller runs, here against the simulated robot so it can be tried on any machine.

    python docs/examples/run_exported_policy.py policy.onnx [--robot daisy] [--steps 200]

Every control period (the sidecar's control_hz): read the observation in the sidecar's layout,
run the file with the targets sent last, send the new joint targets (rad). The file already
limits how far each target moves per period (`max_step_rad`); a robot's controller must still
watch its own limits. The simulated robot takes actions in [-1, 1], so the targets are mapped
back with the sidecar's action mapping; a real robot takes the targets in rad as they are.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import onnxruntime

from coadapt_lab.adapters.registry import open_adapter
from coadapt_lab.project.config import make_config


def targets_to_actions(targets: np.ndarray, joints: list[dict]) -> np.ndarray:
    """The sidecar's action mapping, inverted: rad -> [-1, 1]."""
    stand = np.array([j["stand_rad"] for j in joints])
    high = np.array([j["action_high_rad"] for j in joints]) - stand
    low = stand - np.array([j["action_low_rad"] for j in joints])
    return np.clip(np.where(targets >= stand, (targets - stand) / high, (targets - stand) / low), -1.0, 1.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("policy", type=Path)
    parser.add_argument("--robot", default="daisy")
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args()
    sidecar = json.loads(Path(f"{args.policy}.json").read_text())
    session = onnxruntime.InferenceSession(str(args.policy))
    config = make_config(args.robot, 0, "paper")
    robot = open_adapter("pybullet-sim", args.robot, config.sim)
    robot.mount(robot.design_space.from_mapping(sidecar["design"]))
    n = len(sidecar["joints"])
    observation, _ = robot.reset(0)
    previous = observation[:n].astype(np.float32)  # the measured joint positions
    largest_step = 0.0
    for _ in range(args.steps):
        (targets,) = session.run(None, {"observation": observation[None], "previous_targets": previous[None]})
        largest_step = max(largest_step, float(np.abs(targets[0] - previous).max()))
        observation, _ = robot.step(targets_to_actions(targets[0], sidecar["joints"]))
        previous = targets[0]
    robot.close()
    print(
        f"ran {args.steps} steps at {sidecar['control_hz']:g} Hz; largest target step {largest_step:.3f} rad"
    )


if __name__ == "__main__":
    main()
