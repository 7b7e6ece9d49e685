"""The SAC update as one function of tensors: hand-derived gradients and an in-place Adam.

`SAC.autograd_update` is the reference: autograd, torch.optim, one small op at a time. At the
paper's sizes (batch 256, three layers of 200) its cost on a CPU is mostly per-op overhead, and
`torch.compile` cannot see through `.backward()` and `optimizer.step()` (graph breaks). Here every
backward is written out (dW = h^T g, db = sum g, dh = g W^T, the ReLU mask; the tanh-Gaussian's in
networks.SquashedGaussian), Adam is applied in place on torch.optim's own state tensors (so
checkpoints do not depend on the path), and no Python value is read back mid-update. The whole
update is therefore one graph that `torch.compile` fuses (learn/compiled.py). Tests hold this
path to the reference, update by update.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from coadapt_lab.learn.networks import SquashedGaussian, StackedMLP


@dataclass
class Layers:
    """The weights and biases of one StackedMLP, as plain tensors sharing the parameters' storage."""

    weights: list[torch.Tensor]
    biases: list[torch.Tensor]

    @classmethod
    def of(cls, net: StackedMLP) -> Layers:
        return cls([w.detach() for w in net.weights], [b.detach() for b in net.biases])

    @property
    def tensors(self) -> list[torch.Tensor]:
        return [*self.weights, *self.biases]


@dataclass
class AdamState:
    """torch.optim.Adam's per-parameter state (step, exp_avg, exp_avg_sq) and its hyper-parameters."""

    steps: list[torch.Tensor]
    exp_avgs: list[torch.Tensor]
    exp_avg_sqs: list[torch.Tensor]
    lr: float
    beta1: float
    beta2: float
    eps: float
    # this step's lr / bias_correction1 and sqrt(bias_correction2), set by advance(): a graph
    # input, because inductor would otherwise recompute the powers for every element
    scalars: torch.Tensor = field(default_factory=lambda: torch.zeros(2))

    @classmethod
    def of(cls, optimizer: torch.optim.Adam) -> AdamState:
        """The optimiser's state tensors, created as torch.optim creates them on a first step."""
        group = optimizer.param_groups[0]
        for p in group["params"]:
            if not optimizer.state[p]:
                optimizer.state[p] = {
                    "step": torch.tensor(0.0),
                    "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                    "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
                }
        states = [optimizer.state[p] for p in group["params"]]
        beta1, beta2 = group["betas"]
        return cls(
            [s["step"] for s in states],
            [s["exp_avg"] for s in states],
            [s["exp_avg_sq"] for s in states],
            group["lr"],
            beta1,
            beta2,
            group["eps"],
        )

    def advance(self) -> None:
        """Count the coming step (outside the graph) and set its bias corrections, computed as
        torch.optim computes them, in Python floats."""
        torch._foreach_add_(self.steps, 1)
        step = float(self.steps[0])  # every tensor of the network has taken the same steps
        self.scalars = torch.tensor([self.lr / (1 - self.beta1**step), math.sqrt(1 - self.beta2**step)])

    def step(self, params: list[torch.Tensor], grads: list[torch.Tensor]) -> None:
        """Adam (Kingma & Ba 2015) in torch.optim's form, in place; advance() came first."""
        step_size, bias_correction2_sqrt = self.scalars[0], self.scalars[1]
        for p, g, m, v in zip(params, grads, self.exp_avgs, self.exp_avg_sqs):
            m.lerp_(g, 1 - self.beta1)
            v.mul_(self.beta2).addcmul_(g, g, value=1 - self.beta2)
            p.sub_(step_size * m / ((v.sqrt() / bias_correction2_sqrt).add_(self.eps)))


class _Pass:
    """One forward pass of a StackedMLP that keeps what its backward needs."""

    def __init__(self, layers: Layers, x: torch.Tensor, n_stack: int, dtype: torch.dtype):
        self.weights = [w.to(dtype) for w in layers.weights]
        self.dtype = dtype
        h = x.to(dtype).expand(n_stack, *x.shape)
        self.layer_inputs: list[torch.Tensor] = []
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, layers.biases)):
            self.layer_inputs.append(h)
            h = torch.baddbmm(b.to(dtype), h, w)
            if i < last:
                h = torch.relu(h)
        self.output = h.float()  # (n_stack, B, n_out)

    def backward(
        self,
        grad_output: torch.Tensor,
        rows: slice = slice(None),
        weight_grads: bool = True,
        input_grad: bool = False,
    ) -> tuple[list[torch.Tensor], torch.Tensor | None]:
        """(weight grads then bias grads, input grad (n_stack, B, n_in)) from d loss / d output
        of the batch `rows` (the other rows do not reach the loss)."""
        grad_w: list[torch.Tensor] = []
        grad_b: list[torch.Tensor] = []
        g = grad_output
        grad_input = None
        for i in reversed(range(len(self.weights))):
            layer_input = self.layer_inputs[i][:, rows]
            if weight_grads:
                grad_b.append(g.float().sum(1, keepdim=True))
                g = g.to(self.dtype)
                grad_w.append(torch.bmm(layer_input.transpose(1, 2), g).float())
            g = g.to(self.dtype)
            if i > 0:
                g = torch.ops.aten.threshold_backward(
                    torch.bmm(g, self.weights[i].transpose(1, 2)), layer_input, 0
                )
            elif input_grad:
                grad_input = torch.bmm(g, self.weights[0].transpose(1, 2)).float()
        return grad_w[::-1] + grad_b[::-1], grad_input


