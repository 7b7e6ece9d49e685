"""A robot as data: hardware/<robot>/robot.toml parsed once into a typed, validated description.

The description holds the whole body plan: actuators, materials, links made of primitive parts,
joints, limb templates instantiated per limb (mirrored where asked), the design parameters and
what each sets, and the observation layout. `RobotModel` (model.py) turns it and one design into
links, joints and inertias; nothing else in the tool needs to know which robot it is. Every
missing or wrong key is a one-line ConfigError naming the file, the line and the key.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields, replace
from functools import cache
from pathlib import Path
from typing import Any

from coadapt_lab.errors import ConfigError
from coadapt_lab.resources import known_robots, read_toml, robot_description_path
from coadapt_lab.robots.tasks import TASKS

SHAPES = ("box", "cylinder", "sphere", "tube", "capsule")
CONTROLS = ("position", "torque")  # what an action commands: joint targets, or joint torques
SIZE_LENGTHS = {"box": 3, "cylinder": 2, "sphere": 1, "capsule": 1}
# physical bounds of a description's numbers: beyond them a value is a typo or a unit error
MAX_EXTENT_M = 10.0  # m: any size, offset, origin or length
MIN_PART_KG, MAX_PART_KG = 1e-6, 1e4
MAX_DENSITY = 1e5  # kg/m^3 (osmium is 22,600)
MAX_ANGLE_RAD = 2 * math.pi  # a joint limit
MOUNT_MARGIN_M = 0.1  # a limb's mount lies within its mount link's parts, grown by this
ACTUATOR_BOUNDS = {
    "mass": 100.0, "peak_torque": 1e4, "effort_limit": 1e4, "position_kp": 1e5, "damping": 1e4,
    "max_speed": 1e3, "radius": MAX_EXTENT_M, "length": MAX_EXTENT_M,
}  # fmt: skip
# base value -> unit: body-frame velocity, Euler angles and z; the world-frame speeds and pitch
# rate of a planar body (docs/conventions.md)
BASE_OBSERVABLES = {
    "vx": "m/s", "vy": "m/s", "vz": "m/s", "roll": "rad", "pitch": "rad", "yaw": "rad", "height": "m",
    "forward_speed": "m/s", "vertical_speed": "m/s", "pitch_rate": "rad/s",
}  # fmt: skip
DESIGN_ATTRIBUTES = {"length": "links", "offset": "joints"}  # what a design parameter can set
BASES = ("floating", "planar")
# how a link's mass is spread: "solid", each part's own; "mjcf-loader", as PyBullet's MJCF loader
# spreads the paper's bodies (model.py, mjcf_loader_inertial)
INERTIALS = ("solid", "mjcf-loader")  # planar: the root moves in the x-z plane only (x, z and pitch)
# what a position-controlled robot adds to its joints' position loops (robots/feedforward.py):
# nothing, or HEBI's Daisy controller's efforts (its legs' weight and their feet's share of the body's)
FEEDFORWARDS = ("none", "stance-weight")
UNITS = ("m", "rad", "×")  # × : a factor of a nominal length (the paper's planar tasks)


@dataclass(frozen=True)
class Actuator:
    model: str
    mass: float  # kg
    peak_torque: float  # N*m, stall torque: the start of the torque-speed line
    effort_limit: float  # N*m, the most torque its position controller commands (torque: at |action| 1)
    position_kp: float  # N*m/rad, position-controller gain
    damping: float  # N*m*s/rad, torque opposing joint speed
    max_speed: float  # rad/s, no-load speed: the torque-speed line reaches zero here
    radius: float  # m
    length: float  # m
    control: str = "position"  # position: actions are targets; torque: effort_limit * clip(action)


@dataclass(frozen=True)
class PartSpec:
    """One primitive of a link, in the link frame. Size: box (x, y, z), cylinder along x (radius,
    length), sphere (radius,), tube along the segment (outer radius, inner radius)."""

    shape: str
    size: tuple[float, ...]  # capsule: (radius,)
    mass: float | None  # kg; None: from the density and the volume
    density: float | None  # kg/m^3
    origin: tuple[float, float, float]
    at: float | None  # fraction of the segment's length along x, instead of origin x
    rpy: tuple[float, float, float]
    visible: bool
    collides: bool
    name: str | None = None  # "foot": a contact point
    actuator: Actuator | None = None
    # m, a capsule's length from its origin along its x; None: the segment's length (or what a
    # design parameter sets as LINK.PART.length)
    length: float | None = None
    # a capsule the MJCF declares by its end points (fromto), which PyBullet's loader spreads its
    # own way where the inertials are "mjcf-loader"'s (model.py, mjcf_loader_inertial)
    mjcf_fromto: bool = False


@dataclass(frozen=True)
class LinkSpec:
    name: str
    parts: tuple[PartSpec, ...]
    fabricated: bool  # a segment the workshop makes (export-parts)
    limb: str | None = None
    group: str | None = None  # the limb's group (e.g. a left/right pair)


@dataclass(frozen=True)
class JointSpec:
    name: str
    parent: str
    child: str
    origin: tuple[float, float, float]  # m, in the parent frame
    yaw: float  # rad, about the parent's z
    pitch: float  # rad, then about the (yawed) y: a planar segment's rest direction
    at: float | None  # fraction of the parent segment's length along x, instead of origin x
    axis: tuple[float, float, float]
    lower: float
    upper: float
    stand: float
    action_range: float
    actuator: Actuator
    # the scripted gait's amplitudes, action units: a cosine swing, a lift while swinging and a
    # press while in stance (gaits.py)
    gait_swing: float = 0.0
    gait_lift: float = 0.0
    gait_press: float = 0.0
    gait_phase: float = 0.0  # rad, this joint's lead over its group's phase


@dataclass(frozen=True)
class GaitSpec:
    period: float  # s per cycle
    groups: tuple[tuple[str, ...], ...]  # limbs that move together; the groups take turns


@dataclass(frozen=True)
class DesignTarget:
    element: str  # a link or joint name, or LINK.PART for a capsule part's length
    attribute: str  # "length" (a link's) or "offset" (a joint range's)
    scale: float = 1.0  # what one unit of the parameter sets (m or rad per unit)


@dataclass(frozen=True)
class ParameterSpec:
    name: str
    unit: str
    low: float
    high: float
    original: float
    description: str
    sets: tuple[DesignTarget, ...]


@dataclass(frozen=True)
class LimbSpec:
    name: str
    group: str | None
    mirrored: bool


@dataclass(frozen=True)
class Defaults:
    """[defaults.SECTION] tables: the coadapt.toml values a new project of this robot starts
    from (config.make_config checks them as it would coadapt.toml)."""

    sections: dict[str, dict[str, Any]]
    path: Path


@dataclass(frozen=True)
class RobotDescription:
    name: str
    description: str
    simulation: str  # the adapter that simulates it
    environment: str  # its Gymnasium environment: coadapt/<this>
    root: str  # the base link
    base: str  # floating | planar
    inertials: str  # solid | mjcf-loader (INERTIALS)
    feedforward: str  # none | stance-weight (FEEDFORWARDS)
    path: Path
    actuators: dict[str, Actuator]
    links: tuple[LinkSpec, ...]
    joints: tuple[JointSpec, ...]
    parameters: tuple[ParameterSpec, ...]
    observation_base: tuple[str, ...]
    limbs: tuple[LimbSpec, ...]
    gait: GaitSpec | None
    task: Any  # the task (coadapt_lab.robots.tasks): reward and falls from base poses
    defaults: Defaults

    @property
    def fabricated(self) -> bool:
        """Whether the workshop makes any of its links (a simulated-only robot has none)."""
        return any(link.fabricated for link in self.links)

    @property
    def control(self) -> str:
        """What an action commands on this robot: "position" (joint targets) or "torque"."""
        return self.joints[0].actuator.control if self.joints else "position"

    @property
    def stands_on_feet(self) -> bool:
        """A floating body on limbs with feet: what the support check (support.py) can judge."""
        feet = {link.limb for link in self.links if any(p.name == "foot" for p in link.parts)}
        return self.base == "floating" and bool(self.limbs) and all(limb.name in feet for limb in self.limbs)

    def link(self, name: str) -> LinkSpec:
        return next(link for link in self.links if link.name == name)

    def limb_labels(self) -> dict[str, str]:
        """limb -> the name a lab uses for it: its group and side ("front-left", the words of the
        design parameters), where the group has one limb per side; else its own name."""
        labels = {}
        for limb in self.limbs:
            mount = next(
                j
                for j in self.joints
                if j.child.startswith(f"{limb.name}/") and not j.parent.startswith(f"{limb.name}/")
            )
            side = "left" if mount.origin[1] > 1e-9 else "right" if mount.origin[1] < -1e-9 else ""
            labels[limb.name] = "-".join(filter(None, (limb.group, side))) or limb.name
        if len(set(labels.values())) < len(labels):
            return {limb.name: limb.name for limb in self.limbs}
        return labels


class _Reader:
    """Typed access to one TOML table, failing with the file, line and key. Every key the parser
    asks for is noted, so a key it never asks for is found afterwards (`unknown_keys`)."""

    def __init__(
        self, path: Path, text: str, table: dict[str, Any], where: str, anchor: str | None,
        registry: list[_Reader] | None = None,
    ):  # fmt: skip
        self.path, self.text, self.table, self.where, self.anchor = path, text, table, where, anchor
        self.asked: set[str] = set()
        self.registry = registry if registry is not None else []
        self.registry.append(self)

    def take_all(self) -> dict[str, Any]:
        """The table as it is, every key taken (a section checked elsewhere, as [defaults])."""
        self.asked |= set(self.table)
        return dict(self.table)

    def unknown_keys(self) -> list[str]:
        return [key for key in self.table if key not in self.asked]

    def line(self, key: str | None = None) -> int:
        """The line of `key` after the entry's anchor (its `name = ...` line), else of the anchor."""
        lines = self.text.splitlines()
        start = 0
        if self.anchor is not None:
            pattern = re.compile(rf"^\s*name\s*=\s*[\"']{re.escape(self.anchor)}[\"']")
            start = next((i for i, line in enumerate(lines) if pattern.match(line)), 0)
        if key is not None:
            pattern = re.compile(rf"^\s*{re.escape(key)}\s*=")
            for i in range(start, len(lines)):
                if pattern.match(lines[i]):
                    return i + 1
        return start + 1

    def fail(self, key: str | None, expected: str) -> ConfigError:
        label = f"{self.where}.{key}" if key else self.where
        value = f" = {self.table[key]!r}" if key in self.table else ""
        return ConfigError(f"{self.path}:{self.line(key)}: {label}{value}: expected {expected}")

    def has(self, key: str) -> bool:
        self.asked.add(key)
        return key in self.table

    def get(self, key: str, default: Any = ...) -> Any:
        self.asked.add(key)
        if key not in self.table:
            if default is ...:
                raise ConfigError(f"{self.path}:{self.line()}: {self.where}: missing key {key!r}")
            return default
        return self.table[key]

    def number(
        self, key: str, default: Any = ..., positive: bool = False, low: float | None = None,
        high: float | None = None,
    ) -> float:  # fmt: skip
        value = self.get(key, default)
        if value is None:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(key, "a finite number")
        if positive and value <= 0:
            raise self.fail(key, "a positive number")
        if low is not None and value < low:
            raise self.fail(key, f"a number >= {low:g}")
        if high is not None and value > high:
            raise self.fail(key, f"a number <= {high:g}")
        return float(value)

    def text_value(self, key: str, default: Any = ...) -> str:
        value = self.get(key, default)
        if not isinstance(value, str) or not value:
            raise self.fail(key, "a non-empty string")
        return value

    def flag(self, key: str, default: bool) -> bool:
        value = self.get(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, "true or false")
        return value

    def vector(
        self, key: str, n: int, default: Any = ..., positive: bool = False, bound: float = MAX_EXTENT_M
    ) -> tuple[float, ...]:
        value = self.get(key, default)
        ok = isinstance(value, list) and len(value) == n
        ok = ok and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and abs(v) <= bound
            for v in value
        )
        if not ok or (positive and min(value) <= 0):
            raise self.fail(key, f"a list of {n} {'positive ' if positive else ''}numbers within +-{bound:g}")
        return tuple(float(v) for v in value)

    def tables(self, key: str) -> list[dict[str, Any]]:
        value = self.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.fail(key, f"a list of [[{key}]] tables")
        return value

    def child(self, table: Any, where: str, anchor: str | None = None) -> _Reader:
        if not isinstance(table, dict):
            raise self.fail(None, f"[{where}] to be a table")
        return _Reader(self.path, self.text, table, where, anchor or self.anchor, self.registry)


