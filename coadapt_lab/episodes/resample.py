"""Trials recorded at another rate, or at uneven times, brought onto a project's control rate:
observations and base poses interpolated at each new step's time, the command in effect then
held (a controller sends one target per period and holds it)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from coadapt_lab.episodes.episode import Episode
from coadapt_lab.errors import InvalidEpisode
from coadapt_lab.robots.tasks import Task


def step_times(times: np.ndarray, control_hz: float) -> np.ndarray:
    """The times of a new step grid at `control_hz` that fits within `times` (s, increasing)."""
    n_steps = math.floor((times[-1] - times[0]) * control_hz + 1e-9)
    return times[0] + np.arange(n_steps + 1) / control_hz


def interpolate(times: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(len(at), k): each column of `values` (len(times), k) linearly interpolated."""
    return np.stack([np.interp(at, times, column) for column in values.T], axis=1)


def interpolate_poses(times: np.ndarray, poses: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(len(at), 7) base poses: positions linear, orientations by normalised linear
    interpolation between neighbouring samples (the shorter way round)."""
    index = np.clip(np.searchsorted(times, at, side="right") - 1, 0, len(times) - 2)
    weight = ((at - times[index]) / (times[index + 1] - times[index]))[:, None]
    before, after = poses[index, 3:7], poses[index + 1, 3:7]
    after = np.where(np.sum(before * after, axis=1, keepdims=True) < 0, -after, after)
    quaternions = (1 - weight) * before + weight * after
    quaternions /= np.linalg.norm(quaternions, axis=1, keepdims=True)
    return np.hstack([interpolate(times, poses[:, :3], at), quaternions])


def held(times: np.ndarray, commands: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(len(at), k): the command in effect at each time (commands[i] holds from times[i])."""
    index = np.clip(np.searchsorted(times, at, side="right") - 1, 0, len(commands) - 1)
    return commands[index]


def resample_episode(episode: Episode, from_hz: float, to_hz: float, task: Task) -> Episode:
    """The episode on the `to_hz` step grid; rewards computed again from the base poses."""
    if episode.base_poses is None:
        raise InvalidEpisode("resampling needs base_poses (the rewards are computed again from them)")
    times = np.arange(episode.n_steps + 1) / from_hz
    at = step_times(times, to_hz)
    if len(at) < 2:
        raise InvalidEpisode(f"the episode is shorter than one step at {to_hz:g} Hz: nothing to resample")
    observations = interpolate(times, episode.observations.astype(np.float64), at)
    poses = interpolate_poses(times, episode.base_poses.astype(np.float64), at)
    actions = held(times[:-1], episode.actions, at[:-1])
    return replace(
        episode,
        observations=observations.astype(np.float32),
        actions=actions.astype(np.float32),
        rewards=task.rewards(poses, to_hz),
        base_poses=poses.astype(np.float32),
        metadata={**episode.metadata, "control_hz": to_hz, "resampled_from_hz": from_hz},
    )
