"""Soft Actor-Critic (Haarnoja et al. 2018), one update in the order of the maths (CleanRL style)."""

from __future__ import annotations

import contextlib
import copy
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import torch

from coadapt_lab.learn import compiled
from coadapt_lab.learn.fused_update import AdamState, Layers, UpdateConstants, UpdateTensors
from coadapt_lab.learn.networks import Actor, twin_critic
from coadapt_lab.project.config import SACConfig


@cache
def cpu_has_amx() -> bool:
    try:
        return "amx_bf16" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


def compute_dtype(precision: str) -> torch.dtype:
    """The matmul dtype of the updates: bf16 only where the CPU has AMX units (or if asked)."""
    if precision == "auto":
        return torch.bfloat16 if cpu_has_amx() else torch.float32
    return {"float32": torch.float32, "bfloat16": torch.bfloat16}[precision]


def matmul_autocast(dtype: torch.dtype) -> contextlib.AbstractContextManager:
    """bf16 matmuls on fp32 master weights, where chosen; a no-op in fp32."""
    if dtype == torch.float32:
        return contextlib.nullcontext()
    return torch.autocast("cpu", dtype=dtype)


def clamp_gradients(parameters: list[torch.Tensor], clip: float) -> None:
    """Clamp every gradient element to [-clip, clip] (the official co-adaptation code's hooks)."""
    grads = [p.grad for p in parameters if p.grad is not None]
    if grads:
        torch._foreach_clamp_min_(grads, -clip)
        torch._foreach_clamp_max_(grads, clip)


OPTIMIZER_KEYS = ("actor_optimizer", "q_optimizer", "alpha_optimizer")  # in a state_dict


def _adam(params: object, lr: float) -> torch.optim.Adam:
    return torch.optim.Adam(params, lr=lr, fused=True)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Batch:
    """One minibatch; every input already holds the scaled design."""

    obs: torch.Tensor  # (B, n_obs + d) float32
    actions: torch.Tensor  # (B, n_act)
    rewards: torch.Tensor  # (B, 1)
    next_obs: torch.Tensor  # (B, n_obs + d)
    dones: torch.Tensor  # (B, 1) 1.0 where the task terminated (no bootstrap)


