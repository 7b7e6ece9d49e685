"""Typed project configuration with the paper's defaults, stored as coadapt.toml in the project.

Each section is a frozen dataclass; the comment under a field gives its unit. `paper` is the
default preset (Luck et al. 2019 and its official code); `quick` shrinks every budget for demos
and tests.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from coadapt_lab.errors import ConfigError
from coadapt_lab.resources import parse_toml
from coadapt_lab.robots.description import robot_description
from coadapt_lab.robots.tasks import Task, WalkForward


@dataclass(frozen=True)
class ProjectSection:
    robot: str = "daisy"
    seed: int = 0
    preset: str = "paper"


@dataclass(frozen=True)
class SACConfig:
    n_hidden_layers: int = 3
    hidden_size: int = 200
    batch_size: int = 256
    lr: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005  # Polyak factor of the target networks
    alpha: float = 0.01  # entropy temperature (the start value when auto_alpha)
    # tune alpha towards the target entropy -|A| (the paper fixes 0.01: against this task's
    # rewards of ~0.1 per step, a fixed 0.01 pays more for noisy actions than walking does)
    auto_alpha: bool = True
    grad_clip: float = 1.0  # each gradient element is clamped to +-this (the official code)
    matmul_precision: str = "auto"  # auto (bf16 where the CPU has AMX) | float32 | bfloat16
    # the update as one torch.compile graph (learn/compiled.py): on | off | auto (timed once per
    # machine and network size, the answer cached in ~/.cache/coadapt-lab)
    compile: str = "auto"
    # what the networks see of an observation (learn/input_scaling.py): none | joint-ranges (each
    # joint's position over its range to [-1, 1], its speed x 0.1: the paper's code). Stored
    # episodes keep rad and rad/s either way
    observation_scaling: str = "none"
    # the networks' start and the actor's log-std (learn/networks.py): pytorch (nn.Linear's
    # initialisation, the log-std squashed into [-5, 2] by tanh, a new policy's spread 0.22 before
    # the tanh: a new Daisy policy stays near its stand pose) | rlkit (the paper's code's networks:
    # rlkit's initialisation, the log-std clamped to [-20, 2], spread 1). A project keeps it: its
    # checkpoints' log-std is read this way
    network_init: str = "pytorch"
    # the critic's target counts the next action's entropy (- alpha log pi(a'|s')), as the SAC
    # paper; rlkit's 2019 SACTrainer, which the paper's code runs (its policies' get_action takes
    # `deterministic`, as only that revision's do), leaves it out
    entropy_in_target: bool = True


OBSERVATION_SCALINGS = ("none", "joint-ranges")  # sac.observation_scaling's choices
NETWORK_INITS = ("pytorch", "rlkit")  # sac.network_init's choices


@dataclass(frozen=True)
class ScheduleConfig:
    n_initial_designs: int = 5  # the original plus four random designs
    episodes_initial_design: int = 300
    episodes_per_design: int = 100  # after the initial designs (the paper used 200 for Daisy)
    # One update per environment step, the official code's ratio (1000 + 250 updates for its
    # 1000-step episodes). The paper's 1000 + 250 for Daisy's 200-step episodes is five updates a
    # step: on the first few hundred transitions the actor chased the critic's errors and every
    # evaluation fell (docs/task.md)
    individual_updates_per_episode: int = 200
    population_updates_per_episode: int = 50
    population_policy_episodes: int = 3  # first episodes of a new design act with the pop. policy
    population_training_after_designs: int = 3  # pop. nets train once this many designs came
    # before the current one (the official code's design_counter > 3), so the first exploitation
    # after the five initial designs already has a trained population critic
    population_batch_fraction: float = 0.1  # share of an individual batch from the pop. buffer
    individual_buffer_capacity: int = 1_000_000  # transitions
    population_buffer_capacity: int = 10_000_000  # transitions
    eval_every: int = 10  # episodes between evaluations of the deterministic policy
    checkpoints_keep: int = 3  # newest checkpoints kept (plus one per finished design)


def episode_budget(origin: str, schedule: ScheduleConfig) -> int:
    """Training episodes a design of this origin gets (DESIGN.md §4)."""
    return schedule.episodes_initial_design if origin == "initial" else schedule.episodes_per_design


@dataclass(frozen=True)
class ProposalConfig:
    strategy: str = "q"  # q | sim | random
    optimizer: str = "pso"  # pso | cmaes
    exploration: str = "random"  # random | novelty
    n_start_states: int = 32  # start states averaged in the Q-objective (up to 256)
    pso_particles: int = 700
    pso_iterations: int = 250
    pso_c1: float = 0.5
    pso_c2: float = 0.3
    pso_w: float = 0.9
    sim_particles: int = 35
    sim_iterations: int = 30
    novelty_neighbours: int = 5
    min_episodes_to_exploit: int = 10
    length_resolution: float = 0.0  # m; 0 = continuous
    infeasible_distance: float = 0.05  # in the [-1, 1]-scaled design space
    support_check: bool = (
        True  # propose only designs that stand and hold a tripod (a static equilibrium: support.py)
    )
    min_clearance: float = 0.05  # m, least gap under the chassis standing (all legs; a gait group)


@dataclass(frozen=True)
class SimConfig:
    control_hz: float = 20.0  # Hz
    physics_hz: float = 240.0  # Hz
    solver_iterations: int = 8  # PyBullet constraint-solver iterations per physics step
    # lateral friction of the floor and of every link; PyBullet's contact takes their product
    floor_friction: float = 1.0  # rubber feet on a floor: 1.0 x 1.0
    link_friction: float = 1.0
    # how much of a contact's penetration the solver corrects per step (PyBullet's default 0.08;
    # PyBullet's locomotion scenes, which the paper's planar tasks ran in, set 0.9)
    contact_erp: float = 0.08
    episode_steps: int = 200  # control steps
    # Fixed-length episodes by default, as in the paper: a termination without a cost spares the
    # turn penalty of the remaining steps, and SAC learns to dive onto the chassis (docs/task.md)
    terminate_on_flip: bool = False
    terminate_on_chassis_contact: bool = False
    start_joint_noise: float = 0.05  # rad, uniform +- on every joint at reset
    start_drop_height: float = 0.02  # m, above the standing height
    start_yaw_noise: float = 0.1  # rad, uniform +-
    # control steps the body falls and settles at `settle_gravity` (m/s^2) before an episode, its
    # joints held by their motors at the start angles (the paper's Half-Cheetah: 200 at 0.5)
    settle_steps: int = 0
    settle_gravity: float = 0.5
    rate_limit_targets: bool = True  # each joint's target moves at no more than its top speed


@dataclass(frozen=True)
class IngestConfig:
    max_episode_steps: int = 100_000  # longest episode a file may hold
    as_built_tolerance_m: float = 0.01  # measured lengths may differ this much from the proposal
    as_built_tolerance_rad: float = 0.05  # likewise for angles


@dataclass(frozen=True)
class RecordingConfig:
    enabled: bool = True


@dataclass(frozen=True)
class Config:
    project: ProjectSection = field(default_factory=ProjectSection)
    sac: SACConfig = field(default_factory=SACConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    proposal: ProposalConfig = field(default_factory=ProposalConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    ingest: IngestConfig = field(default_factory=IngestConfig)
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    # reward and falls (coadapt_lab.robots.tasks): the robot description's task, as the project sets it
    task: Task = field(default_factory=WalkForward)
    # fabrication constraint: design parameter -> the only values the lab can build (SI units),
    # e.g. stock tube lengths; proposals are snapped to them
    allowed_values: dict[str, tuple[float, ...]] = field(default_factory=dict)
    provenance: dict[str, str] = field(default_factory=dict)  # how the project was made


PRESETS = ("paper", "quick", "study")

_QUICK_OVERRIDES: dict[str, dict[str, Any]] = {
    "schedule": dict(
        n_initial_designs=2,  # so a three-design demo reaches an exploitation
        population_training_after_designs=1,
        episodes_initial_design=10,
        episodes_per_design=8,
        individual_updates_per_episode=150,
        population_updates_per_episode=50,
        population_policy_episodes=2,
        eval_every=4,
    ),
    "proposal": dict(
        min_episodes_to_exploit=8, pso_particles=200, pso_iterations=50, sim_particles=6, sim_iterations=3
    ),
    "sim": dict(episode_steps=100),
    "sac": dict(compile="off"),  # a demo's few thousand updates do not repay a compile
}
# a member of a simulated study (docs/studies.md): 3 strategies x 2 seeds x 6 designs of Daisy
# in a few hours on two cores, with budgets large enough for the strategies to differ
_STUDY_OVERRIDES: dict[str, dict[str, Any]] = {
    "schedule": dict(
        n_initial_designs=2,
        population_training_after_designs=1,
        episodes_initial_design=30,
        episodes_per_design=20,
        individual_updates_per_episode=100,
        population_updates_per_episode=50,
        population_policy_episodes=3,
        eval_every=5,
    ),
    "proposal": dict(
        min_episodes_to_exploit=20, pso_particles=300, pso_iterations=60, sim_particles=16, sim_iterations=8
    ),
    "sim": dict(episode_steps=100),
}
PRESET_OVERRIDES = {"paper": {}, "quick": _QUICK_OVERRIDES, "study": _STUDY_OVERRIDES}


def make_config(robot: str, seed: int, preset: str) -> Config:
    """The configuration `init` writes: the paper's defaults with the robot's own (its task and
    its description's [defaults]), shrunk by the `quick` preset."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}: expected one of {', '.join(PRESETS)}")
    description = robot_description(robot)
    config = Config(project=ProjectSection(robot=robot, seed=seed, preset=preset), task=description.task)
    defaults = description.defaults
    sections = _section_types()
    for name, values in defaults.sections.items():
        if name not in sections or name in ("project", "task"):
            raise ConfigError(
                f"{defaults.path}: [defaults.{name}]: expected a coadapt.toml section other than "
                f"project and task ({', '.join(n for n in sections if n not in ('project', 'task'))})"
            )
        section = getattr(config, name)
        config = replace(
            config,
            **{
                name: replace(
                    section, **_typed(section, values, f"defaults.{name}", lambda _: f"{defaults.path}: ")
                )
            },
        )
    for section, values in PRESET_OVERRIDES[preset].items():
        config = replace(config, **{section: replace(getattr(config, section), **values)})
    return config


def with_settings(config: Config, settings: dict[str, str], origin: str = "--set") -> Config:
    """`config` with SECTION.KEY = VALUE settings (VALUE as TOML: 3, 0.5, true, "pso"), each
    checked as coadapt.toml is; a wrong one is a ConfigError naming it."""
    sections = {n for n in _section_types() if n != "project"}
    for name, text in settings.items():
        section_name, _, key = name.partition(".")
        if section_name not in sections or not key:
            raise ConfigError(
                f"{origin} {name}={text}: expected SECTION.KEY with SECTION one of {', '.join(sorted(sections))}"
            )
        try:
            value = parse_toml(f"v = {text}", f"{origin} {name}")["v"]
        except ConfigError:
            value = text  # a bare word: a string
        section = getattr(config, section_name)
        where = f"{origin} {name}={text}: "
        typed = _typed(section, {key: value}, section_name, lambda _, where=where: where)
        config = replace(config, **{section_name: replace(section, **typed)})
    try:
        _check_values(config, Path(origin), to_toml(config))
    except ConfigError as exc:
        raise ConfigError(re.sub(rf"^{re.escape(origin)}:\d+: ", f"{origin}: ", str(exc))) from None
    return config


def _typed(section: Any, values: dict[str, Any], label: str, where: Callable[[str], str]) -> dict[str, Any]:
    """`values` for the dataclass `section` (named `label` in messages), each checked against its
    field's type; a wrong key or value is a ConfigError starting with `where(key)` (file, line)."""
    known = {f.name: f.type for f in fields(section)}
    typed = {}
    for key, item in values.items():
        if key not in known:
            raise ConfigError(f"{where(key)}unknown key {label}.{key}: expected one of {', '.join(known)}")
        try:
            typed[key] = _check_type(item, known[key])
        except TypeError as exc:
            raise ConfigError(f"{where(key)}{label}.{key} = {item!r}: expected {exc}") from None
    return typed


def _section_types() -> dict[str, type]:
    return {
        f.name: f.type  # type: ignore[misc]
        for f in fields(Config)
        if f.name not in ("provenance", "allowed_values")
    }


def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    return json.dumps(str(value))


def to_toml(config: Config) -> str:
    lines = ["# coadapt-lab project configuration (written by `coadapt-lab init`).", ""]
    for name in _section_types():
        lines.append(f"[{name}]")
        section = getattr(config, name)
        for f in fields(section):
            lines.append(f"{f.name} = {_format_value(getattr(section, f.name))}")
        lines.append("")
    lines.append("[allowed_values]")
    lines.append("# NAME = [values in m or rad]: the only values a parameter may take (stock parts)")
    lines.extend(f"{k} = [{', '.join(repr(v) for v in vs)}]" for k, vs in config.allowed_values.items())
    lines.append("")
    lines.append("[provenance]")
    lines.extend(f"{k} = {_format_value(v)}" for k, v in config.provenance.items())
    lines.append("")
    return "\n".join(lines)


def _line_of(text: str, section: str, key: str | None) -> int:
    """1-based line of `key` in `[section]` (or of the section header), 0 when absent."""
    current = None
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        header = re.fullmatch(r"\[\s*([^\]]+?)\s*\]", stripped)
        if header:
            current = header.group(1)
            if key is None and current == section:
                return number
            continue
        if key is not None and current == section and re.match(rf"{re.escape(key)}\s*=", stripped):
            return number
    return 0


def _check_type(value: Any, expected: Any) -> Any:
    """Coerce a TOML value to a field's type, or raise TypeError."""
    kind = {"int": int, "float": float, "bool": bool, "str": str}.get(
        expected if isinstance(expected, str) else getattr(expected, "__name__", "")
    )
    if kind is bool:
        if not isinstance(value, bool):
            raise TypeError("true or false")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError("an integer")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise TypeError("a finite number")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise TypeError("a string")
        return value
    raise TypeError(f"a value of type {expected}")


def parse_config(text: str, path: Path) -> Config:
    """Parse coadapt.toml; every error names the file, the key and its line."""
    raw = parse_toml(text, path)
    if not raw:
        raise ConfigError(f"{path}: empty: expected the sections `coadapt-lab init` writes")
    sections = _section_types()
    built: dict[str, Any] = {}
    for name, value in raw.items():
        if not isinstance(value, dict):
            line = _line_of(text, name, None) or next(
                (n for n, line in enumerate(text.splitlines(), 1) if line.strip().startswith(name)), 0
            )
            raise ConfigError(f"{path}:{line}: {name} = {value!r}: expected a [{name}] table")
        if name == "provenance":
            built["provenance"] = {str(k): str(v) for k, v in value.items()}
            continue
        if name == "allowed_values":
            built["allowed_values"] = _parse_allowed_values(value, text, path)
            continue
        if name not in sections:
            line = _line_of(text, name, None)
            raise ConfigError(
                f"{path}:{line}: unknown section [{name}]: expected one of {', '.join(sections)}"
            )
        cls = sections[name]
        cls = globals()[cls] if isinstance(cls, str) else cls
        if name == "task":  # the robot's kind of task
            cls = type(robot_description(_project_robot(raw, text, path)).task)
        built[name] = cls(
            **_typed(cls, value, name, lambda key, section=name: f"{path}:{_line_of(text, section, key)}: ")
        )
    config = Config(**built)
    _check_values(config, path, text)
    return config


def _project_robot(raw: dict[str, Any], text: str, path: Path) -> str:
    robot = raw.get("project", {}).get("robot", ProjectSection.robot)
    if not isinstance(robot, str):
        raise ConfigError(
            f"{path}:{_line_of(text, 'project', 'robot')}: project.robot = {robot!r}: expected a string"
        )
    return robot


def _parse_allowed_values(value: dict[str, Any], text: str, path: Path) -> dict[str, tuple[float, ...]]:
    allowed = {}
    for key, item in value.items():
        numbers = isinstance(item, list) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in item
        )
        if not numbers or not item:
            line = _line_of(text, "allowed_values", key)
            raise ConfigError(
                f"{path}:{line}: allowed_values.{key} = {item!r}: expected a non-empty list of numbers"
            )
        allowed[key] = tuple(sorted(float(v) for v in item))
    return allowed


