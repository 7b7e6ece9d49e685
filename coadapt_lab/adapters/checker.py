"""check_adapter: the conformance test a lab runs on its own adapter before trusting it."""

from __future__ import annotations

import numpy as np

from coadapt_lab.adapters.base import HardwareAdapter
from coadapt_lab.errors import AdapterError
from coadapt_lab.robots.designs import Design


def check_adapter(adapter: HardwareAdapter, design: Design, n_steps: int = 10) -> None:
    """Raise AdapterError naming the first broken promise of the HardwareAdapter protocol."""
    spec = adapter.spec
    if spec.n_obs == 0 or spec.n_act == 0:
        raise AdapterError("adapter spec must name its observations and actions")
    adapter.mount(design)

    def run(seed: int) -> np.ndarray:
        observation, info = adapter.reset(seed)
        trajectory = [_checked(observation, info, spec.n_obs, "reset")]
        rng = np.random.default_rng(seed)
        for _ in range(n_steps):
            observation, info = adapter.step(rng.uniform(-1, 1, spec.n_act))
            trajectory.append(_checked(observation, info, spec.n_obs, "step"))
            if not isinstance(info.get("terminated"), bool) or "n_clipped" not in info:
                raise AdapterError("step info must hold 'terminated' (bool) and 'n_clipped'")
        return np.array(trajectory)

    first, again = run(0), run(0)
    if not np.array_equal(first, again):
        raise AdapterError("the same seed and actions must give the same trajectory")
    if np.array_equal(first[0], run(1)[0]) and n_steps > 0:
        raise AdapterError("reset(seed) ignores its seed: start states never vary")


def _checked(observation: np.ndarray, info: dict, n_obs: int, where: str) -> np.ndarray:
    observation = np.asarray(observation)
    if observation.shape != (n_obs,):
        raise AdapterError(f"{where}: observation shape {observation.shape}, expected ({n_obs},)")
    if not np.all(np.isfinite(observation)):
        raise AdapterError(f"{where}: observation is not finite")
    pose = np.asarray(info.get("base_pose", ()))
    if pose.shape != (7,) or not np.all(np.isfinite(pose)):
        raise AdapterError(f"{where}: info['base_pose'] must be 7 finite numbers")
    return np.concatenate([observation, pose])
