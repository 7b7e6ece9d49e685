"""The Episode value type and its content hash.

An episode is what one trial on a prototype produced: T actions and the T+1 observations around
them, the T rewards computed by the task, and (when known) the T+1 base poses.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

ARRAY_NAMES = ("observations", "actions", "rewards", "base_poses")


@dataclass(frozen=True)
class Episode:
    observations: np.ndarray  # (T+1, n_obs) float32
    actions: np.ndarray  # (T, n_act) float32, in [-1, 1]
    rewards: np.ndarray  # (T,) float32
    terminated: bool  # the task ended it (flip, chassis contact): no bootstrap after the last step
    truncated: bool  # stopped by the time limit or an interruption
    base_poses: np.ndarray | None = None  # (T+1, 7) float32: x y z qx qy qz qw
    source: str = "adapter"  # adapter name or "file:<name>"
    purpose: str = "train"  # train | eval (eval episodes stay out of the replay buffers)
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.actions.shape[0])

    @property
    def episode_return(self) -> float:
        return float(np.sum(self.rewards, dtype=np.float64))

    def arrays(self) -> dict[str, np.ndarray]:
        found = {
            "observations": self.observations,
            "actions": self.actions,
            "rewards": self.rewards,
            "base_poses": self.base_poses,
        }
        return {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in found.items() if v is not None}

    def sha256(self) -> str:
        """Content hash of the arrays and flags: the same trial imported twice hashes the same."""
        digest = hashlib.sha256()
        for name, array in self.arrays().items():
            digest.update(name.encode())
            digest.update(str(array.shape).encode())
            digest.update(array.tobytes())
        digest.update(f"terminated={self.terminated};truncated={self.truncated}".encode())
        return digest.hexdigest()
