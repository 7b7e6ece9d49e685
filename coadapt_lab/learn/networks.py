"""SAC networks: a tanh-Gaussian actor and twin Q-critics evaluated as ONE batched network.

Every network's input is the robot observation concatenated with the design scaled to [-1, 1].
The twin critics hold their weights stacked, shape (2, in, out), so both Q-functions run in one
`torch.baddbmm` per layer instead of two passes. The actor uses the same layer with a stack of
one, which also lets bf16 autocast reach the CPU's AMX units (its bf16 `bmm` is ~2.4x faster
than fp32 there, while bf16 `addmm` is not).
"""

from __future__ import annotations

import math

import torch
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # CleanRL's bounds, reached through tanh
RLKIT_LOG_STD_MIN = -20.0  # rlkit clamps the raw log-std to [-20, LOG_STD_MAX] instead
FINAL_LAYER_SCALE = 0.01  # the actor's output layer starts this small (as PPO policies do)
# rlkit's Mlp and TanhGaussianPolicy (rail-berkeley/rlkit, torch/networks.py, sac/policies.py)
RLKIT_HIDDEN_BIAS = 0.1
RLKIT_CRITIC_OUTPUT_BOUND, RLKIT_ACTOR_OUTPUT_BOUND = 3e-3, 1e-3