def _check_values(config: Config, path: Path, text: str) -> None:
    def fail(section: str, key: str, expected: str) -> None:
        value = getattr(getattr(config, section), key)
        line = _line_of(text, section, key)
        raise ConfigError(f"{path}:{line}: {section}.{key} = {value!r}: expected {expected}")

    if config.project.preset not in PRESETS:
        fail("project", "preset", " or ".join(PRESETS))
    if config.sac.matmul_precision not in ("auto", "float32", "bfloat16"):
        fail("sac", "matmul_precision", "auto, float32 or bfloat16")
    if config.sac.compile not in ("auto", "on", "off"):
        fail("sac", "compile", "auto, on or off")
    if config.sac.observation_scaling not in OBSERVATION_SCALINGS:
        fail("sac", "observation_scaling", " or ".join(OBSERVATION_SCALINGS))
    if config.sac.network_init not in NETWORK_INITS:
        fail("sac", "network_init", " or ".join(NETWORK_INITS))
    for f in fields(SACConfig):
        if f.type in ("int", "float") and getattr(config.sac, f.name) <= 0:
            fail("sac", f.name, "a positive number")
    if not 0 < config.sac.gamma < 1:
        fail("sac", "gamma", "a number in (0, 1)")
    if not 0 <= config.schedule.population_batch_fraction < 1:
        fail("schedule", "population_batch_fraction", "a number in [0, 1)")
    for f in fields(ScheduleConfig):
        if f.type in ("int", int) and getattr(config.schedule, f.name) < 0:
            fail("schedule", f.name, "a non-negative integer")
    if config.proposal.strategy not in ("q", "sim", "random"):
        fail("proposal", "strategy", "q, sim or random")
    if config.proposal.optimizer not in ("pso", "cmaes"):
        fail("proposal", "optimizer", "pso or cmaes")
    if config.proposal.exploration not in ("random", "novelty"):
        fail("proposal", "exploration", "random or novelty")
    if not 1 <= config.proposal.n_start_states <= 256:
        fail("proposal", "n_start_states", "an integer in [1, 256]")
    if config.sim.control_hz <= 0 or config.sim.physics_hz < config.sim.control_hz:
        fail("sim", "control_hz", "a positive rate not above sim.physics_hz")
    if config.proposal.length_resolution < 0:
        fail("proposal", "length_resolution", "a length >= 0 in m (0 = continuous)")
    if config.ingest.max_episode_steps < 1:
        fail("ingest", "max_episode_steps", "a positive integer")
    for key in ("as_built_tolerance_m", "as_built_tolerance_rad"):
        if getattr(config.ingest, key) < 0:
            fail("ingest", key, "a tolerance >= 0")
    if config.sim.episode_steps < 1:
        fail("sim", "episode_steps", "a positive integer")
    if config.project.seed < 0:
        fail("project", "seed", "an integer >= 0")
    for key in ("pso_particles", "pso_iterations", "sim_particles", "sim_iterations", "novelty_neighbours"):
        if getattr(config.proposal, key) < 1:
            fail("proposal", key, "a positive integer")
    for key in ("min_episodes_to_exploit", "infeasible_distance", "min_clearance"):
        if getattr(config.proposal, key) < 0:
            fail("proposal", key, "a value >= 0")
    for key in ("n_initial_designs", "episodes_initial_design", "episodes_per_design", "individual_buffer_capacity",
                "population_buffer_capacity", "checkpoints_keep"):  # fmt: skip
        if getattr(config.schedule, key) < 1:
            fail("schedule", key, "a positive integer")
    _check_physical_values(config, fail)


