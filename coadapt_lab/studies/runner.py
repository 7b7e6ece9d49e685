"""`study run`: every unfinished member of a study as one Ray task (docs/studies.md).

Ray core tasks rather than Ray Tune trials: a member is a whole co-adaptation with its own
persistence (the project), no hyperparameters are searched and no trial is stopped early, so
Tune's experiment state, checkpoints and working-directory changes would duplicate what the
project already does. A task per member, with the CPUs it is given, is the whole scheduler.

In the worker a member opens its project (absolute path: the folder must be on storage every
node sees), takes its writer lock, sizes torch's threads to its CPUs and runs the main job;
PyBullet's client is created there. A member that fails is logged in its own project with its
error, reported by name, and the others go on. Killed at any point, running the study again
continues each member where its project stands.
"""

from __future__ import annotations

import json
import socket
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coadapt_lab.errors import LabError
from coadapt_lab.ray_session import ray_session
from coadapt_lab.studies.study import RUN_EVENT, Study, member_status

POLL_S = 30.0  # how often the driver reports the members' progress while it waits


def run_member(path: str, n_designs: int, cpus: int, record: bool) -> dict[str, Any]:
    """In a Ray worker: one member's co-adaptation until `n_designs` designs are done."""
    import torch

    from coadapt_lab.project.directory import open_project
    from coadapt_lab.trials.main_job import run_coadaptation

    torch.set_num_threads(cpus)
    started = time.monotonic()
    with open_project(Path(path)) as project, project.lock():
        store = project.store
        store.log_event(RUN_EVENT, f"started on {socket.gethostname()} with {cpus} CPU(s)", {})
        try:
            report = run_coadaptation(project, None, n_designs, record=record)
        except Exception as exc:
            message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            if not isinstance(exc, LabError):
                message = f"{type(exc).__name__}: {message}"
            store.log_event(
                RUN_EVENT, f"failed: {message}", {"error": message, "traceback": traceback.format_exc()}
            )
            raise LabError(message) from None
        store.log_event(
            RUN_EVENT,
            f"{len(report.designs_done)} designs done",
            {"episodes_run": report.episodes_run, "seconds": round(time.monotonic() - started, 1)},
        )
    return {"designs_done": len(report.designs_done), "episodes_run": report.episodes_run}


@dataclass
class StudyRunReport:
    finished: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (member, its error)
    already_done: list[str] = field(default_factory=list)


def run_study(
    study: Study,
    address: str | None = None,
    cpus_per_member: int = 1,
    record: bool = False,
    say: Callable[[str], None] = lambda message: None,
) -> StudyRunReport:
    """Every member not yet done, in parallel on Ray (a local one unless `address`)."""
    report = StudyRunReport()
    todo = []
    for member in study.members:
        status = member_status(study, member)
        if status["state"] == "done":
            report.already_done.append(member.name)
        elif status["state"] == "running":
            raise LabError(
                f"{member.name} is running already (its project is locked by another process): "
                "one `study run` at a time"
            )
        else:
            todo.append(member)
    if not todo:
        return report
    with ray_session(address) as ray:
        task = ray.remote(num_cpus=cpus_per_member, max_retries=0)(run_member)
        pending = {
            task.remote(str(member.path), study.designs, cpus_per_member, record): member for member in todo
        }
        say(f"{len(pending)} members on Ray ({json.dumps(ray.cluster_resources().get('CPU', 0))} CPUs)")
        shown: dict[str, str] = {}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
            if not ready:
                _say_progress(study, list(pending.values()), shown, say)
                continue
            member = pending.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayError as exc:
                message = _error_line(exc)
                report.failed.append((member.name, message))
                say(f"{member.name} failed: {message}")
                continue
            report.finished.append(member.name)
            say(
                f"{member.name} done: {result['designs_done']} designs, {result['episodes_run']} episodes run now"
            )
    return report


def _error_line(exc: Exception) -> str:
    """The member's own error where Ray carried it over, else Ray's first line."""
    cause = getattr(exc, "cause", None)
    if cause is not None and str(cause):
        return str(cause).splitlines()[0]
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def _say_progress(
    study: Study, members: list[Any], shown: dict[str, str], say: Callable[[str], None]
) -> None:
    for member in members:
        status = member_status(study, member)
        line = (
            f"{member.name}: {status['designs_done']}/{study.designs} designs, {status['episodes']} episodes"
        )
        if shown.get(member.name) != line:
            shown[member.name] = line
            say(line)
