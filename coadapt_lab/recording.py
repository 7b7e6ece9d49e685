"""Rerun recordings of every trial and every proposal. Every `rr.*` call of the tool is here
(rerun-sdk 0.41: `set_time`, `Scalars`, `send_columns`, `rerun.chunk.RrdReader`).

- recordings/design-NNNN/episode-MMMM.rrd: the design's link meshes, per-step link transforms
  (forward kinematics of the measured joint positions and base pose, the same code for the
  simulation and the robot), the base trajectory, per-step scalars (reward, return, each joint's
  target and measured position) and the design as a text document, on the timelines `step` and
  `time` (seconds).
- recordings/proposals.rrd: rebuilt from the store after every proposal: each proposal's
  optimiser history, its design and alternatives, and the tested designs' best returns.

Files are written under a temporary name and renamed, so a viewer never opens half a file; a
failure to record is a warning, never a lost episode.
"""

from __future__ import annotations

import logging
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from coadapt_lab.episodes import Episode
from coadapt_lab.errors import LabError
from coadapt_lab.robot import RobotModel
from coadapt_lab.robot_meshes import link_meshes
from coadapt_lab.store import design_label, episode_label

log = logging.getLogger("coadapt_lab")
PROPOSALS_NAME = "proposals.rrd"


def application_id(project_root: Path) -> str:
    """One application id per project, so the viewer groups its recordings."""
    return "coadapt-lab-" + re.sub(r"[^A-Za-z0-9_-]", "-", project_root.name)


def episode_path(recordings_dir: Path, design_id: int, episode_id: int) -> Path:
    return recordings_dir / design_label(design_id) / f"{episode_label(episode_id)}.rrd"


def entity(link_name: str) -> str:
    return "world/robot/" + link_name.replace("/", "-")


class _Writer:
    """A recording stream saved to a temporary file, renamed into place on success."""

    def __init__(self, path: Path, app_id: str, recording_id: str):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        self.stream = rr.RecordingStream(app_id, recording_id=recording_id, send_properties=False)
        self.stream.save(str(self.tmp))

    def __enter__(self) -> rr.RecordingStream:
        return self.stream

    def __exit__(self, kind: object, *exc: object) -> None:
        self.stream.flush()
        self.stream.disconnect()
        if kind is None:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)


def record_episode(project: Any, episode_id: int, design_id: int, episode: Episode) -> Path | None:
    """Log one stored episode; returns its file, or None (with a warning) if that failed."""
    path = episode_path(project.recordings_dir, design_id, episode_id)
    try:
        row = project.store.design(design_id)
        design = project.design_space.from_mapping(row.effective_params)
        model = RobotModel(design, project.config.project.robot)
        with _Writer(
            path, application_id(project.root), f"{design_label(design_id)}/{episode_label(episode_id)}"
        ) as rec:
            _log_episode(rec, model, design, episode)
        return path
    except Exception as exc:  # a recording must never cost an episode
        log.warning("could not record %s to %s: %s", episode_label(episode_id), path, exc)
        return None


def recording_on(project: Any, requested: bool) -> bool:
    """Recording is on unless coadapt.toml (`recording.enabled`) or the command (`--no-record`)
    turns it off."""
    return requested and project.config.recording.enabled


def episode_recorder(project: Any, requested: bool) -> Any:
    """The ingest hook that records each stored episode, or None when recording is off."""
    if not recording_on(project, requested):
        return None

    def record(episode_id: int, design_id: int, episode: Episode) -> None:
        record_episode(project, episode_id, design_id, episode)

    return record


def _log_episode(rec: rr.RecordingStream, model: RobotModel, design: Any, episode: Episode) -> None:
    n = episode.n_steps
    rate = float(episode.metadata.get("control_hz", 20.0))
    steps = np.arange(n + 1)
    times = rr.TimeColumn("time", duration=steps / rate)
    indexes = [rr.TimeColumn("step", sequence=steps), times]
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    table = "\n".join(f"| {name} | {shown} |" for name, shown in design.display())
    rec.log(
        "design",
        rr.TextDocument(f"| parameter | value |\n| --- | --- |\n{table}", media_type="text/markdown"),
        static=True,
    )
    for name, mesh in link_meshes(model).items():
        rec.log(
            entity(name),
            rr.Mesh3D(
                vertex_positions=mesh.vertices,
                triangle_indices=mesh.faces,
                vertex_normals=mesh.vertex_normals,
            ),
            static=True,
        )
    joints = episode.observations[:, : model.n_joints].astype(np.float64)
    poses = episode.base_poses if episode.base_poses is not None else _standing_poses(model, n)
    frames = [model.forward_kinematics(q, pose) for q, pose in zip(joints, poses.astype(np.float64))]
    for link in model.links:
        matrices = np.stack([f[link.name] for f in frames])
        rec.send_columns(
            entity(link.name),
            indexes=indexes,
            columns=rr.Transform3D.columns(translation=matrices[:, :3, 3], mat3x3=matrices[:, :3, :3]),
        )
    rec.log("world/base_trajectory", rr.LineStrips3D([poses[:, :3]]), static=True)
    step_indexes = [
        rr.TimeColumn("step", sequence=steps[1:]),
        rr.TimeColumn("time", duration=steps[1:] / rate),
    ]
    rewards = episode.rewards.astype(np.float64)
    rec.send_columns("reward", indexes=step_indexes, columns=rr.Scalars.columns(scalars=rewards))
    rec.send_columns("return", indexes=step_indexes, columns=rr.Scalars.columns(scalars=np.cumsum(rewards)))
    targets = model.action_to_positions(episode.actions.astype(np.float64))
    for j, name in enumerate(model.joint_names):
        rec.send_columns(
            f"joints/{name}/target", indexes=step_indexes, columns=rr.Scalars.columns(scalars=targets[:, j])
        )
        rec.send_columns(
            f"joints/{name}/position", indexes=indexes, columns=rr.Scalars.columns(scalars=joints[:, j])
        )