class SAC:
    """Actor, twin critics with Polyak-averaged targets, and the entropy temperature alpha.

    Two update paths compute the same thing: `autograd_update` (the reference, in the order of the
    maths) and the compiled one (learn/fused_update.py under torch.compile), chosen by
    `sac.compile` at the first update."""

    def __init__(self, n_in: int, n_act: int, config: SACConfig, generator: torch.Generator):
        self.config = config
        self.n_in, self.n_act = n_in, n_act
        self.generator = generator
        layers = (config.n_hidden_layers, config.hidden_size)
        self.actor = Actor(n_in, n_act, *layers, init=config.network_init)
        self.qf = twin_critic(n_in + n_act, *layers, init=config.network_init)
        self.qf_target = copy.deepcopy(self.qf).requires_grad_(False)
        self.target_entropy = -float(n_act)
        self.log_alpha = torch.tensor([float(torch.tensor(config.alpha).log())], requires_grad=True)
        self._qf_parameters = list(self.qf.parameters())
        self._actor_parameters = list(self.actor.parameters())
        self._new_optimizers()
        self.dtype = compute_dtype(config.matmul_precision)
        self.n_updates = 0
        self._compiled: bool | None = None  # resolved from config.compile at the first update

    def _new_optimizers(self, state: dict[str, Any] | None = None) -> None:
        """Fresh optimisers, or ones that will resume from `state` (a state_dict's three).
        They are built at first use: torch's first optimiser loads torch._dynamo (1.5 s), which
        a process that only acts or scores designs never needs."""
        self._adams: tuple[torch.optim.Adam, torch.optim.Adam, torch.optim.Adam] | None = None
        self._adam_state = state
        self._tensors: UpdateTensors | None = None  # the compiled path's view of the state

    def _optimizers(self) -> tuple[torch.optim.Adam, torch.optim.Adam, torch.optim.Adam]:
        if self._adams is None:
            lr = self.config.lr
            self._adams = (
                _adam(self.actor.parameters(), lr),
                _adam(self.qf.parameters(), lr),
                _adam([self.log_alpha], lr),
            )
            if self._adam_state is not None:
                for adam, name in zip(self._adams, OPTIMIZER_KEYS):
                    adam.load_state_dict(self._adam_state[name])
                self._adam_state = None
        return self._adams

    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.detach().exp()

    def update(self, batch: Batch) -> dict[str, float]:
        if self._compiled is None:
            self._compiled = compiled.use_compiled(self, batch)
        if self._compiled:
            return self.compiled_update(batch)
        with matmul_autocast(self.dtype):
            return self.autograd_update(batch)

    def compiled_update(self, batch: Batch) -> dict[str, float]:
        """The update as one compiled graph; the noise is drawn here, in the reference's order."""
        if self._tensors is None:
            actor_adam, q_adam, alpha_adam = self._optimizers()
            self._tensors = UpdateTensors(
                Layers.of(self.actor.trunk),
                Layers.of(self.qf),
                Layers.of(self.qf_target),
                self.log_alpha.detach(),
                AdamState.of(actor_adam),
                AdamState.of(q_adam),
                AdamState.of(alpha_adam),
            )
        cfg = self.config
        constants = UpdateConstants(
            cfg.gamma,
            cfg.tau,
            cfg.grad_clip,
            self.target_entropy,
            cfg.auto_alpha,
            self.dtype,
            self.actor.clamped_log_std,
            cfg.entropy_in_target,
        )
        for adam in (self._tensors.qf_adam, self._tensors.actor_adam):
            adam.advance()
        if cfg.auto_alpha:
            self._tensors.alpha_adam.advance()
        shape = batch.actions.shape
        noise_next = torch.randn(shape, generator=self.generator)
        noise = torch.randn(shape, generator=self.generator)
        qf_loss, actor_loss, alpha = compiled.compiled_sac_update()(
            self._tensors, constants, batch.obs, batch.actions, batch.rewards, batch.next_obs,
            batch.dones, noise_next, noise,
        ).tolist()  # fmt: skip
        self.n_updates += 1
        return {"qf_loss": qf_loss, "actor_loss": actor_loss, "alpha": alpha}

    def autograd_update(self, batch: Batch) -> dict[str, float]:
        cfg = self.config
        actor_adam, q_adam, alpha_adam = self._optimizers()
        alpha = self.alpha
        # 1. target: r + gamma * (1 - done) * (min_i Q_target_i(s', a') [- alpha * log pi(a'|s')])
        with torch.no_grad():
            next_actions, next_log_pi = self.actor.sample(batch.next_obs, self.generator)
            qf_next_target = self.qf_target(torch.cat([batch.next_obs, next_actions], -1)).float()
            min_qf_next = qf_next_target.min(0).values
            if cfg.entropy_in_target:
                min_qf_next = min_qf_next - alpha * next_log_pi
            next_q_value = batch.rewards + cfg.gamma * (1.0 - batch.dones) * min_qf_next

        # 2. critic loss: both critics regress on the same target, in one batched pass
        qf_values = self.qf(torch.cat([batch.obs, batch.actions], -1)).float()
        qf_loss = (qf_values - next_q_value).pow(2).mean(dim=(1, 2)).sum()
        q_adam.zero_grad(set_to_none=True)
        qf_loss.backward()
        clamp_gradients(self._qf_parameters, cfg.grad_clip)
        q_adam.step()

        # 3. actor loss: alpha * log pi(a|s) - min_i Q_i(s, a), a ~ pi(.|s); critic weights held
        actions, log_pi = self.actor.sample(batch.obs, self.generator)
        qf_pi = self.qf(torch.cat([batch.obs, actions], -1), detach_params=True).float().min(0).values
        actor_loss = (alpha * log_pi - qf_pi).mean()
        actor_adam.zero_grad(set_to_none=True)
        actor_loss.backward()
        clamp_gradients(self._actor_parameters, cfg.grad_clip)
        actor_adam.step()

        # 4. temperature loss (only with automatic entropy tuning)
        if cfg.auto_alpha:
            alpha_loss = -(self.log_alpha.exp() * (log_pi.detach() + self.target_entropy)).mean()
            alpha_adam.zero_grad(set_to_none=True)
            alpha_loss.backward()
            alpha_adam.step()

        # 5. Polyak update of the target critics
        with torch.no_grad():
            torch._foreach_lerp_(list(self.qf_target.parameters()), list(self.qf.parameters()), cfg.tau)
        self.n_updates += 1
        return {"qf_loss": qf_loss.item(), "actor_loss": actor_loss.item(), "alpha": alpha.item()}

    def copy_from(self, other: SAC) -> None:
        """Take another learner's weights (population -> individual) with fresh optimiser state."""
        self.actor.load_state_dict(other.actor.state_dict())
        self.qf.load_state_dict(other.qf.state_dict())
        self.qf_target.load_state_dict(other.qf_target.state_dict())
        with torch.no_grad():
            self.log_alpha.copy_(other.log_alpha)
        self._new_optimizers()

    def is_finite(self) -> bool:
        """Whether every network value and the temperature are finite numbers."""
        tensors = [
            *self.actor.parameters(),
            *self.qf.parameters(),
            *self.qf_target.parameters(),
            self.log_alpha,
        ]
        return all(bool(torch.isfinite(t).all()) for t in tensors)

    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "qf": self.qf.state_dict(),
            "qf_target": self.qf_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            **{name: adam.state_dict() for name, adam in zip(OPTIMIZER_KEYS, self._optimizers())},
            "n_updates": self.n_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.qf.load_state_dict(state["qf"])
        self.qf_target.load_state_dict(state["qf_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self._new_optimizers({name: state[name] for name in OPTIMIZER_KEYS})
        self.n_updates = int(state["n_updates"])
