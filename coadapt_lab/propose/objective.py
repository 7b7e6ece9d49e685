"""The paper's design objective (Eq. 5): (1/n) sum_s Q_pop(s, pi_pop(s, xi), xi), deterministic
actions, over a batch of n recorded start states; every candidate x state pair in one pass."""

from __future__ import annotations

import numpy as np
import torch

from coadapt_lab.learn.sac import SAC, matmul_autocast


class QObjective:
    def __init__(self, sac: SAC, start_states: np.ndarray, to_unit, dtype: torch.dtype = torch.float32):
        """start_states: (n, n_obs) float32; `to_unit` scales designs to the networks' [-1, 1]."""
        self.sac = sac
        self.states = torch.from_numpy(np.ascontiguousarray(start_states, dtype=np.float32))
        self.to_unit = to_unit
        self.dtype = dtype

    def __call__(self, designs: np.ndarray) -> np.ndarray:
        """(m, d) designs in SI units -> (m,) mean min-twin Q over the start states."""
        m, n = len(designs), len(self.states)
        scaled = torch.from_numpy(self.to_unit(np.asarray(designs)).astype(np.float32))
        x = torch.cat(
            [self.states.repeat(m, 1), scaled.repeat_interleave(n, dim=0)], dim=1
        )  # (m*n, n_obs + d): candidate-major
        with torch.no_grad(), matmul_autocast(self.dtype):
            actions = self.sac.actor.deterministic(x)
            q = self.sac.qf(torch.cat([x, actions.to(x.dtype)], dim=1)).float().min(0).values
        return q.view(m, n).mean(dim=1).double().numpy()