def _reach(link: LinkSpec) -> float:
    """How far from the link's origin its parts reach (m): a bound on where a limb can mount."""
    reach = 0.0
    for part in link.parts:
        half = math.sqrt(sum(v * v for v in part.size)) / 2 if part.shape == "box" else max(part.size)
        reach = max(reach, math.sqrt(sum(v * v for v in part.origin)) + half + (part.length or 0.0))
    return reach


def _reflect_axis(axis: tuple[float, float, float]) -> tuple[float, float, float]:
    """A rotation axis reflected through the x-z plane (a pseudovector: x and z change sign)."""
    return (-axis[0] or 0.0, axis[1], -axis[2] or 0.0)


def _reflect_point(xyz: tuple[float, float, float]) -> tuple[float, float, float]:
    return (xyz[0], -xyz[1] or 0.0, xyz[2])


def _reflect_rpy(rpy: tuple[float, float, float], shape: str) -> tuple[float, float, float]:
    """An orientation reflected through the x-z plane. A cylinder is the same solid turned by pi
    about a line across its axis, so a cylinder only yawed keeps its yaw in (-pi/2, pi/2]: the
    mirrored leg's actuator along y is written as the left leg's."""
    roll, pitch, yaw = -rpy[0] or 0.0, rpy[1], -rpy[2] or 0.0
    if shape == "cylinder" and roll == 0.0 and pitch == 0.0:
        while yaw <= -math.pi / 2:
            yaw += math.pi
        while yaw > math.pi / 2:
            yaw -= math.pi
    return (roll, pitch, yaw)


