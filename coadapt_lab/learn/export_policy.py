"""`export-policy`: a design's policy as a file for the robot's controller (ONNX or
TorchScript): by default the one its next trial should use (the population policy for a design's
first `schedule.population_policy_episodes` trials, then its individual policy), deterministic,
or stochastic as the learner's own trials explore (the controller feeds the noise, from a seed).
The design input and the action scaling are built in: the file maps the robot's observation
vector to joint position targets in radians. A JSON file next to it documents the inputs, the
outputs and where the policy came from."""

from __future__ import annotations

import copy
import io
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from coadapt_lab.errors import LabError
from coadapt_lab.files import atomic_write_bytes
from coadapt_lab.learn.input_scaling import InputScaling, input_scaling
from coadapt_lab.learn.networks import Actor
from coadapt_lab.robots.description import BASE_OBSERVABLES
from coadapt_lab.robots.model import RobotModel

FORMATS = ("onnx", "torchscript")


class DeployedPolicy(nn.Module):
    """(observation (B, n_obs), previous_targets (B, n_joints)) float32 -> joint position targets
    (B, n_joints) in rad: the policy's targets, moved from the previous ones by no more than each
    joint's top speed over one control period (the simulation ramps its targets the same way)."""

    def __init__(
        self,
        actor: Actor,
        scaled_design: np.ndarray,
        model: RobotModel,
        control_hz: float,
        input_scaling: InputScaling | None = None,
    ):
        super().__init__()
        self.actor = copy.deepcopy(actor).eval()
        n_obs = len(model.observation_names)
        offset, scale = (
            (np.zeros(n_obs), np.ones(n_obs))
            if input_scaling is None
            else (input_scaling.offset, input_scaling.scale)
        )  # what the networks see of an observation, as the agent feeds them
        self.register_buffer("obs_offset", torch.as_tensor(offset, dtype=torch.float32))
        self.register_buffer("obs_scale", torch.as_tensor(scale, dtype=torch.float32))
        stand = torch.tensor(model.stand_pose, dtype=torch.float32)  # a copy: the model's array is read-only
        self.register_buffer("design", torch.as_tensor(scaled_design, dtype=torch.float32)[None])
        self.register_buffer("stand", stand)
        self.register_buffer("up", torch.tensor(model.action_high, dtype=torch.float32) - stand)
        self.register_buffer("down", stand - torch.tensor(model.action_low, dtype=torch.float32))
        self.register_buffer("max_step", torch.tensor(max_steps(model, control_hz), dtype=torch.float32))

    def forward(self, observation: torch.Tensor, previous_targets: torch.Tensor) -> torch.Tensor:
        return self._targets(self.actor.deterministic(self._network_input(observation)), previous_targets)

    def _network_input(self, observation: torch.Tensor) -> torch.Tensor:
        seen = (observation - self.obs_offset) * self.obs_scale
        return torch.cat([seen, self.design.expand(observation.shape[0], -1)], dim=1)

    def _targets(self, action: torch.Tensor, previous_targets: torch.Tensor) -> torch.Tensor:
        wanted = self.stand + torch.where(action >= 0, action * self.up, action * self.down)
        return torch.clamp(wanted, previous_targets - self.max_step, previous_targets + self.max_step)


class StochasticDeployedPolicy(DeployedPolicy):
    """(observation, previous_targets, noise (B, n_joints) standard normal) -> joint targets: one
    draw of the policy's squashed Gaussian, as the learner's training trials act. The controller
    supplies the noise, so a seed reproduces a trial on any runtime."""

    def forward(  # type: ignore[override]
        self, observation: torch.Tensor, previous_targets: torch.Tensor, noise: torch.Tensor
    ) -> torch.Tensor:
        mean, raw_log_std = self.actor.head(self._network_input(observation))
        return self._targets(self.actor.draw(mean, raw_log_std, noise).action, previous_targets)


def max_steps(model: RobotModel, control_hz: float) -> np.ndarray:
    """(n_joints,) rad: the most a joint's target moves in one control period (its top speed)."""
    return model.max_speeds / control_hz


def export_policy(
    policy: DeployedPolicy, n_obs: int, fmt: str, out: Path, description: dict[str, Any]
) -> Path:
    """Write the policy and `<out>.json`; returns the JSON's path."""
    if fmt not in FORMATS:
        raise LabError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if out.is_dir():
        raise LabError(f"--out {out}: is a directory; expected a file name")
    example: tuple[torch.Tensor, ...] = (torch.zeros(1, n_obs), policy.stand[None].clone())
    inputs = ["observation", "previous_targets"]
    if isinstance(policy, StochasticDeployedPolicy):
        example, inputs = (*example, torch.zeros_like(policy.stand)[None]), [*inputs, "noise"]
    buffer = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript-based exporters announce their successors
        if fmt == "onnx":
            torch.onnx.export(
                policy,
                example,
                buffer,
                dynamo=False,
                input_names=inputs,
                output_names=["joint_targets"],
                dynamic_axes={name: {0: "batch"} for name in (*inputs, "joint_targets")},
            )
        else:
            torch.jit.save(torch.jit.trace(policy, example), buffer)
    sidecar = out.with_name(out.name + ".json")
    atomic_write_bytes(out, buffer.getvalue())
    atomic_write_bytes(sidecar, (json.dumps(description, indent=2) + "\n").encode())
    return sidecar


CHOICES = ("next", "population", "individual")


