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
import struct
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coadapt_lab.episodes.episode import Episode
from coadapt_lab.episodes.resample import resample_episode
from coadapt_lab.errors import InvalidEpisode
from coadapt_lab.files import atomic_write_bytes
from coadapt_lab.robots.tasks import Task

FORMAT_VERSION = 1
ACTION_SLACK = 1e-6  # float rounding allowed beyond [-1, 1]
FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))
FIELDS = ("format_version", "observations", "actions", "rewards", "base_poses", "terminated", "truncated",
          "control_hz", "metadata")  # fmt: skip
MAX_METADATA_BYTES = 64 * 1024
MAX_METADATA_DEPTH = 16
MAX_CONTROL_HZ = 10_000.0
MAX_DESIGN_ID = 2**31 - 1
PURPOSES = ("train", "eval")  # metadata.purpose: a training trial, or a deterministic evaluation
QUATERNION_SLACK = 1e-3  # |q| may differ from 1 by this (float32 rounding, a tracker's noise)
MAX_POSITION_M = 1e4  # a base further than 10 km from the origin is a unit error
MAX_REWARD = 1e4  # per step: the tasks pay about 1 (docs/task.md); more would swamp the critic


@dataclass(frozen=True)
class EpisodeLayout:
    """What the project expects of an episode: from the adapter spec of its robot."""

    robot: str
    n_obs: int
    n_act: int
    max_steps: int
    control_hz: float  # the project's control rate (sim.control_hz)
    yaw_index: int | None  # where base/yaw is in the observation, if the robot observes it
    # (n_obs,) physical ranges of each observation (joint limits with a margin, speeds with a
    # factor, heights): a value outside is a unit or sign error, not a trial
    observation_low: tuple[float, ...] = ()
    observation_high: tuple[float, ...] = ()
    observation_names: tuple[str, ...] = ()

    def member_cap(self) -> int:
        """Bytes the largest member of a valid file can hold (the observations at the most steps)."""
        return (self.max_steps + 1) * max(self.n_obs, 7) * 8 + MAX_METADATA_BYTES + 1024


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
    fields = _read_members(path, layout, fail)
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
    if not 0 < control_hz <= MAX_CONTROL_HZ:
        raise fail(f"control_hz = {control_hz}: expected a positive rate in Hz, at most {MAX_CONTROL_HZ:g}")
    _check_ranges(observations, base_poses, layout, fail)
    if "rewards" in fields:
        rewards = _floats(fields["rewards"], "rewards", fail)
        if rewards.shape != (n_steps,):
            raise fail(f"rewards has shape {rewards.shape}: expected ({n_steps},)")
        if np.any(np.abs(rewards) > MAX_REWARD):
            raise fail(
                f"rewards reach {float(np.abs(rewards).max()):.3g}: expected at most {MAX_REWARD:g} a step"
            )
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
        purpose=metadata.get("purpose", "train"),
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
    """The array as it will be stored (float32), checked there: a value finite in float64 but
    beyond float32 would be stored as inf."""
    if array.dtype not in FLOAT_DTYPES:
        raise fail(f"{name} has dtype {array.dtype}: expected float32 or float64")
    if not np.all(np.isfinite(array)):
        raise fail(f"{name} holds NaN or inf: expected finite numbers")
    with np.errstate(over="ignore"):
        stored = array.astype(np.float32)
    if not np.all(np.isfinite(stored)):
        raise fail(
            f"{name} holds values beyond float32 (up to {float(np.abs(array).max()):.3g}): expected physical values"
        )
    return stored


# what zipfile and numpy raise on damaged data (RuntimeError and NotImplementedError: flags and
# methods zipfile does not support; struct.error: a header cut short)
ZIP_ERRORS = (
    OSError,
    ValueError,
    EOFError,
    zipfile.BadZipFile,
    zlib.error,
    struct.error,
    NotImplementedError,
)


def _read_members(path: Path, layout: EpisodeLayout, fail: Any) -> dict[str, np.ndarray]:
    """The archive's arrays, read with bounds: the zip directory is checked before any member is
    read (names, encryption, compression, declared sizes), and each member is read no further
    than the largest a valid file needs, so a small file cannot unpack into gigabytes."""
    cap = layout.member_cap()
    try:
        if path.stat().st_size > 16 * cap:
            raise fail(
                f"the file is {path.stat().st_size} bytes: expected at most {16 * cap} (ingest.max_episode_steps)"
            )
        archive = zipfile.ZipFile(path)
    except ZIP_ERRORS as exc:
        raise fail(f"not a readable .npz episode file ({str(exc)[:80]})") from None
    fields: dict[str, np.ndarray] = {}
    with archive:
        for info in archive.infolist():
            name = info.filename.removesuffix(".npy")
            if not info.filename.endswith(".npy") or name not in FIELDS or name in fields:
                raise fail(
                    f"member {info.filename[:60]!r}: expected one .npy member per field ({', '.join(FIELDS)})"
                )
            if info.flag_bits & 0x1:
                raise fail(f"member {info.filename}: encrypted: expected a plain .npz")
            if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                raise fail(
                    f"member {info.filename}: compression method {info.compress_type}: expected stored or deflated"
                )
            if info.file_size > cap:
                raise fail(
                    f"member {info.filename} declares {info.file_size} bytes: expected at most {cap} "
                    "(the largest episode ingest.max_episode_steps allows)"
                )
            try:
                with archive.open(info) as member:
                    raw = member.read(cap + 1)
                if len(raw) > cap:
                    raise fail(f"member {info.filename} holds more than its declared size")
                _check_npy_header(raw, info.filename, fail)
                fields[name] = np.load(io.BytesIO(raw), allow_pickle=False)
            except (*ZIP_ERRORS, RuntimeError, MemoryError) as exc:
                raise fail(f"member {info.filename}: not readable .npy data ({str(exc)[:80]})") from None
            if not isinstance(fields[name], np.ndarray):
                raise fail(f"member {info.filename}: expected one array, not an archive")
    return fields