class _Parser:
    def __init__(self, robot: str, path: Path, text: str, data: dict[str, Any]):
        self.robot, self.path, self.text = robot, path, text
        self.top = _Reader(path, text, data, "robot.toml", None)

    def parse(self) -> RobotDescription:
        head = self.top.child(self.top.get("robot"), "robot")
        self.actuators = self._actuators()
        self.densities = {
            name: self.top.child(table, f"materials.{name}").number("density", low=1.0, high=MAX_DENSITY)
            for name, table in self.top.get("materials", {}).items()
        }
        links: list[LinkSpec] = [self._link(t, None, False, None) for t in self.top.tables("links")]
        joints: list[JointSpec] = []
        templates = self.top.get("templates", {})
        limbs = []
        for table in self.top.tables("limbs"):
            limb = self.top.child(table, "limbs", anchor=str(table.get("name", "")))
            name = limb.text_value("name")
            template_name = limb.text_value("template")
            if template_name not in templates:
                raise limb.fail("template", f"one of [templates]: {', '.join(templates) or 'none'}")
            template = self.top.child(templates[template_name], f"templates.{template_name}")
            mirrored = limb.flag("mirrored", False)
            group = limb.get("group", None)
            mount = limb.text_value("mount")
            radius = limb.number("mount_radius", 0.0, low=0.0)
            angle = math.radians(limb.number("mount_angle_deg", 0.0))
            mount_xyz = (radius * math.cos(angle), radius * math.sin(angle), 0.0)
            limbs.append(LimbSpec(name, group, mirrored))
            mount_parts = [
                replace(
                    self._part(template.child(t, f"templates.{template_name}.mount_parts"), mirrored),
                    origin=mount_xyz,
                )
                for t in template.tables("mount_parts")
            ]
            mount_link = next((link for link in links if link.name == mount), None)
            if mount_link is None:
                raise limb.fail("mount", "a link defined before the limb")
            reach = _reach(mount_link) + MOUNT_MARGIN_M
            if radius > reach:
                raise limb.fail(
                    "mount_radius", f"a mount on the body: at most {reach:.3f} m from {mount}'s centre"
                )
            links[links.index(mount_link)] = LinkSpec(
                mount_link.name, mount_link.parts + tuple(mount_parts), mount_link.fabricated,
                mount_link.limb, mount_link.group,
            )  # fmt: skip
            for t in template.tables("links"):
                links.append(self._link(t, name, mirrored, group))
            for t in template.tables("joints"):
                joints.append(self._joint(t, name, mirrored, mount, mount_xyz, angle))
        joints += [self._joint(t, None, False, None, (0.0, 0.0, 0.0), 0.0) for t in self.top.tables("joints")]
        base = head.get("base", "floating")
        if base not in BASES:
            raise head.fail("base", " or ".join(BASES))
        inertials = head.get("inertials", "solid")
        if inertials not in INERTIALS:
            raise head.fail("inertials", " or ".join(INERTIALS))
        feedforward = head.get("feedforward", "none")
        if feedforward not in FEEDFORWARDS:
            raise head.fail("feedforward", " or ".join(FEEDFORWARDS))
        description = RobotDescription(
            name=head.text_value("name"),
            description=str(head.get("description", "")),
            simulation=head.text_value("simulation"),
            environment=head.text_value("environment", f"{head.get('name', self.robot)}-v0"),
            root=head.text_value("root"),
            base=base,
            inertials=inertials,
            feedforward=feedforward,
            path=self.path,
            actuators=self.actuators,
            links=tuple(links),
            joints=tuple(joints),
            parameters=tuple(self._parameter(t) for t in self.top.tables("design")),
            observation_base=self._observation_base(),
            limbs=tuple(limbs),
            gait=self._gait([limb.name for limb in limbs] + [joint.name for joint in joints]),
            task=self._task(),
            defaults=self._defaults(),
        )
        self._check_unique(description)
        if feedforward != "none" and not (description.stands_on_feet and description.control == "position"):
            raise head.fail("feedforward", '"none" on a robot without position-controlled legs and feet')
        self._check_tree(description)
        self._check_parameters(description)
        for reader in self.top.registry:
            for key in reader.unknown_keys():
                asked = sorted(reader.asked) or ["none"]
                raise ConfigError(
                    f"{self.path}:{reader.line(key)}: {reader.where}.{key}: unknown key: expected one of "
                    f"{', '.join(asked)}"
                )
        if inertials == "mjcf-loader":
            for link in description.links:
                for part in link.parts:
                    if part.shape != "capsule":
                        raise ConfigError(
                            f"{self.path}: link {link.name} has a {part.shape} part: robot.inertials = "
                            '"mjcf-loader" spreads capsules only (an MJCF body of capsules, as the paper\'s)'
                        )
        controls = {joint.actuator.control for joint in description.joints}
        if len(controls) > 1:
            raise ConfigError(
                f"{self.path}: the joints' actuators mix controls ({', '.join(sorted(controls))}): "
                "expected one control for the whole robot (an action means one thing)"
            )
        return description

    def _gait(self, members: list[str]) -> GaitSpec | None:
        """[gait]: groups of limbs (or, on a robot without limbs, of joints) that take turns."""
        if not self.top.has("gait"):
            return None
        reader = self.top.child(self.top.get("gait"), "gait")
        groups = reader.get("groups")
        if not isinstance(groups, list) or not groups or not all(isinstance(g, list) and g for g in groups):
            raise reader.fail("groups", "a list of lists of limb or joint names")
        unknown = [name for group in groups for name in group if name not in members]
        if unknown:
            raise reader.fail(
                "groups", f"limb or joint names ({unknown[0]!r} is not one of {', '.join(members)})"
            )
        return GaitSpec(reader.number("period", positive=True), tuple(tuple(g) for g in groups))

    def _task(self) -> Any:
        """[task]: `kind` (one of coadapt_lab.robots.tasks.TASKS) and the values of its parameters."""
        reader = self.top.child(self.top.get("task"), "task")
        kind = reader.text_value("kind")
        if kind not in TASKS:
            raise reader.fail("kind", " or ".join(TASKS))
        task_class = TASKS[kind]
        known = {f.name: f.type for f in fields(task_class)}
        values: dict[str, Any] = {}
        for key in reader.table:
            if key == "kind":
                continue
            if key not in known:
                raise reader.fail(key, f"a parameter of the {kind} task ({', '.join(known)})")
            values[key] = reader.flag(key, False) if known[key] in (bool, "bool") else reader.number(key)
        return task_class(**values)

    def _defaults(self) -> Defaults:
        reader = self.top.child(self.top.get("defaults", {}), "defaults")
        sections = {
            name: reader.child(table, f"defaults.{name}").take_all()
            for name, table in reader.take_all().items()
        }
        return Defaults(sections, self.path)

    def _observation_base(self) -> tuple[str, ...]:
        reader = self.top.child(self.top.get("observation"), "observation")
        base = reader.get("base")
        if not isinstance(base, list) or not base or any(name not in BASE_OBSERVABLES for name in base):
            raise reader.fail("base", f"a list of base values from {', '.join(BASE_OBSERVABLES)}")
        return tuple(base)

    def _actuators(self) -> dict[str, Actuator]:
        found = {}
        for name, table in self.top.get("actuators", {}).items():
            a = self.top.child(table, f"actuators.{name}")
            control = a.text_value("control", "position")
            if control not in CONTROLS:
                raise a.fail("control", " or ".join(CONTROLS))
            # a simulated motor may be massless and drawn nowhere; a torque motor has no controller
            optional = ("mass", "radius", "length") + (
                ("peak_torque", "position_kp", "damping") if control == "torque" else ()
            )
            found[name] = Actuator(
                model=name,
                control=control,
                **{
                    key: a.number(
                        key,
                        0.0 if key in optional else ...,
                        low=0.0,
                        positive=key not in ("damping", *optional),
                        high=ACTUATOR_BOUNDS[key],
                    )
                    for key in (
                        "mass",
                        "peak_torque",
                        "effort_limit",
                        "position_kp",
                        "damping",
                        "max_speed",
                        "radius",
                        "length",
                    )
                },
            )
        return found

    def _actuator(self, reader: _Reader, key: str) -> Actuator:
        name = reader.text_value(key)
        if name not in self.actuators:
            raise reader.fail(key, f"one of [actuators]: {', '.join(self.actuators) or 'none'}")
        return self.actuators[name]

    def _part(self, p: _Reader, mirrored: bool) -> PartSpec:
        actuator = self._actuator(p, "actuator") if p.has("actuator") else None
        length = None
        if actuator is not None:
            if min(actuator.radius, actuator.length, actuator.mass) <= 0:
                raise p.fail("actuator", "an actuator with a mass, radius and length (it is a part here)")
            shape, size, mass, density = "cylinder", (actuator.radius, actuator.length), actuator.mass, None
        else:
            shape = p.text_value("shape")
            if shape not in SHAPES:
                raise p.fail("shape", " or ".join(SHAPES))
            if shape == "tube":
                outer, inner = p.number("outer_diameter", positive=True), p.number("inner_diameter", low=0.0)
                if inner >= outer:
                    raise p.fail("inner_diameter", "less than outer_diameter")
                size = (0.5 * outer, 0.5 * inner)
            else:
                size = p.vector("size", SIZE_LENGTHS[shape], positive=True)
            if shape == "capsule":
                length = p.number("length", None, positive=True)
            mass = p.number("mass", None, positive=True, low=MIN_PART_KG, high=MAX_PART_KG)
            density = None
            if mass is None:
                material = p.text_value("material")
                if material not in self.densities:
                    raise p.fail("material", f"one of [materials]: {', '.join(self.densities) or 'none'}")
                density = self.densities[material]
        origin = p.vector("origin", 3, [0.0, 0.0, 0.0])
        rpy = p.vector("rpy", 3, [0.0, 0.0, 0.0])
        if mirrored:
            origin, rpy = _reflect_point(origin), _reflect_rpy(rpy, shape)
        at = p.number("at", None)
        return PartSpec(
            shape, size, mass, density, origin, at, rpy,
            p.flag("visible", True), p.flag("collides", True), p.get("name", None), actuator, length,
            p.flag("mjcf_fromto", False),
        )  # fmt: skip

    def _link(self, table: dict[str, Any], limb: str | None, mirrored: bool, group: str | None) -> LinkSpec:
        local = str(table.get("name", ""))
        where = f"templates.{limb}.links" if limb else "links"
        reader = self.top.child(table, where, anchor=local)
        local = reader.text_value("name")
        parts = tuple(self._part(reader.child(t, f"{where}.parts"), mirrored) for t in reader.tables("parts"))
        if not parts:
            raise reader.fail("parts", "at least one [[parts]] table")
        fabricated = reader.flag("fabricated", False)
        if fabricated and not any(p.shape == "tube" for p in parts):
            raise reader.fail(
                "fabricated", "a link with a tube part (export-parts builds segments around it)"
            )
        return LinkSpec(f"{limb}/{local}" if limb else local, parts, fabricated, limb, group)

    def _joint(
        self, table: dict[str, Any], limb: str | None, mirrored: bool, mount: str | None,
        mount_xyz: tuple[float, float, float], mount_yaw: float,
    ) -> JointSpec:  # fmt: skip
        local = str(table.get("name", ""))
        reader = self.top.child(table, "joints", anchor=local)
        local = reader.text_value("name")

        def qualified(key: str) -> str:
            name = reader.text_value(key)
            if name == "@mount":
                if mount is None:
                    raise reader.fail(key, "a link name (@mount is for limb templates)")
                return mount
            return f"{limb}/{name}" if limb else name

        parent = qualified("parent")
        at_mount = reader.get("parent") == "@mount"
        origin = mount_xyz if at_mount else reader.vector("origin", 3, [0.0, 0.0, 0.0])
        yaw = mount_yaw if at_mount else math.radians(reader.number("yaw_deg", 0.0))
        pitch = math.radians(reader.number("pitch_deg", 0.0))
        axis = reader.vector("axis", 3)
        norm = math.sqrt(sum(v * v for v in axis))
        if abs(norm - 1.0) > 1e-9:
            raise reader.fail("axis", "a unit vector")
        if mirrored:
            axis = _reflect_axis(axis)
            origin = origin if at_mount else _reflect_point(origin)
        lower, upper = reader.number("lower", low=-MAX_ANGLE_RAD), reader.number("upper", high=MAX_ANGLE_RAD)
        if not lower < upper:
            raise reader.fail("upper", f"more than lower ({lower:g})")
        if not lower <= reader.number("stand") <= upper:
            raise reader.fail("stand", f"within the joint's limits [{lower:g}, {upper:g}]")
        return JointSpec(
            f"{limb}/{local}" if limb else local, parent, qualified("child"), origin, yaw, pitch,
            reader.number("at", None), axis, lower, upper, reader.number("stand"),
            reader.number("action_range", positive=True), self._actuator(reader, "actuator"),
            *(reader.number(f"gait_{key}", 0.0) for key in ("swing", "lift", "press")),
            math.radians(reader.number("gait_phase_deg", 0.0)),
        )  # fmt: skip

    def _parameter(self, table: dict[str, Any]) -> ParameterSpec:
        reader = self.top.child(table, "design", anchor=str(table.get("name", "")))
        name = reader.text_value("name")
        low, high, original = reader.number("low"), reader.number("high"), reader.number("original")
        if not low < high:
            raise reader.fail("low", f"less than high ({high:g})")
        if not low <= original <= high:
            raise reader.fail("original", f"within [low, high] = [{low:g}, {high:g}]")
        unit = reader.text_value("unit")
        if unit not in UNITS:
            raise reader.fail("unit", " or ".join(UNITS))
        scale = reader.number("scale", 1.0, positive=True)
        if unit == "×" and not reader.has("scale"):
            raise reader.fail("unit", "a `scale` with a factor (×): the length one unit sets, in m")
        targets = []
        sets = reader.get("sets")
        if not isinstance(sets, list) or not all(isinstance(item, str) for item in sets):
            raise reader.fail("sets", "a list of 'LINK.length', 'LINK.PART.length' or 'JOINT.offset' targets")
        for item in sets:
            element, _, attribute = str(item).rpartition(".")
            if attribute not in DESIGN_ATTRIBUTES or not element:
                raise reader.fail(
                    "sets", "a list of 'LINK.length', 'LINK.PART.length' or 'JOINT.offset' targets"
                )
            targets.append(DesignTarget(element, attribute, scale))
        if not targets:
            raise reader.fail("sets", "at least one 'LINK.length' or 'JOINT.offset' target")
        if any(t.attribute == "length" for t in targets) and not (
            0 < low * scale and high * scale <= MAX_EXTENT_M
        ):
            raise reader.fail("low", f"a length above 0 (it sets a length; at most {MAX_EXTENT_M:g} m)")
        return ParameterSpec(
            name,
            unit,
            low,
            high,
            original,
            str(reader.get("description", "")),
            tuple(targets),
        )

    def _check_unique(self, d: RobotDescription) -> None:
        """Links, joints, limbs and design parameters each named once."""
        for kind, names in (
            ("link", [link.name for link in d.links]),
            ("joint", [joint.name for joint in d.joints]),
            ("limb", [limb.name for limb in d.limbs]),
            ("design parameter", [parameter.name for parameter in d.parameters]),
        ):
            seen: set[str] = set()
            for name in names:
                if name in seen:
                    line = _Reader(self.path, self.text, {}, "", name.rpartition("/")[2]).line()
                    raise ConfigError(
                        f"{self.path}:{line}: two {kind}s are named {name!r}: expected each name once"
                    )
                seen.add(name)

    def _check_tree(self, d: RobotDescription) -> None:
        """Every joint joins two known links; every link but the root has one parent; no cycles."""
        names = {link.name for link in d.links}
        if d.root not in names:
            raise ConfigError(
                f"{self.path}:{self.top.line('root')}: robot.root = {d.root!r}: expected a link name"
            )
        parent_of: dict[str, str] = {}
        for joint in d.joints:
            for end in (joint.parent, joint.child):
                if end not in names:
                    line = _Reader(self.path, self.text, {}, "", joint.name.rpartition("/")[2]).line()
                    raise ConfigError(f"{self.path}:{line}: joint {joint.name} names a missing link {end!r}")
            if joint.child in parent_of or joint.child == d.root:
                raise ConfigError(f"{self.path}: link {joint.child} has two parents (or is the root)")
            parent_of[joint.child] = joint.parent
        connected = {d.root}  # links whose chain of parents reaches the root: each walked once
        for name in names:
            path, current = [], name
            while current not in connected:
                if current not in parent_of:
                    raise ConfigError(f"{self.path}: link {name} is not connected to the root {d.root}")
                if current in path:
                    raise ConfigError(f"{self.path}: the joints form a cycle through link {current}")
                path.append(current)
                current = parent_of[current]
            connected.update(path)

    def _check_parameters(self, d: RobotDescription) -> None:
        links = {link.name for link in d.links}
        links |= {
            f"{link.name}.{p.name}" for link in d.links for p in link.parts if p.shape == "capsule" and p.name
        }
        joints = {joint.name for joint in d.joints}
        placed_along = {
            joint.parent for joint in d.joints if joint.at is not None
        }  # joints at a fraction of a length
        set_lengths = set()
        for parameter in d.parameters:
            for target in parameter.sets:
                known = links if target.attribute == "length" else joints
                if target.element not in known:
                    line = _Reader(self.path, self.text, {}, "", parameter.name).line("sets")
                    raise ConfigError(
                        f"{self.path}:{line}: design.{parameter.name} sets {target.element}.{target.attribute}:"
                        f" expected a {DESIGN_ATTRIBUTES[target.attribute][:-1]} (or a named capsule part) of the robot"
                    )
                if target.attribute == "length":
                    set_lengths.add(target.element)
        for link in d.links:
            needs_length = any(
                p.at is not None or p.shape == "tube"
                or (p.shape == "capsule" and p.length is None and f"{link.name}.{p.name}" not in set_lengths)
                for p in link.parts
            )  # fmt: skip
            needs_length |= link.name in placed_along
            if needs_length and link.name not in set_lengths:
                raise ConfigError(
                    f"{self.path}: link {link.name} places parts along its length, but no design parameter sets it"
                )


def parse_description(robot: str, path: Path) -> RobotDescription:
    text, data = read_toml(path)
    return _Parser(robot, path, text, data).parse()


@cache
def robot_description(robot: str) -> RobotDescription:
    """The installed description of `robot`, parsed once per process."""
    path = robot_description_path(robot)
    if not path.is_file():
        raise ConfigError(f"unknown robot {robot!r}: expected one of {', '.join(known_robots()) or 'none'}")
    return parse_description(robot, path)
