"""The episode file format (`.npz`, version 1): trials recorded on a real robot, for import.

Reading validates everything a file can be checked for on its own (format, shapes, dtypes,
finiteness, action range, length); the importer then checks it against the project (design,
duplicates). Every error names the file, the field and what was expected. The format is
documented in docs/episode-format.md; `coadapt-lab episode template` writes an example.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coadapt_lab.episodes import Episode
from coadapt_lab.errors import InvalidEpisode
from coadapt_lab.files import atomic_write_bytes
from coadapt_lab.resample import resample_episode
from coadapt_lab.tasks import Task

FORMAT_VERSION = 1
ACTION_SLACK = 1e-6  # float rounding allowed beyond [-1, 1]
FLOAT_KINDS = ("f",)


@dataclass(frozen=True)
class EpisodeLayout:
    """What the project expects of an episode: from the adapter spec of its robot."""

    robot: str
    n_obs: int
    n_act: int
    max_steps: int
    control_hz: float  # the project's control rate (sim.control_hz)
    yaw_index: int | None  # where base/yaw is in the observation, if the robot observes it


RATE_POLICIES = ("check", "resample", "force")  # a file at another control rate: refused, converted, taken
YAW_AT_START = 1e-3  # rad: the first observation's yaw must be 0 (docs/conventions.md)


@dataclass(frozen=True)
class EpisodeFile:
    path: Path
    episode: Episode
    design_id: int | None  # metadata.design_id
    design: dict[str, float] | None  # metadata.design: the measured vector, SI units


def read_episode_file(path: Path, layout: EpisodeLayout, task: Task, rate: str = "check") -> EpisodeFile:
    """Parse and validate one file; raises InvalidEpisode('FILE: field: expected ...'). A file
    at another control rate than the project's is refused, or with `rate` resampled or taken."""

    def fail(message: str) -> InvalidEpisode:
        return InvalidEpisode(f"{path}: {message}")

    if not path.is_file():
        raise fail("no such file" if not path.exists() else "not a file: expected an .npz episode file")
    try:
        data = path.read_bytes()
        with np.load(io.BytesIO(data), allow_pickle=False) as archive:
            fields = {name: archive[name] for name in archive.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise fail(f"not a readable .npz episode file ({exc})") from None
    for name in (
        "format_version",
        "observations",
        "actions",
        "terminated",
        "truncated",
        "control_hz",
        "metadata",
    ):
        if name not in fields:
            raise fail(f"field '{name}' is missing")
    version = _scalar(fields["format_version"], "format_version", int, fail)
    if version != FORMAT_VERSION:
        raise fail(f"format_version = {version}: expected {FORMAT_VERSION}")
    observations = _floats(fields["observations"], "observations", fail)
    actions = _floats(fields["actions"], "actions", fail)
    n_steps = actions.shape[0] if actions.ndim == 2 else -1
    if actions.ndim != 2 or actions.shape[1] != layout.n_act:
        raise fail(f"actions has shape {actions.shape}: expected (T, {layout.n_act})")
    if n_steps < 1:
        raise fail("actions has 0 steps: expected an episode of at least one step")
    if n_steps > layout.max_steps:
        raise fail(
            f"actions has {n_steps} steps: expected at most {layout.max_steps} (ingest.max_episode_steps)"
        )
    if observations.shape != (n_steps + 1, layout.n_obs):
        raise fail(f"observations has shape {observations.shape}: expected ({n_steps + 1}, {layout.n_obs})")
    if np.any(np.abs(actions) > 1.0 + ACTION_SLACK):
        worst = float(np.max(np.abs(actions)))
        raise fail(
            f"actions reach {worst:g}: expected values within [-1, 1] (scale them as the adapter does)"
        )
    base_poses = None
    if "base_poses" in fields:
        base_poses = _floats(fields["base_poses"], "base_poses", fail)
        if base_poses.shape != (n_steps + 1, 7):
            raise fail(f"base_poses has shape {base_poses.shape}: expected ({n_steps + 1}, 7)")
    terminated = _scalar(fields["terminated"], "terminated", bool, fail)
    truncated = _scalar(fields["truncated"], "truncated", bool, fail)
    control_hz = _scalar(fields["control_hz"], "control_hz", float, fail)
    if not control_hz > 0:
        raise fail(f"control_hz = {control_hz}: expected a positive rate in Hz")
    if "rewards" in fields:
        rewards = _floats(fields["rewards"], "rewards", fail)
        if rewards.shape != (n_steps,):
            raise fail(f"rewards has shape {rewards.shape}: expected ({n_steps},)")
    elif base_poses is not None:
        rewards = task.rewards(base_poses.astype(np.float64), control_hz)
    else:
        raise fail("field 'rewards' is missing: expected rewards, or base_poses to compute them from")
    if layout.yaw_index is not None and abs(observations[0, layout.yaw_index]) > YAW_AT_START:
        raise fail(
            f"observations[0] base/yaw = {observations[0, layout.yaw_index]:.4g} rad: expected 0, yaw "
            "counted from the heading at the episode's start (docs/conventions.md)"
        )
    metadata = _metadata(fields["metadata"], layout, fail)
    design = metadata.get("design")
    episode = Episode(
        observations=observations.astype(np.float32),
        actions=np.clip(actions, -1.0, 1.0).astype(np.float32),
        rewards=np.asarray(rewards, dtype=np.float32),
        terminated=terminated,
        truncated=truncated,
        base_poses=None if base_poses is None else base_poses.astype(np.float32),
        source=f"file:{path.name}",
        metadata={**metadata, "control_hz": control_hz, "file": path.name},
    )
    if not math.isclose(control_hz, layout.control_hz, rel_tol=1e-9):
        if rate == "check":
            raise fail(
                f"control_hz = {control_hz:g}: expected {layout.control_hz:g} Hz, this project's control "
                "rate (sim.control_hz); --resample converts the file, --force takes it as it is"
            )
        if rate == "resample":
            try:
                episode = resample_episode(episode, control_hz, layout.control_hz, task)
            except InvalidEpisode as exc:
                raise fail(f"--resample: {exc}") from None
    return EpisodeFile(path, episode, metadata.get("design_id"), design)


def _floats(array: np.ndarray, name: str, fail: Any) -> np.ndarray:
    if array.dtype.kind not in FLOAT_KINDS:
        raise fail(f"{name} has dtype {array.dtype}: expected float32 or float64")
    if not np.all(np.isfinite(array)):
        raise fail(f"{name} holds NaN or inf: expected finite numbers")
    return array


def _scalar(array: np.ndarray, name: str, kind: type, fail: Any) -> Any:
    if array.shape != () or array.dtype.kind not in {bool: "b", int: "iu", float: "fiu"}[kind]:
        expected = {bool: "true or false", int: "an integer", float: "a number"}[kind]
        raise fail(f"{name} = {array!r}: expected a single value, {expected}")
    return kind(array.item())


def _metadata(array: np.ndarray, layout: EpisodeLayout, fail: Any) -> dict[str, Any]:
    if array.shape != () or array.dtype.kind != "U":
        raise fail("metadata: expected a JSON object stored as one string")
    try:
        metadata = json.loads(str(array.item()))
    except json.JSONDecodeError as exc:
        raise fail(f"metadata is not valid JSON ({exc})") from None
    if not isinstance(metadata, dict):
        raise fail("metadata: expected a JSON object")
    robot = metadata.get("robot")
    if robot != layout.robot:
        raise fail(f"metadata.robot = {robot!r}: expected {layout.robot!r} (this project's robot)")
    design_id = metadata.get("design_id")
    if design_id is not None and (
        not isinstance(design_id, int) or isinstance(design_id, bool) or design_id < 1
    ):
        raise fail(f"metadata.design_id = {design_id!r}: expected a design id such as 7")
    design = metadata.get("design")
    if design is not None and (
        not isinstance(design, dict) or not all(isinstance(v, (int, float)) for v in design.values())
    ):
        raise fail("metadata.design: expected an object of parameter names to values in SI units")
    return metadata


def write_episode_file(
    path: Path, episode: Episode, metadata: dict[str, Any], control_hz: float, with_rewards: bool = True
) -> None:
    """Write `episode` in the current format (atomically); without rewards, a reader computes
    them from the base poses."""
    fields: dict[str, Any] = {
        "format_version": np.array(FORMAT_VERSION),
        "observations": episode.observations.astype(np.float32),
        "actions": episode.actions.astype(np.float32),
        "terminated": np.array(episode.terminated),
        "truncated": np.array(episode.truncated),
        "control_hz": np.array(float(control_hz)),
        "metadata": np.array(json.dumps(metadata)),
    }
    if with_rewards or episode.base_poses is None:
        fields["rewards"] = episode.rewards.astype(np.float32)
    if episode.base_poses is not None:
        fields["base_poses"] = episode.base_poses.astype(np.float32)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **fields)
    atomic_write_bytes(path, buffer.getvalue())