def _check_npy_header(raw: bytes, member: str, fail: Any) -> None:
    """The .npy header's shape must fit the bytes that follow it (numpy would allocate the
    declared shape first)."""
    stream = io.BytesIO(raw)
    version = np.lib.format.read_magic(stream)
    read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, _, dtype = read(stream)
    needed = math.prod(shape) * dtype.itemsize
    if needed > len(raw) - stream.tell():
        raise fail(
            f"member {member}: not readable .npy data (its header declares shape {shape[:3]} but it holds {len(raw)} bytes)"
        )


def _check_ranges(
    observations: np.ndarray, base_poses: np.ndarray | None, layout: EpisodeLayout, fail: Any
) -> None:
    """Physical ranges (docs/episode-format.md): a value outside is a unit or sign error."""
    if layout.observation_low:
        low, high = np.asarray(layout.observation_low), np.asarray(layout.observation_high)
        outside = (observations < low) | (observations > high)
        if outside.any():
            step, column = (int(v) for v in np.argwhere(outside)[0])
            raise fail(
                f"observations[{step}] {layout.observation_names[column]} = {observations[step, column]:.4g}: "
                f"expected within [{low[column]:.4g}, {high[column]:.4g}] (docs/episode-format.md, ranges)"
            )
    if base_poses is not None:
        norms = np.linalg.norm(base_poses[:, 3:7].astype(np.float64), axis=1)
        if np.any(np.abs(norms - 1.0) > QUATERNION_SLACK):
            step = int(np.argmax(np.abs(norms - 1.0)))
            raise fail(
                f"base_poses[{step}] quaternion has norm {norms[step]:.4g}: expected a unit quaternion (x, y, z, w)"
            )
        if np.any(np.abs(base_poses[:, :3]) > MAX_POSITION_M):
            raise fail(f"base_poses hold a position beyond {MAX_POSITION_M:g} m: expected metres")


def _scalar(array: np.ndarray, name: str, kind: type, fail: Any) -> Any:
    if array.shape != () or array.dtype.kind not in {bool: "b", int: "iu", float: "fiu"}[kind]:
        expected = {bool: "true or false", int: "an integer", float: "a number"}[kind]
        raise fail(f"{name} = {array!r}: expected a single value, {expected}")
    return kind(array.item())


def _depth(value: Any) -> int:
    """How deeply JSON containers nest (iteratively: a bomb must not exhaust the stack)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, (dict, list)):
            deepest = max(deepest, depth)
            if depth <= MAX_METADATA_DEPTH:
                stack.extend(
                    (child, depth + 1) for child in (item.values() if isinstance(item, dict) else item)
                )
    return deepest


def _metadata(array: np.ndarray, layout: EpisodeLayout, fail: Any) -> dict[str, Any]:
    if array.shape != () or array.dtype.kind != "U":
        raise fail("metadata: expected a JSON object stored as one string")
    text = str(array.item())
    if len(text.encode()) > MAX_METADATA_BYTES:
        raise fail(f"metadata is {len(text.encode())} bytes: expected at most {MAX_METADATA_BYTES}")
    try:
        metadata = json.loads(text)
    except (json.JSONDecodeError, RecursionError, ValueError) as exc:
        raise fail(f"metadata is not valid JSON ({str(exc)[:80]})") from None
    if _depth(metadata) > MAX_METADATA_DEPTH:
        raise fail(f"metadata nests deeper than {MAX_METADATA_DEPTH} levels: expected a flat JSON object")
    if not isinstance(metadata, dict):
        raise fail("metadata: expected a JSON object")
    robot = metadata.get("robot")
    if robot != layout.robot:
        raise fail(f"metadata.robot = {robot!r}: expected {layout.robot!r} (this project's robot)")
    design_id = metadata.get("design_id")
    if design_id is not None and (
        not isinstance(design_id, int) or isinstance(design_id, bool) or not 1 <= design_id <= MAX_DESIGN_ID
    ):
        raise fail(f"metadata.design_id = {str(design_id)[:24]}: expected a design id such as 7")
    design = metadata.get("design")
    if design is not None and (
        not isinstance(design, dict)
        or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) < 1e6 and math.isfinite(v)
            for v in design.values()
        )
    ):
        raise fail("metadata.design: expected an object of parameter names to values in SI units")
    purpose = metadata.get("purpose", "train")
    if purpose not in PURPOSES:
        raise fail(
            f"metadata.purpose = {str(purpose)[:24]!r}: expected 'train' or 'eval' (a deterministic evaluation)"
        )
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