def _clamped(grads: list[torch.Tensor], clip: float) -> list[torch.Tensor]:
    """Each gradient element clamped to [-clip, clip] (the official co-adaptation code's hooks)."""
    return [g.clamp(-clip, clip) for g in grads]


@dataclass
class UpdateTensors:
    """Everything one update reads and writes in place."""

    actor: Layers
    qf: Layers
    qf_target: Layers
    log_alpha: torch.Tensor
    actor_adam: AdamState
    qf_adam: AdamState
    alpha_adam: AdamState


@dataclass(frozen=True)
class UpdateConstants:
    gamma: float
    tau: float
    grad_clip: float
    target_entropy: float
    auto_alpha: bool
    dtype: torch.dtype
    clamped_log_std: bool  # the actor's log-std parametrisation (networks.SquashedGaussian)
    entropy_in_target: bool  # sac.entropy_in_target


def sac_update(
    t: UpdateTensors,
    c: UpdateConstants,
    obs: torch.Tensor,
    actions: torch.Tensor,
    rewards: torch.Tensor,
    next_obs: torch.Tensor,
    dones: torch.Tensor,
    noise_next: torch.Tensor,
    noise: torch.Tensor,
) -> torch.Tensor:
    """One SAC update (critic, actor, temperature, targets) in the order of `autograd_update`;
    returns (qf_loss, actor_loss, alpha) as one tensor."""
    n_batch, n_act = actions.shape
    alpha = t.log_alpha.exp()
    # the actor does not change between its two uses, so it runs once on next_obs and obs
    actor_pass = _Pass(t.actor, torch.cat([next_obs, obs]), 1, c.dtype)
    mean, raw_log_std = actor_pass.output[0].split(n_act, dim=-1)
    drawn_next = SquashedGaussian(mean[:n_batch], raw_log_std[:n_batch], noise_next, c.clamped_log_std)
    drawn = SquashedGaussian(mean[n_batch:], raw_log_std[n_batch:], noise, c.clamped_log_std)

    # 1. target: r + gamma * (1 - done) * (min_i Q_target_i(s', a') [- alpha * log pi(a'|s')])
    target_pass = _Pass(t.qf_target, torch.cat([next_obs, drawn_next.action], -1), 2, c.dtype)
    min_qf_next = target_pass.output.min(0).values
    if c.entropy_in_target:
        min_qf_next = min_qf_next - alpha * drawn_next.log_prob
    next_q_value = rewards + c.gamma * (1.0 - dones) * min_qf_next

    # 2. critic loss sum_i mean (Q_i - y)^2; its gradient is 2 (Q_i - y) / B
    critic_pass = _Pass(t.qf, torch.cat([obs, actions], -1), 2, c.dtype)
    error = critic_pass.output - next_q_value
    qf_loss = error.pow(2).mean(dim=(1, 2)).sum()
    grads, _ = critic_pass.backward(error * (2.0 / n_batch))
    t.qf_adam.step(t.qf.tensors, _clamped(grads, c.grad_clip))

    # 3. actor loss mean(alpha * log pi - min_i Q_i(s, a)) through the updated critic, held fixed
    pi_pass = _Pass(t.qf, torch.cat([obs, drawn.action], -1), 2, c.dtype)
    q0, q1 = pi_pass.output
    actor_loss = (alpha * drawn.log_prob - torch.minimum(q0, q1)).mean()
    first_is_min = (q0 <= q1).float()  # where torch.min's gradient goes: ties to the first
    grad_q = torch.stack([-first_is_min, first_is_min - 1.0]) / n_batch
    _, grad_input = pi_pass.backward(grad_q, weight_grads=False, input_grad=True)
    assert grad_input is not None
    grad_action = grad_input.sum(0)[:, -n_act:]
    grad_head = drawn.backward(grad_action, (alpha / n_batch).expand(n_batch, 1))
    grads, _ = actor_pass.backward(grad_head[None], rows=slice(n_batch, None))
    t.actor_adam.step(t.actor.tensors, _clamped(grads, c.grad_clip))

    # 4. temperature loss -mean(alpha * (log pi + target entropy)); d/d log_alpha is the same
    if c.auto_alpha:
        grad_log_alpha = -(alpha * (drawn.log_prob + c.target_entropy).mean())
        t.alpha_adam.step([t.log_alpha], [grad_log_alpha])

    # 5. Polyak update of the target critics
    for target, online in zip(t.qf_target.tensors, t.qf.tensors):
        target.lerp_(online, c.tau)
    return torch.stack([qf_loss, actor_loss, alpha[0]])
