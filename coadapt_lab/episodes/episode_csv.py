"""`coadapt-lab episode from-csv`: a trial a lab logged with its own system (a plain CSV of time,
joint positions, the targets sent and the base pose from motion capture) turned into an episode
file on the project's control rate, which ingest-episodes then takes like any other.

Rows are samples at the lab's own times (any rate, increasing). Each control step's observation
is interpolated at the step's time, the target in effect then is held, and base observations the
CSV does not give are computed from the base poses (docs/episode-csv.md).
"""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from coadapt_lab.episodes.episode import Episode
from coadapt_lab.episodes.episode_file import (
    QUATERNION_SLACK,
    EpisodeLayout,
    read_episode_file,
    write_episode_file,
)
from coadapt_lab.episodes.resample import held, interpolate, interpolate_poses, step_times
from coadapt_lab.errors import InvalidEpisode
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.rotations import quat_to_matrix
from coadapt_lab.robots.tasks import Task, pitch_angles

POSE_COLUMNS = tuple(f"base/{k}" for k in ("x", "y", "z", "qx", "qy", "qz", "qw"))
# a decimal number as loggers write it: no underscores (float() takes 1_0 as 10), no nan or inf
NUMBER = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*")
MAX_FIELD_CHARS = 64  # a number is never longer; csv's own limit would be a traceback at 131,072
MAX_ABS_VALUE = 1e9  # s, m, rad: beyond it a float64 time loses the control period's precision
TARGET_SLACK_RAD = 0.5  # a target this far outside a joint's limits is a unit or sign error


def _number(text: str) -> float | None:
    """The cell's value, or None unless it is a plain decimal number within +-MAX_ABS_VALUE."""
    if len(text) > MAX_FIELD_CHARS or NUMBER.fullmatch(text) is None:
        return None
    value = float(text)
    return value if abs(value) <= MAX_ABS_VALUE else None


def read_csv_columns(path: Path) -> dict[str, np.ndarray]:
    """Column name -> float64 values; a missing file, an empty one, a short row or a value that
    is not a finite number is one error naming the file, the row and the column."""
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            reader = csv.reader(handle)
            rows = list(reader)
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidEpisode(f"{path}: cannot read ({getattr(exc, 'strerror', None) or exc})") from None
    except csv.Error as exc:
        raise InvalidEpisode(f"{path}:{reader.line_num}: not a CSV row ({exc})") from None
    if len(rows) < 3:
        raise InvalidEpisode(f"{path}: expected a header row and at least two samples")
    header = [name.strip() for name in rows[0]]
    if len(set(header)) != len(header):
        raise InvalidEpisode(f"{path}: the header names a column twice")
    values = np.empty((len(rows) - 1, len(header)))
    for number, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InvalidEpisode(
                f"{path}:{number}: {len(row)} values: expected {len(header)}, one per column"
            )
        for column, text in enumerate(row):
            value = _number(text)
            if value is None:
                shown = text if len(text) <= 24 else f"{text[:24]}..."
                raise InvalidEpisode(
                    f"{path}:{number}: {header[column]} = {shown!r}: expected a finite number "
                    f"within +-{MAX_ABS_VALUE:g}"
                )
            values[number - 2, column] = value
    return {name: values[:, i] for i, name in enumerate(header)}


