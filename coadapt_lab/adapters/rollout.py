"""One trial on an adapter: reset, act until the task or the time limit ends it, and return the
Episode with the task's rewards (computed from base poses, as for files recorded on a robot)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from coadapt_lab.adapters.base import HardwareAdapter
from coadapt_lab.episodes.episode import Episode
from coadapt_lab.robots.tasks import Task

Policy = Callable[[np.ndarray], np.ndarray]  # observation -> action in [-1, 1]
RECORDED_EXTRAS = ("pose_source", "joint_calibration")  # adapter spec extras kept in the metadata


def run_episode(
    adapter: HardwareAdapter,
    policy: Policy,
    seed: int,
    task: Task,
    purpose: str = "train",
    source: str = "adapter",
) -> tuple[Episode | None, bool]:
    """(episode, interrupted). Ctrl-C during a step, or a safety stop the adapter reports as
    info["stop"] (its reason), ends the trial early: the steps taken so far come back as a
    truncated episode (None when there were none), `interrupted` is True and the metadata's
    `stop_reason` says why."""
    observation, info = adapter.reset(seed)
    observations, actions, poses = [observation], [], [info["base_pose"]]
    terminated, interrupted, n_clipped, stop_reason = False, False, 0, None
    try:
        for _ in range(adapter.spec.episode_steps):
            action = np.asarray(policy(observation), dtype=np.float32)
            observation, info = adapter.step(action)
            observations.append(observation)
            actions.append(action)
            poses.append(info["base_pose"])
            n_clipped += int(info.get("n_clipped", 0))
            if info["terminated"]:
                terminated = True
                break
            if info.get("stop"):  # a robot's safety stop: the trial ends here, truncated
                interrupted, stop_reason = True, str(info["stop"])
                break
    except KeyboardInterrupt:
        interrupted, stop_reason = True, "Ctrl-C"
        observations = observations[: len(actions) + 1]
        poses = poses[: len(actions) + 1]
    if not actions:
        return None, interrupted
    base_poses = np.asarray(poses, dtype=np.float32)
    episode = Episode(
        observations=np.asarray(observations, dtype=np.float32),
        actions=np.asarray(actions, dtype=np.float32),
        rewards=task.rewards(np.asarray(poses, dtype=np.float64), adapter.spec.control_hz),
        terminated=terminated,
        truncated=not terminated,
        base_poses=base_poses,
        source=source,
        purpose=purpose,
        metadata={
            "seed": seed,
            "n_clipped": n_clipped,
            "control_hz": adapter.spec.control_hz,
            "interrupted": interrupted,
            "stop_reason": stop_reason,
            # an adapter that mounts designs is a simulation (HEBI's imitation group says so too)
            "simulated": bool(adapter.spec.extra.get("simulated", adapter.spec.can_mount)),
            # how a robot measured its trial: which pose source, which joint calibration
            **{k: str(v) for k, v in adapter.spec.extra.items() if k in RECORDED_EXTRAS},
        },
    )
    return episode, interrupted