# (section, key, low, high): settings whose legal range is narrower than "finite"
RANGES = (
    ("sac", "lr", 0.0, 1.0),
    ("sac", "tau", 0.0, 1.0),
    ("sim", "physics_hz", 1.0, 100_000.0),
    ("sim", "solver_iterations", 1, 1000),
    ("sim", "floor_friction", 0.0, 10.0),
    ("sim", "link_friction", 0.0, 10.0),
    ("sim", "contact_erp", 0.0, 1.0),
    ("sim", "start_joint_noise", 0.0, math.pi),
    ("sim", "start_drop_height", 0.0, 1.0),
    ("sim", "start_yaw_noise", 0.0, math.pi),
    ("sim", "settle_steps", 0, 100_000),
    ("sim", "settle_gravity", 0.0, 100.0),
    ("ingest", "as_built_tolerance_m", 0.0, 1.0),
    ("ingest", "as_built_tolerance_rad", 0.0, math.pi),
    ("proposal", "pso_c1", 0.0, 10.0),
    ("proposal", "pso_c2", 0.0, 10.0),
    ("proposal", "pso_w", 0.0, 2.0),
    ("proposal", "length_resolution", 0.0, 1.0),
    ("proposal", "min_clearance", 0.0, 1.0),
    ("task", "fall_height", 0.0, 100.0),
    ("task", "flip_up_z", -1.0, 1.0),
    ("task", "touch_clearance", 0.0, 1.0),
    ("task", "step_scale", 1e-6, 100.0),
    ("task", "scale", 1e-6, 100.0),
    ("task", "turn_penalty", 0.0, 1e4),
    ("task", "alive_bonus", 0.0, 1e4),
    ("task", "pitch_penalty", 0.0, 1e4),
)
LARGEST_SETTING = 1e9  # no float setting is larger in magnitude (a 1e308 is a typo, not a choice)


def _check_physical_values(config: Config, fail: Any) -> None:
    for section, key, low, high in RANGES:
        value = getattr(getattr(config, section), key, None)
        if value is not None and not low <= value <= high:
            fail(section, key, f"a value in [{low:g}, {high:g}]")
    for section in (f.name for f in fields(Config) if f.name not in ("provenance", "allowed_values")):
        table = getattr(config, section)
        for f in fields(table):
            value = getattr(table, f.name)
            if isinstance(value, float) and abs(value) > LARGEST_SETTING:
                fail(section, f.name, f"a number of magnitude at most {LARGEST_SETTING:g}")


def read_config(path: Path) -> Config:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: byte {exc.start} is not UTF-8: expected a UTF-8 TOML file") from None
    return parse_config(text, path)


def as_dict(config: Config) -> dict[str, Any]:
    return dataclasses.asdict(config)
