"""A simulated study (docs/studies.md): the strategies x seeds of one robot, each member an
ordinary project (DIR/q-seed0/, DIR/sim-seed1/, ...) that every other command opens, and
DIR/study.toml saying what the study is. Running one is study_runner.py; its figures are
study_report.py.

A member persists every step as any project does, so a study is resumed by running it again.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coadapt_lab.errors import LabError
from coadapt_lab.files import atomic_write_bytes, staged_directory
from coadapt_lab.project.config import make_config, with_settings
from coadapt_lab.project.directory import Project, init_project, is_project
from coadapt_lab.propose.schedule import finished_designs
from coadapt_lab.resources import parse_toml
from coadapt_lab.robots.description import robot_description

STUDY_FILE = "study.toml"
STRATEGIES = ("q", "sim", "random")
RUN_EVENT = "study run"  # a member's runs and failures, in its own project log


@dataclass(frozen=True)
class Member:
    path: Path
    strategy: str
    seed: int

    @property
    def name(self) -> str:
        return self.path.name


@dataclass(frozen=True)
class Study:
    root: Path
    robot: str
    strategies: tuple[str, ...]
    seeds: tuple[int, ...]
    preset: str
    designs: int  # each member runs until this many designs have their episodes
    settings: dict[str, str] = field(default_factory=dict)  # every member's coadapt.toml changes

    @property
    def members(self) -> list[Member]:
        return [
            Member(self.root / f"{strategy}-seed{seed}", strategy, seed)
            for strategy in self.strategies
            for seed in self.seeds
        ]

    def member(self, name: str) -> Member:
        for member in self.members:
            if member.name == name:
                return member
        raise LabError(
            f"{self.root}: no member {name!r}: expected one of {', '.join(m.name for m in self.members)}"
        )

    def to_toml(self) -> str:
        lines = [
            "# coadapt-lab study (written by `coadapt-lab study init`; docs/studies.md)",
            "[study]",
            f"robot = {json.dumps(self.robot)}",
            f"strategies = {json.dumps(list(self.strategies))}",
            f"seeds = {json.dumps(list(self.seeds))}",
            f"preset = {json.dumps(self.preset)}",
            f"designs = {self.designs}",
            "",
            "[settings]  # SECTION.KEY = VALUE in every member's coadapt.toml",
            *(f"{json.dumps(k)} = {json.dumps(v)}" for k, v in self.settings.items()),
            "",
        ]
        return "\n".join(lines)


def parse_list(text: str, what: str, kind: type = str) -> tuple[Any, ...]:
    """'q,sim,random' -> ('q', 'sim', 'random'); one LabError for a bad item or a repeat."""
    items = tuple(item.strip() for item in text.split(",") if item.strip())
    try:
        values = tuple(kind(item) for item in items)
    except ValueError:
        raise LabError(f"--{what} {text!r}: expected a comma-separated list of {kind.__name__}s") from None
    if not values or len(set(values)) != len(values):
        raise LabError(f"--{what} {text!r}: expected a comma-separated list without repeats")
    return values


def init_study(
    root: Path,
    robot: str,
    strategies: tuple[str, ...],
    seeds: tuple[int, ...],
    preset: str,
    designs: int,
    settings: dict[str, str] | None = None,
) -> Study:
    """Write the study folder and its members, all or nothing (built aside, renamed into place)."""
    root = root.resolve()
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise LabError(f"{root} exists and is not an empty directory")
    unknown = [s for s in strategies if s not in STRATEGIES]
    if unknown:
        raise LabError(f"unknown strategy {unknown[0]!r}: expected some of {', '.join(STRATEGIES)}")
    if any(seed < 0 for seed in seeds):
        raise LabError(f"--seeds {','.join(map(str, seeds))}: expected seeds of 0 or more")
    robot_description(robot)  # an unknown robot: its one line, before anything is written
    settings = dict(settings or {})
    config = with_settings(make_config(robot, 0, preset), settings)
    if designs <= config.schedule.n_initial_designs:
        raise LabError(
            f"--designs {designs} ends within the {config.schedule.n_initial_designs} initial designs, "
            f"which every strategy shares: expected more than {config.schedule.n_initial_designs}"
        )
    study = Study(root, robot, strategies, seeds, preset, designs, settings)
    with staged_directory(root) as staging:
        for member in study.members:
            member_settings = {**settings, "proposal.strategy": json.dumps(member.strategy)}
            init_project(staging / member.name, robot, member.seed, preset, member_settings).close()
        atomic_write_bytes(staging / STUDY_FILE, study.to_toml().encode())
    return study


def open_study(root: Path) -> Study:
    root = root.resolve()
    path = root / STUDY_FILE
    if not path.is_file():
        raise LabError(f"{root} is not a study: no {STUDY_FILE} (create one with `coadapt-lab study init`)")
    try:
        raw = parse_toml(path.read_text(encoding="utf-8"), path)
        section = raw["study"]
        study = Study(
            root,
            str(section["robot"]),
            tuple(str(s) for s in section["strategies"]),
            tuple(int(s) for s in section["seeds"]),
            str(section["preset"]),
            int(section["designs"]),
            {str(k): str(v) for k, v in raw.get("settings", {}).items()},
        )
    except (OSError, UnicodeDecodeError, KeyError, TypeError, ValueError) as exc:
        what = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)
        raise LabError(f"{path}: {what}: expected the file `coadapt-lab study init` writes") from None
    missing = [m.name for m in study.members if not is_project(m.path)]
    if missing:
        raise LabError(f"{root}: member {missing[0]} is not a project: expected the folder `study init` made")
    return study


def member_status(study: Study, member: Member) -> dict[str, Any]:
    """One member at a glance: its state (done, running, failed, stopped, waiting), designs
    finished, episodes and simulated episodes, and the last failure of a run, if any."""
    with Project(member.path) as project:
        done = len(finished_designs(project))
        counts = project.store.counts()
        last_run = next((e for e in reversed(project.store.events()) if e["command"] == RUN_EVENT), None)
        failure = json.loads(last_run["data"]).get("error") if last_run else None
        if done >= study.designs:
            state = "done"
        elif project.locked_by() is not None:
            state = "running"
        elif failure:
            state = "failed"
        else:
            state = "stopped" if counts else "waiting"
        return {
            "member": member.name,
            "strategy": member.strategy,
            "seed": member.seed,
            "state": state,
            "designs_done": done,
            "designs": study.designs,
            "episodes": sum(n for n, _, _ in counts.values()),
            "error": failure if state == "failed" else None,
        }