def _standing_poses(model: RobotModel, n: int) -> np.ndarray:
    """Without base poses (a file with rewards only), the chassis is drawn where it stands."""
    poses = np.zeros((n + 1, 7))
    poses[:, 2] = model.standing_height()
    poses[:, 6] = 1.0
    return poses


def record_proposals(project: Any) -> Path | None:
    """Rebuild recordings/proposals.rrd from the store (every design and its proposer details)."""
    path = project.recordings_dir / PROPOSALS_NAME
    try:
        designs = project.store.designs()
        counts = project.store.counts()
        with _Writer(path, application_id(project.root), "proposals") as rec:
            for row in designs:
                rec.set_time("design", sequence=row.id)
                for name, value in row.params.items():
                    rec.log(f"designs/params/{name}", rr.Scalars(value))
                best = counts.get(row.id, (0, 0, None))[2]
                if best is not None:
                    rec.log("designs/best_return", rr.Scalars(best))
                if row.predicted_objective is not None:
                    rec.log("designs/predicted_objective", rr.Scalars(row.predicted_objective))
                details = row.proposer
                history = details.get("history") or []
                if history:
                    rec.send_columns(
                        f"proposals/{row.label}/best_value",
                        indexes=[rr.TimeColumn("iteration", sequence=np.arange(1, len(history) + 1))],
                        columns=rr.Scalars.columns(scalars=np.asarray(history, dtype=np.float64)),
                    )
                lines = [
                    f"{row.label}: {row.origin} ({details.get('strategy', row.origin)}), status {row.status}"
                ]
                lines += [f"  {k} = {v:.4f}" for k, v in row.params.items()]
                for i, alternative in enumerate(details.get("alternatives", []), start=1):
                    lines.append(f"  alternative {i}: predicted {alternative['predicted_objective']:.4f}")
                rec.log(f"proposals/{row.label}/summary", rr.TextDocument("\n".join(lines)))
        return path
    except Exception as exc:
        log.warning("could not record the proposals to %s: %s", path, exc)
        return None


# reading back ---------------------------------------------------------------------------------
def read_recording(path: Path) -> dict[str, list[Any]]:
    """entity path -> its chunks' record batches, for tests and `view` (raises LabError)."""
    from rerun.chunk import RrdReader

    if not path.is_file():
        raise LabError(f"{path}: recording not found")
    try:
        store = RrdReader(str(path)).stream().collect()
        found: dict[str, list[Any]] = {}
        for chunk in store.stream():
            found.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
        return found
    except Exception as exc:
        raise LabError(f"{path}: not a readable rerun recording ({exc})") from None


def recordings_to_view(
    project: Any, design_id: int | None, episode_id: int | None, proposals: bool
) -> list[Path]:
    """The files `view` opens: one episode, a design's episodes, the proposals, or by default
    the proposals and the newest design's episodes. Each is checked to load (LabError if not)."""
    store, folder = project.store, project.recordings_dir
    files: list[Path] = []
    if episode_id is not None:
        episode_design, _ = store.episode_with_design(episode_id)
        files.append(episode_path(folder, episode_design, episode_id))
    if design_id is not None:
        store.design(design_id)
        found = sorted((folder / design_label(design_id)).glob("episode-*.rrd"))
        if not found:
            raise LabError(f"{design_label(design_id)} has no recordings in {folder}")
        files.extend(found)
    if proposals:
        files.append(folder / PROPOSALS_NAME)
    if not files:
        designs = sorted(folder.glob("design-*"))
        if (folder / PROPOSALS_NAME).is_file():
            files.append(folder / PROPOSALS_NAME)
        if designs:
            files.extend(sorted(designs[-1].glob("episode-*.rrd")))
        if not files:
            raise LabError(f"no recordings in {folder} yet: ingest episodes first")
    for path in files:
        read_recording(path)
    return files


def viewer_command(files: list[Path]) -> list[str]:
    """The rerun viewer of the installed rerun-sdk, opening `files`."""
    import shutil
    import sys

    beside_python = Path(sys.executable).with_name("rerun")
    viewer = str(beside_python) if beside_python.exists() else (shutil.which("rerun") or "rerun")
    return [viewer, *map(str, files)]
