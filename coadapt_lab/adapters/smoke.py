"""`python -m coadapt_lab.adapters.smoke NAME [ROBOT]`: run the conformance check and a short
scripted walk (the robot's [gait]) on an adapter, printing what a lab checks first (does the
stock design walk?)."""

from __future__ import annotations

import sys

import numpy as np

from coadapt_lab.adapters.checker import check_adapter
from coadapt_lab.adapters.registry import open_adapter
from coadapt_lab.errors import LabError
from coadapt_lab.project.config import make_config
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.gaits import Gait
from coadapt_lab.robots.tasks import heading


def main(name: str, robot: str = "daisy") -> None:
    config = make_config(robot, 0, "paper")  # the robot's own rates and episode length
    adapter = open_adapter(name, robot, config.sim)
    design = DesignSpace.for_robot(robot).original()
    gait = Gait.of(robot)
    check_adapter(adapter, design)
    adapter.mount(design)
    _, info = adapter.reset(0)
    poses = [info["base_pose"]]
    for t in range(adapter.spec.episode_steps):
        _, info = adapter.step(gait.action(t, adapter.spec.control_hz))
        poses.append(info["base_pose"])
        if info["terminated"]:
            break
    adapter.close()
    track = np.array(poses)
    forward = (track[-1, :3] - track[0, :3]) @ heading(track[0, 3:7])
    print(
        f"{name}: conformance check passed; scripted gait on the stock {robot}: "
        f"{len(track) - 1} steps, {forward:.2f} m forward, return {config.task.rewards(track, adapter.spec.control_hz).sum():.1f}"
    )


if __name__ == "__main__":
    try:
        main(*(sys.argv[1:3] or ["pybullet-sim"]))
    except LabError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(1)