def export_design_policy(
    project: Any,
    design_id: int | None,
    fmt: str,
    out: Path,
    choice: str = "next",
    noise_seed: int | None = None,
) -> Path:
    """Export a design's policy: `choice` "next" is the one its next trial should use, as the
    learner's own trials would (the population policy for its first population_policy_episodes
    trials or while it has no individual policy, then the individual one); "population" is the
    design-conditioned population policy (the newest checkpoint of any design; before any
    training, the untrained one the first trials start from); "individual" the design's own (its
    newest checkpoint). With `noise_seed` the policy is stochastic (StochasticDeployedPolicy) and
    the sidecar says how to draw the noise from the seed."""
    from coadapt_lab.learn.agent import CoadaptationAgent
    from coadapt_lab.learn.checkpoints import load_latest

    store, space, config = project.store, project.design_space, project.config
    if project.description.control != "position":
        raise LabError(
            f"export-policy: {config.project.robot} is torque-controlled (a simulated task): an "
            "exported policy commands a robot's joint position targets"
        )
    row = store.design_or_current(design_id)
    trials_so_far = store.counts().get(row.id, (0, 0, None))[0]
    individual = load_latest(store, project.networks_dir, row.id)
    first_trials = config.schedule.population_policy_episodes
    if choice == "next":
        choice = "population" if trials_so_far < first_trials or individual is None else "individual"
    found = load_latest(store, project.networks_dir, None) if choice == "population" else individual
    if found is None and choice == "individual":
        raise LabError(
            f"{row.label} has no trained policy yet: ingest episodes for it first, or export the "
            "population policy for its first trials (--population)"
        )
    layout = project.episode_layout()
    scaling = input_scaling(
        config.sac.observation_scaling, RobotModel(space.original(), config.project.robot)
    )
    agent = CoadaptationAgent(
        layout.n_obs, layout.n_act, space.dim, config.sac, config.schedule, project.seed, scaling
    )
    if found is not None:
        agent.load_state_dict(found[1])
    design = project.built_design(row)
    model = RobotModel(design, config.project.robot)
    actor = (agent.population if choice == "population" else agent.individual).actor
    control_hz = config.sim.control_hz
    kind = DeployedPolicy if noise_seed is None else StochasticDeployedPolicy
    policy = kind(actor, space.to_unit(design.vector), model, control_hz, scaling)
    on_population = trials_so_far < first_trials
    description = _sidecar(model, layout.n_obs, control_hz, noise_seed) | {
        "format": fmt,
        "policy": choice,
        "stochastic": noise_seed is not None,
        "trained": found is not None,
        "design_id": row.id,
        "design": row.effective_params,
        "as_built": row.as_built is not None,
        "checkpoint": found[0]["path"] if found else None,
        # what the learner's own schedule runs next on this design (DESIGN.md §4)
        "next_trial": {
            "number": trials_so_far + 1,
            "policy": "population" if on_population or individual is None else "individual",
            "population_policy_episodes": first_trials,
        },
    }
    return export_policy(policy, layout.n_obs, fmt, out, description)


def _sidecar(model: RobotModel, n_obs: int, control_hz: float, noise_seed: int | None) -> dict[str, Any]:
    """What a robot's controller needs to run the file: inputs, outputs, limits, rate."""
    steps = max_steps(model, control_hz)
    noise = (
        []
        if noise_seed is None
        else [
            {
                "name": "noise",
                "shape": ["batch", model.n_joints],
                "seed": noise_seed,
                "meaning": "standard normal draws, a fresh row every control step: "
                f"numpy.random.default_rng({noise_seed}).standard_normal({model.n_joints}) in turn "
                "(zeros give the deterministic policy's targets)",
            }
        ]
    )
    return {
        "control_hz": control_hz,
        "conventions": "docs/conventions.md",
        "inputs": [
            {
                "name": "observation",
                "shape": ["batch", n_obs],
                "layout": [
                    {"name": name, "unit": observation_unit(name)} for name in model.observation_names
                ],
            },
            {
                "name": "previous_targets",
                "shape": ["batch", model.n_joints],
                "unit": "rad",
                "meaning": "the targets the controller sent last (at the first step: the measured joint positions)",
            },
            *noise,
        ],
        "output": {
            "name": "joint_targets",
            "shape": ["batch", model.n_joints],
            "unit": "rad",
            "meaning": "position targets, within each joint's [action_low, action_high] and at most "
            "max_step_rad from previous_targets",
        },
        "joints": [
            {
                "name": joint.name,
                "lower_rad": joint.lower,
                "upper_rad": joint.upper,
                "stand_rad": float(stand),
                "action_low_rad": float(low),
                "action_high_rad": float(high),
                "max_step_rad": float(step),
                "max_speed_rad_s": joint.actuator.max_speed,
            }
            for joint, stand, low, high, step in zip(
                model.joints, model.stand_pose, model.action_low, model.action_high, steps
            )
        ],
        "action_mapping": "action a in [-1, 1] (the network's) to a target: stand + a * (action_high - "
        "stand) for a >= 0, stand + a * (stand - action_low) for a < 0",
    }


def observation_unit(name: str) -> str:
    """The unit of an observation name: a joint's position or velocity, or a base value."""
    kind = name.rpartition("/")[2]
    return {"position": "rad", "velocity": "rad/s"}.get(kind) or BASE_OBSERVABLES[kind]