def base_observations(poses: np.ndarray, control_hz: float, names: tuple[str, ...]) -> np.ndarray:
    """(T+1, len(names)) base observations (docs/conventions.md) from base poses on the step
    grid: velocities by central differences, yaw from the first pose's heading."""
    rotations = np.stack([quat_to_matrix(q) for q in poses[:, 3:7]])
    world = np.gradient(poses[:, :3], 1.0 / control_hz, axis=0)
    body = np.einsum("tji,tj->ti", rotations, world)  # R^T v
    roll = np.arctan2(rotations[:, 2, 1], rotations[:, 2, 2])
    pitch = np.arcsin(np.clip(-rotations[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(rotations[:, 1, 0], rotations[:, 0, 0])
    yaw = (yaw - yaw[0] + np.pi) % (2 * np.pi) - np.pi
    planar_pitch = np.unwrap(pitch_angles(poses[:, 3:7]))
    values = {
        "vx": body[:, 0], "vy": body[:, 1], "vz": body[:, 2], "roll": roll, "pitch": pitch, "yaw": yaw,
        "height": poses[:, 2], "forward_speed": world[:, 0], "vertical_speed": world[:, 2],
        "pitch_rate": np.gradient(planar_pitch, 1.0 / control_hz),
    }  # fmt: skip
    return np.stack([values[name] for name in names], axis=1)


def episode_from_csv(
    path: Path,
    model: RobotModel,
    control_hz: float,
    task: Task,
    terminated: bool = False,
    max_steps: int = 100_000,
) -> Episode:
    """The CSV's trial on the `control_hz` step grid of the robot `model` (its design as built),
    of at most `max_steps` steps (ingest.max_episode_steps)."""
    if model.description.control != "position":
        raise InvalidEpisode(
            f"{path}: {model.robot} is torque-controlled (a simulated task): a CSV trial gives "
            "joint position targets, which its actions are not"
        )
    columns = read_csv_columns(path)
    names = model.joint_names
    needed = ["time", *POSE_COLUMNS, *(f"{j}/position" for j in names), *(f"{j}/target" for j in names)]
    missing = [name for name in needed if name not in columns]
    if missing:
        raise InvalidEpisode(
            f"{path}: column {missing[0]!r} is missing (docs/episode-csv.md lists the columns)"
        )
    times = columns["time"]
    if np.any(np.diff(times) <= 0):
        row = int(np.argmax(np.diff(times) <= 0)) + 3
        raise InvalidEpisode(f"{path}:{row}: time = {times[row - 2]:g}: expected times that increase")
    span_steps = (times[-1] - times[0]) * control_hz
    if span_steps > max_steps:
        raise InvalidEpisode(
            f"{path}: the samples span {times[-1] - times[0]:g} s, {span_steps:.0f} steps at {control_hz:g} Hz: "
            f"expected at most {max_steps} (ingest.max_episode_steps)"
        )
    norms = np.linalg.norm(np.stack([columns[c] for c in POSE_COLUMNS[3:]], axis=1), axis=1)
    off = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_SLACK)
    if len(off):
        raise InvalidEpisode(
            f"{path}:{off[0] + 2}: base/qx..qw has norm {norms[off[0]]:.4g}: expected a unit quaternion "
            f"(within {QUATERNION_SLACK:g})"
        )
    for j, name in enumerate(names):
        target = columns[f"{name}/target"]
        low, high = model.lower_limits[j] - TARGET_SLACK_RAD, model.upper_limits[j] + TARGET_SLACK_RAD
        outside = np.flatnonzero((target < low) | (target > high))
        if len(outside):
            raise InvalidEpisode(
                f"{path}:{outside[0] + 2}: {name}/target = {target[outside[0]]:g}: expected within the "
                f"joint's limits [{model.lower_limits[j]:.3f}, {model.upper_limits[j]:.3f}] rad (a unit or sign error?)"
            )
    at = step_times(times, control_hz)
    if len(at) < 2:
        raise InvalidEpisode(f"{path}: the samples span less than one step at {control_hz:g} Hz")
    positions = interpolate(times, np.stack([columns[f"{j}/position"] for j in names], axis=1), at)
    if all(f"{j}/velocity" in columns for j in names):
        velocities = interpolate(times, np.stack([columns[f"{j}/velocity"] for j in names], axis=1), at)
    else:  # from the positions, as a lab without velocity logging would
        velocities = np.gradient(positions, 1.0 / control_hz, axis=0)
    poses = interpolate_poses(times, np.stack([columns[c] for c in POSE_COLUMNS], axis=1), at)
    base_names = model.description.observation_base
    base = base_observations(poses, control_hz, base_names)
    for i, name in enumerate(base_names):  # what the lab measured itself wins over a difference
        if f"base/{name}" in columns:
            base[:, i] = np.interp(at, times, columns[f"base/{name}"])
    targets = held(times, np.stack([columns[f"{j}/target"] for j in names], axis=1), at[:-1])
    return Episode(
        observations=np.hstack([positions, velocities, base]).astype(np.float32),
        actions=np.asarray([model.positions_to_action(t) for t in targets], dtype=np.float32),
        rewards=task.rewards(poses, control_hz),
        terminated=terminated,
        truncated=not terminated,
        base_poses=poses.astype(np.float32),
        source=f"csv:{path.name}",
    )


def write_checked(
    csv_path: Path, out: Path, episode: Episode, metadata: dict[str, Any], layout: EpisodeLayout, task: Task
) -> None:
    """Write the episode file only once it passes the importer's own rules (read back from a
    hidden sibling, then renamed into place): what from-csv writes, ingest-episodes takes."""
    staging = out.with_name(f".{out.name}.checking")
    write_episode_file(staging, episode, metadata, layout.control_hz, with_rewards=False)
    try:
        read_episode_file(staging, layout, task)
    except InvalidEpisode as exc:
        staging.unlink(missing_ok=True)
        reason = str(exc).removeprefix(f"{staging}: ")
        raise InvalidEpisode(
            f"{csv_path}: the episode it gives would be refused by ingest-episodes: {reason}"
        ) from None
    except BaseException:
        staging.unlink(missing_ok=True)
        raise
    os.replace(staging, out)


def csv_metadata(
    robot: str, design_id: int, path: Path, purpose: str = "train", stop_reason: str | None = None
) -> dict[str, Any]:
    """The episode file's metadata: where it came from, its purpose and, for a trial stopped early
    (a safety stop, by hand), why: as the adapter's own trials record it."""
    metadata = {"robot": robot, "design_id": design_id, "adapter": f"csv ({path.name})", "purpose": purpose}
    if stop_reason is not None:
        metadata |= {"interrupted": True, "stop_reason": stop_reason}
    return metadata
