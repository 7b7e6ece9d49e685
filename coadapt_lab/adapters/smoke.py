"""`python -m coadapt_lab.adapters.smoke NAME`: run the conformance check and a short scripted
tripod walk on an adapter, printing what a lab checks first (does the stock design walk?)."""

from __future__ import annotations

import sys

import numpy as np

from coadapt_lab.adapters.checker import check_adapter
from coadapt_lab.adapters.registry import load_adapter
from coadapt_lab.designs import DesignSpace
from coadapt_lab.errors import LabError
from coadapt_lab.gaits import tripod_action
from coadapt_lab.tasks import WalkForward, heading


def main(name: str) -> None:
    adapter = load_adapter(name)
    design = DesignSpace.for_robot("daisy").original()
    check_adapter(adapter, design)
    adapter.mount(design)
    _, info = adapter.reset(0)
    poses = [info["base_pose"]]
    for t in range(adapter.spec.episode_steps):
        _, info = adapter.step(tripod_action(t, adapter.spec.control_hz))
        poses.append(info["base_pose"])
        if info["terminated"]:
            break
    adapter.close()
    track = np.array(poses)
    forward = (track[-1, :3] - track[0, :3]) @ heading(track[0, 3:7])
    print(
        f"{name}: conformance check passed; scripted tripod gait on the stock design: "
        f"{len(track) - 1} steps, {forward:.2f} m forward, return {WalkForward().rewards(track).sum():.1f}"
    )


if __name__ == "__main__":
    try:
        main(sys.argv[1] if len(sys.argv) > 1 else "daisy-sim")
    except LabError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(1)
