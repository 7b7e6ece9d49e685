"""`coadapt-lab episode from-csv`: a trial a lab logged with its own system (a plain CSV of time,
joint positions, the targets sent and the base pose from motion capture) turned into an episode
file on the project's control rate, which ingest-episodes then takes like any other.

Rows are samples at the lab's own times (any rate, increasing). Each control step's observation
is interpolated at the step's time, the target in effect then is held, and base observations the
CSV does not give are computed from the base poses (docs/episode-csv.md).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from coadapt_lab.episodes.episode import Episode
from coadapt_lab.episodes.resample import held, interpolate, interpolate_poses, step_times
from coadapt_lab.errors import InvalidEpisode
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.rotations import quat_to_matrix
from coadapt_lab.robots.tasks import Task, pitch_angles

POSE_COLUMNS = tuple(f"base/{k}" for k in ("x", "y", "z", "qx", "qy", "qz", "qw"))


def read_csv_columns(path: Path) -> dict[str, np.ndarray]:
    """Column name -> float64 values; a missing file, an empty one, a short row or a value that
    is not a finite number is one error naming the file, the row and the column."""
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidEpisode(f"{path}: cannot read ({getattr(exc, 'strerror', None) or exc})") from None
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
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise InvalidEpisode(
                    f"{path}:{number}: {header[column]} = {text!r}: expected a finite number"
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
    path: Path, model: RobotModel, control_hz: float, task: Task, terminated: bool = False
) -> Episode:
    """The CSV's trial on the `control_hz` step grid of the robot `model` (its design as built)."""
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


def csv_metadata(
    robot: str, design_id: int, path: Path, purpose: str = "train", stop_reason: str | None = None
) -> dict[str, Any]:
    """The episode file's metadata: where it came from, its purpose and, for a trial stopped early
    (a safety stop, by hand), why: as the adapter's own trials record it."""
    metadata = {"robot": robot, "design_id": design_id, "adapter": f"csv ({path.name})", "purpose": purpose}
    if stop_reason is not None:
        metadata |= {"interrupted": True, "stop_reason": stop_reason}
    return metadata
