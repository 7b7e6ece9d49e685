"""Gymnasium environment `coadapt/DaisyHexapod-v0` over the daisy-sim adapter and the task.

import gymnasium as gym, coadapt_lab.sim
env = gym.make("coadapt/DaisyHexapod-v0")
obs, info = env.reset(seed=0, options={"design": {"front_upper": 0.4}})
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from coadapt_lab.adapters.daisy_sim import DaisySimAdapter
from coadapt_lab.config import SimConfig
from coadapt_lab.designs import Design

ENV_ID = "coadapt/DaisyHexapod-v0"


class DaisyHexapodEnv(gym.Env):
    """Walk forward without turning. `options={"design": {...}}` on reset mounts a new design."""

    metadata = {"render_modes": []}

    def __init__(self, design: dict[str, float] | None = None, sim: SimConfig | None = None):
        self.adapter = DaisySimAdapter(sim)
        space = self.adapter.design_space
        self.design: Design = space.from_mapping(design or {}, base=space.original())
        self.adapter.mount(self.design)
        spec = self.adapter.spec
        self.observation_space = spaces.Box(-np.inf, np.inf, (spec.n_obs,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (spec.n_act,), np.float32)
        self._steps = 0
        self._last_pose: np.ndarray | None = None
        self._start_pose: np.ndarray | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options and "design" in options:
            space = self.adapter.design_space
            self.design = space.from_mapping(options["design"], base=space.original())
            self.adapter.mount(self.design)
        episode_seed = int(self.np_random.integers(2**31))
        observation, info = self.adapter.reset(episode_seed)
        self._steps = 0
        self._start_pose = self._last_pose = info["base_pose"]
        return observation, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        assert self._start_pose is not None and self._last_pose is not None
        observation, info = self.adapter.step(np.asarray(action, dtype=np.float64))
        poses = np.stack([self._start_pose, self._last_pose, info["base_pose"]])
        # reward of the last step, measured against the start orientation and heading
        reward = float(self.adapter.task.rewards(poses)[1])
        self._last_pose = info["base_pose"]
        self._steps += 1
        truncated = self._steps >= self.adapter.spec.episode_steps
        return observation, reward, bool(info["terminated"]), truncated, info

    def close(self) -> None:
        self.adapter.close()


def register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point=DaisyHexapodEnv)


register()
