"""Gymnasium environments over the PyBullet simulation of every installed robot and its task:
`coadapt/DaisyHexapod-v0`, `coadapt/HalfCheetah-v0`, `coadapt/Walker-v0`, `coadapt/Hopper-v0`
(each description's `[robot] environment`; a lab's own robot gets `coadapt/<name>-v0`).

import gymnasium as gym, coadapt_lab.adapters.gymnasium_env
env = gym.make("coadapt/HalfCheetah-v0")
obs, info = env.reset(seed=0, options={"design": {"bthigh": 1.5}})
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.errors import LabError
from coadapt_lab.project.config import SimConfig, make_config
from coadapt_lab.resources import known_robots
from coadapt_lab.robots.description import robot_description
from coadapt_lab.robots.designs import Design


class RobotEnv(gym.Env):
    """The robot's task in simulation, on the robot's own rates and episode length (its
    description's [defaults.sim]). `options={"design": {...}}` on reset mounts a new design."""

    metadata = {"render_modes": []}

    def __init__(
        self, robot: str = "daisy", design: dict[str, float] | None = None, sim: SimConfig | None = None
    ):
        self.adapter = PyBulletSimAdapter(sim or make_config(robot, 0, "paper").sim, robot)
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
        reward = float(self.adapter.task.rewards(poses, self.adapter.spec.control_hz)[1])
        self._last_pose = info["base_pose"]
        self._steps += 1
        truncated = self._steps >= self.adapter.spec.episode_steps
        return observation, reward, bool(info["terminated"]), truncated, info

    def close(self) -> None:
        self.adapter.close()


def environment_id(robot: str) -> str:
    return f"coadapt/{robot_description(robot).environment}"


def register() -> None:
    """One environment per installed robot description (one that does not parse is left out:
    `init --robot` reports it)."""
    for robot in known_robots():
        try:
            env_id = environment_id(robot)
        except LabError:
            continue
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=RobotEnv, kwargs={"robot": robot})


register()
