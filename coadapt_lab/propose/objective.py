"""The paper's design objective (Eq. 5): (1/n) sum_s Q_pop(s, pi_pop(s, xi), xi), deterministic
actions, over a batch of n recorded start states; every candidate x state pair in one pass.

The networks are frozen during a search, so their weights are copied once, in the search's
dtype (bf16 reaches the CPU's AMX units), and the first layer of each network is split by input:
the start-state part is computed once per state and the design part once per candidate, and
only the sum of the two (plus, for the critic, the action part) is formed per pair. That avoids
building the (candidates x states, obs + design) input and every per-call cast of the weights.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from coadapt_lab.learn.networks import StackedMLP
from coadapt_lab.learn.sac import SAC


class _FrozenStack:
    """A StackedMLP's weights in one dtype, laid out for fast inference.

    Hidden layers are padded to a multiple of 32 units (AMX tile width) with one extra unit held
    at 1, whose outgoing weights are the next layer's bias: every layer is one plain `bmm`, no
    bias pass. The first layer is split by input (obs, design, rest) as the module explains."""

    def __init__(self, net: StackedMLP, n_obs: int, n_design: int, dtype: torch.dtype):
        weights = [w.detach() for w in net.weights]
        biases = [b.detach() for b in net.biases]
        n_stack, hidden = weights[0].shape[0], weights[0].shape[2]
        self.width = -(-(hidden + 1) // 32) * 32
        self.dtype = dtype
        self._buffers: list[torch.Tensor] | None = None

        def padded(w: torch.Tensor, b: torch.Tensor, n_out: int, carry_one: bool) -> torch.Tensor:
            out = torch.zeros(n_stack, self.width, n_out)
            out[:, :hidden, : w.shape[2]] = w
            out[:, hidden, : w.shape[2]] = b[:, 0]
            if carry_one:
                out[:, hidden, hidden] = 1.0
            return out.to(dtype)

        first = torch.zeros(n_stack, weights[0].shape[1], self.width)
        first[:, :, :hidden] = weights[0]
        self.w_obs = first[:, :n_obs].to(dtype)
        self.w_design = first[:, n_obs : n_obs + n_design].to(dtype)
        self.w_rest = first[:, n_obs + n_design :].to(dtype)  # the critic's action input
        self.first_bias = torch.zeros(n_stack, 1, self.width)
        self.first_bias[:, 0, :hidden] = biases[0][:, 0]
        self.first_bias[:, 0, hidden] = 1.0  # the bias-carrying unit
        self.first_bias = self.first_bias.to(dtype)
        last = len(weights) - 1
        self.layers = [
            padded(w, b, self.width if i < last else w.shape[2], carry_one=i < last)
            for i, (w, b) in enumerate(zip(weights, biases))
            if i > 0
        ]

    def _relu_(self, h: torch.Tensor) -> torch.Tensor:
        if self.dtype == torch.bfloat16:
            # A bf16 value is negative exactly when its int16 bit pattern is; clamping the
            # integers at 0 is ReLU (with -x -> +0) and runs ~4x faster than bf16 relu_ here.
            h.view(torch.int16).clamp_(min=0)
            return h
        return torch.relu_(h)

    def _workspace(self, n_rows: int) -> list[torch.Tensor]:
        """Two activation buffers and an output buffer, kept between calls: fresh tensors of this
        size come from mmap and page-fault on every layer, which costs more than the matmuls."""
        if self._buffers is None or self._buffers[0].shape[1] != n_rows:
            n_stack, n_out = self.layers[-1].shape[0], self.layers[-1].shape[2]
            self._buffers = [
                torch.empty(n_stack, n_rows, self.width, dtype=self.dtype),
                torch.empty(n_stack, n_rows, self.width, dtype=self.dtype),
                torch.empty(n_stack, n_rows, n_out, dtype=self.dtype),
            ]
        return self._buffers

    def __call__(self, obs: torch.Tensor, design: torch.Tensor, rest: torch.Tensor | None) -> torch.Tensor:
        """obs (n, O), design (m, D), rest (m*n, R) or None -> (stack, m*n, out), candidate-major.
        The result is a view of a buffer that the next call overwrites."""
        per_obs = torch.matmul(obs, self.w_obs) + self.first_bias  # (S, n, W)
        per_design = torch.matmul(design, self.w_design)  # (S, m, W)
        n_stack, m, n = per_design.shape[0], per_design.shape[1], per_obs.shape[1]
        h, spare, result = self._workspace(m * n)
        torch.add(per_design[:, :, None, :], per_obs[:, None, :, :], out=h.view(n_stack, m, n, self.width))
        if rest is not None:
            h.baddbmm_(rest.expand(n_stack, *rest.shape), self.w_rest)
        self._relu_(h)
        for w in self.layers[:-1]:
            torch.bmm(h, w, out=spare)
            h, spare = self._relu_(spare), h
        return torch.bmm(h, self.layers[-1], out=result)


class QObjective:
    def __init__(
        self,
        sac: SAC,
        start_states: np.ndarray,
        to_unit: Callable[[np.ndarray], np.ndarray],
        dtype: torch.dtype = torch.float32,
    ):
        """start_states: (n, n_obs); `to_unit` scales designs to the networks' [-1, 1]."""
        states = np.ascontiguousarray(start_states, dtype=np.float32)
        self.n_states, n_obs = states.shape
        n_in = sac.actor.trunk.weights[0].shape[1]
        n_design = n_in - n_obs
        self.states = torch.from_numpy(states).to(dtype)
        self.to_unit = to_unit
        self.dtype = dtype
        self.n_act = sac.actor.n_act
        self.actor = _FrozenStack(sac.actor.trunk, n_obs, n_design, dtype)
        self.critic = _FrozenStack(sac.qf, n_obs, n_design, dtype)

    def __call__(self, designs: np.ndarray) -> np.ndarray:
        """(m, d) designs in SI units -> (m,) mean min-twin Q over the start states."""
        m = len(designs)
        scaled = torch.from_numpy(np.asarray(self.to_unit(np.asarray(designs)), dtype=np.float32)).to(
            self.dtype
        )
        with torch.no_grad():
            mean = self.actor(self.states, scaled, None)[0, :, : self.n_act]
            actions = torch.tanh(mean)
            q = self.critic(self.states, scaled, actions).min(0).values
        return q.float().view(m, self.n_states).mean(dim=1).double().numpy()
