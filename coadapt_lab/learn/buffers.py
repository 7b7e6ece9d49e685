"""Replay buffers derived from the stored episodes (never stored twice).

Observations are kept once per episode, (T+1) rows each, in one growing array; transition i is
row `obs_row[i]` -> row `obs_row[i] + 1`, which halves the memory of storing next_obs apart.
Transitions are in episode-id order; past the capacity the oldest go first, so the buffer built
from the store on open equals the one grown episode by episode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from coadapt_lab.learn.sac import Batch


class _Growing:
    """An append-only array that doubles its capacity."""

    def __init__(self, width: tuple[int, ...], dtype: np.dtype):
        self.data = np.empty((1024, *width), dtype=dtype)
        self.size = 0

    def extend(self, rows: np.ndarray) -> None:
        need = self.size + len(rows)
        if need > len(self.data):
            grown = np.empty((max(need, 2 * len(self.data)), *self.data.shape[1:]), self.data.dtype)
            grown[: self.size] = self.data[: self.size]
            self.data = grown
        self.data[self.size : need] = rows
        self.size = need

    @property
    def view(self) -> np.ndarray:
        return self.data[: self.size]


@dataclass
class EpisodeArrays:
    """What a buffer needs of one stored episode."""

    design_id: int
    observations: np.ndarray  # (T+1, n_obs) float32
    actions: np.ndarray  # (T, n_act) float32
    rewards: np.ndarray  # (T,) float32
    terminated: bool


class ReplayData:
    """Every training transition of the project with its design; the buffers are index sets."""

    def __init__(self, n_obs: int, n_act: int, scaled_designs: dict[int, np.ndarray]):
        self.n_obs, self.n_act = n_obs, n_act
        self.scaled_designs = dict(scaled_designs)  # design id -> (d,) in [-1, 1]
        self._design_table: tuple[np.ndarray, np.ndarray] | None = None  # sorted ids, rows
        self.observations = _Growing((n_obs,), np.dtype(np.float32))
        self.actions = _Growing((n_act,), np.dtype(np.float32))
        self.rewards = _Growing((), np.dtype(np.float32))
        self.dones = _Growing((), np.dtype(np.float32))
        self.obs_row = _Growing((), np.dtype(np.int64))
        self.design_of = _Growing((), np.dtype(np.int32))
        self.start_rows = _Growing((), np.dtype(np.int64))
        self.start_design = _Growing((), np.dtype(np.int32))

    @property
    def n_transitions(self) -> int:
        return self.actions.size

    def add(self, episode: EpisodeArrays) -> None:
        n_steps = len(episode.actions)
        first_row = self.observations.size
        self.observations.extend(episode.observations)
        self.actions.extend(episode.actions)
        self.rewards.extend(episode.rewards)
        dones = np.zeros(n_steps, np.float32)
        dones[-1] = float(episode.terminated)
        self.dones.extend(dones)
        self.obs_row.extend(first_row + np.arange(n_steps))
        self.design_of.extend(np.full(n_steps, episode.design_id, np.int32))
        self.start_rows.extend(np.array([first_row]))
        self.start_design.extend(np.array([episode.design_id], np.int32))

    def set_design(self, design_id: int, scaled: np.ndarray) -> None:
        self.scaled_designs[design_id] = scaled
        self._design_table = None

    def _design_matrix(self, design_ids: np.ndarray) -> np.ndarray:
        """(B, d) scaled designs of the given ids; the lookup table is built once per change."""
        if self._design_table is None:
            ids = np.array(sorted(self.scaled_designs))
            rows = np.stack([self.scaled_designs[i] for i in ids]).astype(np.float32)
            self._design_table = (ids, rows)
        ids, rows = self._design_table
        return rows[np.searchsorted(ids, design_ids)]

    def population_indices(self, capacity: int) -> tuple[int, int]:
        """[start, end) of the newest `capacity` transitions."""
        return max(0, self.n_transitions - capacity), self.n_transitions

    def individual_indices(self, design_id: int, capacity: int) -> np.ndarray:
        found = np.flatnonzero(self.design_of.view == design_id)
        return found[-capacity:]

    def batch(self, indices: np.ndarray) -> Batch:
        rows = self.obs_row.view[indices]
        design = self._design_matrix(self.design_of.view[indices])
        obs = np.concatenate([self.observations.data[rows], design], axis=1)
        next_obs = np.concatenate([self.observations.data[rows + 1], design], axis=1)
        return Batch(
            obs=torch.from_numpy(obs),
            actions=torch.from_numpy(self.actions.data[indices]),
            rewards=torch.from_numpy(self.rewards.data[indices]).unsqueeze(1),
            next_obs=torch.from_numpy(next_obs),
            dones=torch.from_numpy(self.dones.data[indices]).unsqueeze(1),
        )

    def start_states(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, n_obs) first observations of every episode and (n,) their design ids."""
        return self.observations.data[self.start_rows.view], self.start_design.view.copy()
