"""The leg-segment template (cad/leg_segment.toml, see cad/README.md), validated: the actuator
interfaces, tube and foot sizes and print settings, and the measurements of one segment of a
design taken from its robot model."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from coadapt_lab.errors import ConfigError
from coadapt_lab.resources import data_root, load_toml
from coadapt_lab.robots.model import RobotModel

MODES = ("solid", "tube")
FORMATS = ("stl", "3mf")
RETENTIONS = ("set-screw", "pin", "glue")


class _Table:
    """One table of the template, read with errors naming the file, the table and the key."""

    def __init__(self, path: Path, raw: dict[str, Any], name: str):
        self.path, self.name = path, name
        table = raw
        for key in name.split("."):
            table = table.get(key, {}) if isinstance(table, dict) else {}
        self.table = table if isinstance(table, dict) else {}

    def fail(self, key: str, expected: str) -> ConfigError:
        value = f" = {self.table[key]!r}" if key in self.table else " is missing"
        return ConfigError(f"{self.path}: [{self.name}] {key}{value}: expected {expected}")

    def number(self, key: str, integer: bool = False) -> Any:
        value = self.table.get(key)
        if value is None:
            raise ConfigError(f"{self.path}: [{self.name}] {key} is missing")
        if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
            raise self.fail(key, "an integer" if integer else "a number")
        if value <= 0:
            raise self.fail(key, "a positive value")
        return value if integer else float(value)

    def text(self, key: str, choices: tuple[str, ...] = ()) -> str:
        value = self.table.get(key)
        if not isinstance(value, str) or not value or (choices and value not in choices):
            raise self.fail(key, " or ".join(choices) if choices else "a non-empty string")
        return value


@dataclass(frozen=True)
class Interface:
    """One kind of segment end: a plate bolted flat to an actuator face (mm)."""

    kind: str  # output | housing
    source: str
    plate_diameter: float
    thickness: float
    bolt_count: int
    bolt_circle_diameter: float
    bolt_hole_diameter: float
    counterbore_diameter: float
    counterbore_depth: float
    screw: str
    screw_length: float
    screw_mass: float  # g, one screw
    screw_diameter: float
    screw_head_diameter: float

    @classmethod
    def read(cls, path: Path, raw: dict[str, Any], kind: str) -> Interface:
        t = _Table(path, raw, f"interfaces.{kind}")
        interface = cls(
            kind, t.text("source"), t.number("plate_diameter"), t.number("thickness"),
            t.number("bolt_count", integer=True), t.number("bolt_circle_diameter"), t.number("bolt_hole_diameter"),
            t.number("counterbore_diameter"), t.number("counterbore_depth"), t.text("screw"), t.number("screw_length"),
            t.number("screw_mass"), t.number("screw_diameter"), t.number("screw_head_diameter"),
        )  # fmt: skip
        if not interface.screw_diameter < interface.bolt_hole_diameter:
            raise t.fail(
                "screw_diameter", f"less than bolt_hole_diameter ({interface.bolt_hole_diameter:g} mm)"
            )
        if not interface.bolt_hole_diameter < interface.screw_head_diameter <= interface.counterbore_diameter:
            raise t.fail(
                "screw_head_diameter", "more than bolt_hole_diameter and at most counterbore_diameter"
            )
        if interface.bolt_circle_diameter + interface.counterbore_diameter >= interface.plate_diameter:
            raise t.fail("bolt_circle_diameter", "a bolt circle whose counterbores fit inside plate_diameter")
        if interface.counterbore_depth >= interface.thickness:
            raise t.fail("counterbore_depth", f"less than thickness ({interface.thickness:g} mm)")
        if interface.counterbore_diameter <= interface.bolt_hole_diameter:
            raise t.fail("counterbore_diameter", "more than bolt_hole_diameter")
        return interface


@dataclass(frozen=True)
class StrengthRules:
    """[strength]: what a printed section may carry (MPa) at the template's print settings, and
    the safety factor the actuators' torque limits are held to."""

    safety_factor: float
    tensile: float
    shear: float
    bearing: float
    source: str
    nut_factor: float  # K in T = K F d

    @classmethod
    def read(cls, path: Path, raw: dict[str, Any]) -> StrengthRules:
        t = _Table(path, raw, "strength")
        return cls(
            t.number("safety_factor"),
            t.number("tensile"),
            t.number("shear"),
            t.number("bearing"),
            t.text("source"),
            t.number("nut_factor"),
        )


