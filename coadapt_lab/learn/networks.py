"""SAC networks: a tanh-Gaussian actor and twin Q-critics evaluated as ONE batched network.

Every network's input is the robot observation concatenated with the design scaled to [-1, 1].
The twin critics hold their weights stacked, shape (2, in, out), so both Q-functions run in one
`torch.baddbmm` per layer instead of two passes (the main speed-up over per-critic modules).
"""

from __future__ import annotations

import math

import torch
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # CleanRL's bounds, reached through tanh


def mlp(n_in: int, n_out: int, n_hidden_layers: int, hidden_size: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = n_in
    for _ in range(n_hidden_layers):
        layers += [nn.Linear(width, hidden_size), nn.ReLU()]
        width = hidden_size
    layers.append(nn.Linear(width, n_out))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """pi(a | s, xi): a tanh-squashed Gaussian; actions in [-1, 1]."""

    def __init__(self, n_in: int, n_act: int, n_hidden_layers: int, hidden_size: int):
        super().__init__()
        self.trunk = mlp(n_in, 2 * n_act, n_hidden_layers, hidden_size)
        self.n_act = n_act

    def _mean_log_std(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.trunk(x).split(self.n_act, dim=-1)
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(log_std) + 1)
        return mean, log_std

    def sample(
        self, x: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(action (B, A), log_prob (B, 1)) with the reparameterisation trick."""
        mean, log_std = self._mean_log_std(x)
        std = log_std.exp()
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        pre_tanh = mean + std * noise
        action = torch.tanh(pre_tanh)
        log_prob = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1, keepdim=True)
        # tanh change of variables, in the numerically stable form of SB3/TF-Agents
        log_prob -= (2 * (math.log(2) - pre_tanh - nn.functional.softplus(-2 * pre_tanh))).sum(
            -1, keepdim=True
        )
        return action, log_prob

    def deterministic(self, x: torch.Tensor) -> torch.Tensor:
        mean, _ = self._mean_log_std(x)
        return torch.tanh(mean)


class TwinCritic(nn.Module):
    """Q1(s, a, xi) and Q2(s, a, xi) as one network with stacked weights: output (2, B, 1)."""

    def __init__(self, n_in: int, n_hidden_layers: int, hidden_size: int, n_critics: int = 2):
        super().__init__()
        sizes = [n_in] + [hidden_size] * n_hidden_layers + [1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            # the same initialisation as nn.Linear, for each critic
            bound = 1.0 / math.sqrt(fan_in)
            w = torch.empty(n_critics, fan_in, fan_out)
            nn.init.kaiming_uniform_(w.transpose(1, 2), a=math.sqrt(5))
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.empty(n_critics, 1, fan_out).uniform_(-bound, bound)))
        self.n_critics = n_critics

    def forward(self, x: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """x: (B, n_in) shared by both critics, or (n_critics, B, n_in). `detach_params` lets the
        actor loss take gradients through the action without touching the critics' gradients."""
        h = x.expand(self.n_critics, *x.shape) if x.dim() == 2 else x
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if detach_params:
                w, b = w.detach(), b.detach()
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = torch.relu(h)
        return h
