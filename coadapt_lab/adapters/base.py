"""The HardwareAdapter protocol: what a lab implements to run trials on its robot.

The adapter owns I/O with the body (mount, reset, step, close). Reward and termination belong to
the task (`coadapt_lab.robots.tasks`), the same code for the simulation and the robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from coadapt_lab.robots.designs import Design


@dataclass(frozen=True)
class AdapterSpec:
    observation_names: tuple[str, ...]
    action_names: tuple[str, ...]
    control_hz: float  # Hz
    episode_steps: int  # control steps per episode
    can_mount: bool = False  # True when mount() builds the design itself (a simulation)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n_obs(self) -> int:
        return len(self.observation_names)

    @property
    def n_act(self) -> int:
        return len(self.action_names)


@runtime_checkable
class HardwareAdapter(Protocol):
    """One robot body. `step` returns the observation and an info dict that must hold
    `base_pose` (7,) x y z qx qy qz qw, `terminated` (bool, the body failed: flipped or fell) and
    `n_clipped` (actions that were out of [-1, 1] and clipped)."""

    spec: AdapterSpec

    def mount(self, design: Design) -> None:
        """The design on the body before its trials: a simulation builds it (can_mount); a real
        robot's adapter takes its joint limits and stand pose from it (the lab built it)."""
        ...

    def reset(self, seed: int) -> tuple[np.ndarray, dict[str, Any]]: ...

    def step(self, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]: ...

    def close(self) -> None: ...