@dataclass(frozen=True)
class SegmentTemplate:
    """cad/leg_segment.toml, validated; lengths in mm, densities in kg/m^3."""

    output: Interface
    housing: Interface
    web_thickness: float
    bracket_clearance: float
    solid_wall: float
    socket_depth: float
    collar_wall: float
    tube_clearance: float
    retention: str
    set_screw: str
    set_screw_hole: float
    set_screw_mass: float  # g
    pin_diameter: float
    pin_mass: float  # g
    glue_gap: float
    print_material: str
    print_density: float
    bed: tuple[float, float, float]
    infill: int
    walls: int  # perimeters around every section
    line_width: float  # mm, one perimeter
    layer_height: float  # mm
    strength: StrengthRules
    tube_material: str
    tube_density: float
    kerf: float
    tube_yield: float  # MPa

    @classmethod
    def load(cls, path: Path | None = None) -> SegmentTemplate:
        path = path or data_root() / "cad" / "leg_segment.toml"
        raw = load_toml(path)
        bracket, solid, tube = (_Table(path, raw, name) for name in ("bracket", "solid", "tube"))
        printing, stock = _Table(path, raw, "print"), _Table(path, raw, "tube_stock")
        bed = printing.table.get("bed")
        if not (
            isinstance(bed, list)
            and len(bed) == 3
            and all(isinstance(v, (int, float)) and v > 0 for v in bed)
        ):
            raise ConfigError(f"{path}: [print] bed = {bed!r}: expected three positive sizes in mm")
        return cls(
            output=Interface.read(path, raw, "output"),
            housing=Interface.read(path, raw, "housing"),
            web_thickness=bracket.number("web_thickness"),
            bracket_clearance=bracket.number("clearance"),
            solid_wall=solid.number("wall"),
            socket_depth=tube.number("socket_depth"),
            collar_wall=tube.number("collar_wall"),
            tube_clearance=tube.number("clearance"),
            retention=tube.text("retention", RETENTIONS),
            set_screw=tube.text("set_screw"),
            set_screw_hole=tube.number("set_screw_hole"),
            set_screw_mass=tube.number("set_screw_mass"),
            pin_diameter=tube.number("pin_diameter"),
            pin_mass=tube.number("pin_mass"),
            glue_gap=tube.number("glue_gap"),
            print_material=printing.text("material"),
            print_density=printing.number("density"),
            bed=(float(bed[0]), float(bed[1]), float(bed[2])),
            infill=printing.number("infill", integer=True),
            walls=printing.number("walls", integer=True),
            line_width=printing.number("line_width"),
            layer_height=printing.number("layer_height"),
            strength=StrengthRules.read(path, raw),
            tube_material=stock.text("material"),
            tube_density=stock.number("density"),
            kerf=stock.number("kerf"),
            tube_yield=stock.number("yield_strength"),
        )


@dataclass(frozen=True)
class SegmentGeometry:
    """What one fabricated link needs, in mm in its link frame: x along the segment from its
    joint axis (x = 0) to the next (x = length), joint axes along y, the leg's plane at y = 0."""

    length: float
    tube_outer: float  # radius
    tube_inner: float  # radius
    proximal_actuator: tuple[float, float]  # (radius, half-length) of the actuator it bolts to
    distal_actuator: tuple[float, float] | None  # the next joint's actuator; None: a foot
    foot_radius: float | None
    foot_offset: float  # the foot's centre beside the leg's plane (y), where the description puts it
    proximal_torque: float  # N*m, the torque limit of the actuator it bolts to
    distal_torque: float | None  # N*m, the next joint's actuator's; None: a foot

    @property
    def ends(self) -> tuple[str, str]:
        return ("output", "foot" if self.foot_radius else "housing")


def bolt_positions(interface: Interface, at_x: float) -> list[tuple[float, float]]:
    """(x, z) of each bolt hole of an interface centred on the joint axis at x = at_x."""
    r = interface.bolt_circle_diameter / 2
    angles = (2 * math.pi * (k + 0.5) / interface.bolt_count for k in range(interface.bolt_count))
    return [(at_x + r * math.cos(a), r * math.sin(a)) for a in angles]


def segment_geometry(model: RobotModel, link: str) -> SegmentGeometry:
    """A fabricated link's geometry from the robot model: its length, its tube, the actuators at
    its two joints (or its foot)."""
    spec = model.description.link(link)
    outer, inner = (r * 1000 for r in next(p.size for p in spec.parts if p.shape == "tube"))
    driving = next(j for j in model.joints if j.child == link)
    following = next((j for j in model.joints if j.parent == link), None)
    feet = [(p.size[0] * 1000, p.origin[1] * 1000) for p in spec.parts if p.name == "foot"]

    def actuator(joint: Any) -> tuple[float, float]:
        return joint.actuator.radius * 1000, joint.actuator.length * 500

    return SegmentGeometry(
        length=model.link(link).length * 1000,
        tube_outer=outer,
        tube_inner=inner,
        proximal_actuator=actuator(driving),
        distal_actuator=None if feet else actuator(following),
        foot_radius=feet[0][0] if feet else None,
        foot_offset=feet[0][1] if feet else 0.0,
        proximal_torque=driving.actuator.effort_limit,
        distal_torque=None if feet else following.actuator.effort_limit,
    )
