"""`export-policy`: the deterministic individual policy of a design as a file for the robot's
controller (ONNX or TorchScript). The design input and the action scaling are built in: the
file maps the robot's observation vector to joint position targets in radians. A JSON file
next to it documents the observation layout, the outputs and where the policy came from."""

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
from coadapt_lab.learn.networks import Actor
from coadapt_lab.robot import RobotModel

FORMATS = ("onnx", "torchscript")


class DeployedPolicy(nn.Module):
    """observation (B, n_obs) float32 -> joint position targets (B, n_joints) in rad."""

    def __init__(self, actor: Actor, scaled_design: np.ndarray, model: RobotModel):
        super().__init__()
        self.actor = copy.deepcopy(actor).eval()
        stand = torch.as_tensor(model.stand_pose, dtype=torch.float32)
        self.register_buffer("design", torch.as_tensor(scaled_design, dtype=torch.float32)[None])
        self.register_buffer("stand", stand)
        self.register_buffer("up", torch.as_tensor(model.action_high, dtype=torch.float32) - stand)
        self.register_buffer("down", stand - torch.as_tensor(model.action_low, dtype=torch.float32))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        x = torch.cat([observation, self.design.expand(observation.shape[0], -1)], dim=1)
        action = self.actor.deterministic(x)
        return self.stand + torch.where(action >= 0, action * self.up, action * self.down)


def export_policy(
    policy: DeployedPolicy, n_obs: int, fmt: str, out: Path, description: dict[str, Any]
) -> Path:
    """Write the policy and `<out>.json`; returns the JSON's path."""
    if fmt not in FORMATS:
        raise LabError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if out.is_dir():
        raise LabError(f"--out {out}: is a directory; expected a file name")
    example = torch.zeros(1, n_obs)
    buffer = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript-based exporters announce their successors
        if fmt == "onnx":
            torch.onnx.export(
                policy,
                (example,),
                buffer,
                dynamo=False,
                input_names=["observation"],
                output_names=["joint_targets"],
                dynamic_axes={"observation": {0: "batch"}, "joint_targets": {0: "batch"}},
            )
        else:
            torch.jit.save(torch.jit.trace(policy, example), buffer)
    sidecar = out.with_name(out.name + ".json")
    atomic_write_bytes(out, buffer.getvalue())
    atomic_write_bytes(sidecar, (json.dumps(description, indent=2) + "\n").encode())
    return sidecar


def export_design_policy(project: Any, design_id: int | None, fmt: str, out: Path) -> Path:
    """Export the individual policy a design was trained with (its newest checkpoint)."""
    from coadapt_lab.ingest import episode_layout
    from coadapt_lab.learn.agent import CoadaptationAgent
    from coadapt_lab.learn.checkpoints import load_latest

    store, space, config = project.store, project.design_space, project.config
    row = store.design_or_current(design_id)
    found = load_latest(store, project.networks_dir, row.id)
    if found is None:
        raise LabError(f"{row.label} has no trained policy yet: ingest episodes for it first")
    checkpoint, state = found
    layout = episode_layout(project)
    agent = CoadaptationAgent(
        layout.n_obs, layout.n_act, space.dim, config.sac, config.schedule, project.seed
    )
    agent.load_state_dict(state)
    design = space.from_mapping(row.effective_params)
    model = RobotModel(design, config.project.robot)
    policy = DeployedPolicy(agent.individual.actor, space.to_unit(design.vector), model)
    description = {
        "format": fmt,
        "design_id": row.id,
        "design": row.effective_params,
        "checkpoint": checkpoint["path"],
        "input": {
            "name": "observation",
            "shape": ["batch", layout.n_obs],
            "layout": list(model.observation_names),
        },
        "output": {
            "name": "joint_targets",
            "shape": ["batch", layout.n_act],
            "unit": "rad",
            "joints": model.joint_names,
            "meaning": "position targets; the network's action 0 is the stand pose, +-1 the ends of "
            "each joint's working range (docs/task.md)",
        },
        "control_hz": config.sim.control_hz,
    }
    return export_policy(policy, layout.n_obs, fmt, out, description)