class StackedMLP(nn.Module):
    """`n_stack` independent ReLU MLPs with stacked weights, shape (n_stack, in, out), evaluated
    together with one `torch.baddbmm` per layer. Output (n_stack, B, n_out)."""

    def __init__(self, n_in: int, n_out: int, n_hidden_layers: int, hidden_size: int, n_stack: int):
        super().__init__()
        sizes = [n_in] + [hidden_size] * n_hidden_layers + [n_out]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            # nn.Linear's initialisation, for each member of the stack
            bound = 1.0 / math.sqrt(fan_in)
            w = torch.empty(n_stack, fan_in, fan_out)
            nn.init.kaiming_uniform_(w.transpose(1, 2), a=math.sqrt(5))
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.empty(n_stack, 1, fan_out).uniform_(-bound, bound)))
        self.n_stack = n_stack

    def forward(self, x: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """x: (B, n_in), shared by every member. `detach_params` lets a loss take gradients
        through the input (the actor's action) without touching these weights' gradients."""
        h = x.expand(self.n_stack, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if detach_params:
                w, b = w.detach(), b.detach()
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = torch.relu_(h)
        return h


def rlkit_initialise_(mlp: StackedMLP, output_bound: float) -> None:
    """Start `mlp` as rlkit starts its Mlp (the paper's code's networks): hidden weights uniform
    within 1 / sqrt(the layer's width) (its fanin_init reads nn.Linear's first dimension, the
    output's), hidden biases 0.1, the output layer uniform within `output_bound`."""
    last = len(mlp.weights) - 1
    with torch.no_grad():
        for i, (w, b) in enumerate(zip(mlp.weights, mlp.biases)):
            if i < last:
                bound = 1.0 / math.sqrt(w.shape[2])
                w.uniform_(-bound, bound)
                b.fill_(RLKIT_HIDDEN_BIAS)
            else:
                w.uniform_(-output_bound, output_bound)
                b.uniform_(-output_bound, output_bound)


class SquashedGaussian:
    """One reparameterised draw a = tanh(mean + std * noise) and its log-probability, keeping the
    intermediate values the hand-derived actor gradient (learn/fused_update.py) needs."""

    def __init__(
        self, mean: torch.Tensor, raw_log_std: torch.Tensor, noise: torch.Tensor, clamped: bool = False
    ):
        """`clamped`: the log-std is the raw output clamped to [RLKIT_LOG_STD_MIN, LOG_STD_MAX]
        (rlkit's TanhGaussianPolicy), else the raw output squashed into the bounds by tanh."""
        self.noise = noise
        self.clamped = clamped
        if clamped:
            log_std = raw_log_std.clamp(RLKIT_LOG_STD_MIN, LOG_STD_MAX)
            self.inside = ((raw_log_std > RLKIT_LOG_STD_MIN) & (raw_log_std < LOG_STD_MAX)).to(log_std.dtype)
        else:
            self.tanh_raw_log_std = torch.tanh(raw_log_std)
            log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (self.tanh_raw_log_std + 1)
        self.std = log_std.exp()
        pre_tanh = mean + self.std * noise
        self.action = torch.tanh(pre_tanh)
        log_prob = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1, keepdim=True)
        # tanh change of variables, in the numerically stable form of SB3/TF-Agents
        self.log_prob = log_prob - (2 * (math.log(2) - pre_tanh - nn.functional.softplus(-2 * pre_tanh))).sum(
            -1, keepdim=True
        )

    def backward(self, grad_action: torch.Tensor, grad_log_prob: torch.Tensor) -> torch.Tensor:
        """d loss / d (mean, raw log-std), (B, 2A), from d loss / d action (B, A) and
        d loss / d log_prob (B, 1). d log_prob / d pre_tanh = 2 tanh(pre_tanh) = 2 a, and
        d log_prob / d log_std = -1 at fixed noise."""
        a = self.action
        grad_pre_tanh = grad_action * (1 - a * a) + grad_log_prob * 2 * a
        grad_log_std = grad_pre_tanh * self.std * self.noise - grad_log_prob
        if self.clamped:
            grad_raw = grad_log_std * self.inside
        else:
            grad_raw = grad_log_std * (0.5 * (LOG_STD_MAX - LOG_STD_MIN)) * (1 - self.tanh_raw_log_std.pow(2))
        return torch.cat([grad_pre_tanh, grad_raw], dim=-1)


class Actor(nn.Module):
    """pi(a | s, xi): a tanh-squashed Gaussian; actions in [-1, 1]."""

    def __init__(self, n_in: int, n_act: int, n_hidden_layers: int, hidden_size: int, init: str = "pytorch"):
        super().__init__()
        self.trunk = StackedMLP(n_in, 2 * n_act, n_hidden_layers, hidden_size, n_stack=1)
        self.n_act = n_act
        # A new policy's mean action is ~0, the stand pose, whatever the observation: exploration
        # starts from a body that stands, not from the random posture of an untrained network.
        # Its spread: std exp(-1.5) = 0.22 before the tanh (the log-std bounds' middle), or as
        # rlkit's policy (the paper's code's) starts, std 1 (its log-std layer starts near 0).
        self.clamped_log_std = init == "rlkit"
        if init == "rlkit":
            rlkit_initialise_(self.trunk, RLKIT_ACTOR_OUTPUT_BOUND)
        else:
            with torch.no_grad():
                self.trunk.weights[-1].mul_(FINAL_LAYER_SCALE)
                self.trunk.biases[-1].zero_()

    def head(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, raw log-std) of pi(.|x), each (B, A), before the log-std is bounded."""
        mean, raw_log_std = self.trunk(x)[0].float().split(self.n_act, dim=-1)
        return mean, raw_log_std

    def draw(self, mean: torch.Tensor, raw_log_std: torch.Tensor, noise: torch.Tensor) -> SquashedGaussian:
        """The action a `noise` draws from pi(.|x), whose head gave (mean, raw_log_std)."""
        return SquashedGaussian(mean, raw_log_std, noise, self.clamped_log_std)

    def sample(
        self, x: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(action (B, A), log_prob (B, 1)) with the reparameterisation trick."""
        mean, raw_log_std = self.head(x)
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        drawn = self.draw(mean, raw_log_std, noise)
        return drawn.action, drawn.log_prob

    def deterministic(self, x: torch.Tensor) -> torch.Tensor:
        mean, _ = self.head(x)
        return torch.tanh(mean)


def twin_critic(n_in: int, n_hidden_layers: int, hidden_size: int, init: str = "pytorch") -> StackedMLP:
    """Q1(s, a, xi) and Q2(s, a, xi) as one network: output (2, B, 1)."""
    critic = StackedMLP(n_in, 1, n_hidden_layers, hidden_size, n_stack=2)
    if init == "rlkit":
        rlkit_initialise_(critic, RLKIT_CRITIC_OUTPUT_BOUND)
    return critic
