"""export-parts: fabrication meshes for every leg segment of a design, a cut list / BOM and an
assembly preview. Geometry follows cad/leg_segment.toml (see cad/README.md); segment lengths,
tube diameters and the foot come from the robot model the simulation used.

Every part is built in millimetres along +x, joint axes along y, from manifold3d booleans
(through trimesh), so each mesh is a closed, outward-oriented 2-manifold.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import shutil
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from manifold3d import Manifold, Mesh, OpType

from coadapt_lab.errors import ConfigError, LabError
from coadapt_lab.resources import data_root, load_toml
from coadapt_lab.robots.designs import Design
from coadapt_lab.robots.model import RobotModel

SECTIONS = 64  # facets around a circle: hole volumes within 0.2 % of the true cylinder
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

    @classmethod
    def read(cls, path: Path, raw: dict[str, Any], kind: str) -> Interface:
        t = _Table(path, raw, f"interfaces.{kind}")
        interface = cls(
            kind, t.text("source"), t.number("plate_diameter"), t.number("thickness"),
            t.number("bolt_count", integer=True), t.number("bolt_circle_diameter"), t.number("bolt_hole_diameter"),
            t.number("counterbore_diameter"), t.number("counterbore_depth"), t.text("screw"), t.number("screw_length"),
            t.number("screw_mass"),
        )  # fmt: skip
        if interface.bolt_circle_diameter + interface.counterbore_diameter >= interface.plate_diameter:
            raise t.fail("bolt_circle_diameter", "a bolt circle whose counterbores fit inside plate_diameter")
        if interface.counterbore_depth >= interface.thickness:
            raise t.fail("counterbore_depth", f"less than thickness ({interface.thickness:g} mm)")
        if interface.counterbore_diameter <= interface.bolt_hole_diameter:
            raise t.fail("counterbore_diameter", "more than bolt_hole_diameter")
        return interface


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
    orientation: str
    tube_material: str
    tube_density: float
    kerf: float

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
            orientation=printing.text("orientation"),
            tube_material=stock.text("material"),
            tube_density=stock.number("density"),
            kerf=stock.number("kerf"),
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

    @property
    def ends(self) -> tuple[str, str]:
        return ("output", "foot" if self.foot_radius else "housing")


@dataclass(frozen=True)
class Part:
    name: str  # e.g. "front-upper"
    pair: str
    segment: str  # upper | lower
    quantity: int
    centre_to_centre: float  # mm, joint axis to joint axis (or to the foot centre)
    meshes: dict[str, trimesh.Trimesh]  # file stem -> mesh (one for solid, two for tube mode)
    cut_length: float | None  # mm of tube stock (tube mode)
    tube_span: tuple[float, float] | None  # mm, x of the tube's two ends in the segment (tube mode)
    mass: float  # kg, per segment as assembled: printed meshes' volumes, the stock tube, the fasteners
    overall_length: float  # mm, along the segment axis
    geometry: SegmentGeometry
    links: tuple[str, ...]  # the robot's links this part is
    fasteners: tuple[tuple[str, float, int, float], ...]  # (screw, length mm or 0, count, g each) per segment

    def fits_bed(self, bed: tuple[float, float, float]) -> bool:
        return all(_fits(mesh, bed) for mesh in self.meshes.values())


def _fits(mesh: trimesh.Trimesh, bed: tuple[float, float, float]) -> bool:
    return all(e <= b + 1e-9 for e, b in zip(sorted(mesh.extents), sorted(bed)))


# geometry --------------------------------------------------------------------------------------
# A segment is built as a tree of solids in manifold3d (trimesh's own boolean engine) and made a
# mesh once at the end, not converted to a trimesh and back at every step (bench/export_parts.py,
# same run: tube mode 1.71 -> 1.45 s on the stock design, 1.89 -> 1.57 s on a random one; solid
# mode unchanged at 1.2-1.4 s).
def as_solid(mesh: trimesh.Trimesh) -> Manifold:
    """A closed mesh as a manifold3d solid (for booleans and volumes)."""
    return Manifold(
        Mesh(
            vert_properties=np.asarray(mesh.vertices, dtype=np.float32),
            tri_verts=np.asarray(mesh.faces, dtype=np.uint32),
        )
    )


def _mesh(solid: Manifold) -> trimesh.Trimesh:
    out = solid.to_mesh()
    return trimesh.Trimesh(vertices=out.vert_properties[:, :3], faces=out.tri_verts, process=False)


def _cylinder(radius: float, start: Any, end: Any) -> Manifold:
    return as_solid(
        trimesh.creation.cylinder(
            radius=radius, segment=np.array([start, end], dtype=float), sections=SECTIONS
        )
    )


def _box(low: Any, high: Any) -> Manifold:
    low, high = np.asarray(low, float), np.asarray(high, float)
    return as_solid(trimesh.creation.box(extents=high - low).apply_translation((low + high) / 2))


def _sphere(radius: float, centre: Any) -> Manifold:
    return as_solid(trimesh.creation.icosphere(subdivisions=4, radius=radius).apply_translation(centre))


def _union(solids: list[Manifold]) -> Manifold:
    return Manifold.batch_boolean(solids, OpType.Add)


def _minus(solid: Manifold, cutters: list[Manifold]) -> Manifold:
    """`solid` less every cutter (united first: a hole and its counterbore overlap)."""
    return solid - _union(cutters) if cutters else solid


def bolt_positions(interface: Interface, at_x: float) -> list[tuple[float, float]]:
    """(x, z) of each bolt hole of an interface centred on the joint axis at x = at_x."""
    r = interface.bolt_circle_diameter / 2
    angles = (2 * math.pi * (k + 0.5) / interface.bolt_count for k in range(interface.bolt_count))
    return [(at_x + r * math.cos(a), r * math.sin(a)) for a in angles]


def _bracket(
    t: SegmentTemplate, interface: Interface, g: SegmentGeometry, distal: bool
) -> tuple[Manifold, list[Manifold], float]:
    """An interface plate flat on an actuator face, its tongue and the web down to the leg's
    plane; returns it, its drills (holes and counterbores) and the x where the web ends towards
    the beam. The proximal plate sits on the +y face (the driving actuator's output), the distal
    one on the -y face (the next actuator's housing)."""
    radius, half = g.distal_actuator if distal else g.proximal_actuator
    axis_x = g.length if distal else 0.0
    toward = -1.0 if distal else 1.0  # from the joint axis towards the beam
    side = -1.0 if distal else 1.0  # which actuator face
    face, outer = side * half, side * (half + interface.thickness)
    reach = radius + t.bracket_clearance + t.web_thickness  # the web's far side from the axis
    w = g.tube_outer
    y_low, y_high = sorted((face, outer))
    plate = _cylinder(interface.plate_diameter / 2, [axis_x, y_low, 0], [axis_x, y_high, 0])
    tongue = _box(
        [min(axis_x, axis_x + toward * reach), y_low, -w], [max(axis_x, axis_x + toward * reach), y_high, w]
    )
    web_x = sorted((axis_x + toward * (reach - t.web_thickness), axis_x + toward * reach))
    web_y = sorted((0.0, outer))
    web = _box([web_x[0], web_y[0], -w], [web_x[1], web_y[1], w])
    drills = []
    for x, z in bolt_positions(interface, axis_x):
        drills.append(_cylinder(interface.bolt_hole_diameter / 2, [x, y_low - 1, z], [x, y_high + 1, z]))
        bore_start = outer - side * interface.counterbore_depth
        drills.append(_cylinder(interface.counterbore_diameter / 2, [x, bore_start, z], [x, outer + side, z]))
    return _union([plate, tongue, web]), drills, axis_x + toward * reach


def solid_segment(t: SegmentTemplate, g: SegmentGeometry) -> trimesh.Trimesh:
    """One printed segment: an output bracket, a hollow beam on the leg's plane, and a housing
    bracket or the foot."""
    near, near_drills, start = _bracket(t, t.output, g, distal=False)
    bodies, drills = [near], list(near_drills)
    if g.foot_radius:
        end = g.length
        bodies.append(_sphere(g.foot_radius, [g.length, 0, 0]))
    else:
        far, far_drills, end = _bracket(t, t.housing, g, distal=True)
        bodies.append(far)
        drills += far_drills
    beam = _minus(
        _cylinder(g.tube_outer, [start, 0, 0], [end, 0, 0]),
        [_cylinder(g.tube_outer - t.solid_wall, [start - 1, 0, 0], [end + 1, 0, 0])],
    )
    return _mesh(_minus(_union([*bodies, beam]), drills))


def socket_bottoms(t: SegmentTemplate, g: SegmentGeometry) -> tuple[float, float]:
    """x of where the tube's ends stop in the proximal and distal sockets (tube mode)."""
    near = g.proximal_actuator[0] + t.bracket_clearance + t.web_thickness
    if g.foot_radius:
        return near, g.length - 0.5 * g.foot_radius
    assert g.distal_actuator is not None
    return near, g.length - (g.distal_actuator[0] + t.bracket_clearance + t.web_thickness)


def _socket(
    t: SegmentTemplate, g: SegmentGeometry, bottom: float, toward: float
) -> tuple[Manifold, list[Manifold]]:
    """A collar from a socket bottom at x = bottom along `toward`, with its bore and retention."""
    mouth = bottom + toward * t.socket_depth
    collar = _cylinder(g.tube_outer + t.collar_wall, [bottom, 0, 0], [mouth, 0, 0])
    fit = t.glue_gap if t.retention == "glue" else t.tube_clearance
    cutters = [_cylinder(g.tube_outer + fit / 2, [bottom, 0, 0], [mouth + toward, 0, 0])]
    middle = bottom + toward * t.socket_depth / 2
    top = g.tube_outer + t.collar_wall + 1
    if t.retention == "set-screw":
        cutters.append(_cylinder(t.set_screw_hole / 2, [middle, 0, 0], [middle, 0, top]))
    elif t.retention == "pin":
        cutters.append(_cylinder(t.pin_diameter / 2, [middle, 0, -top], [middle, 0, top]))
    return collar, cutters


def socketed_ends(t: SegmentTemplate, g: SegmentGeometry) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """Tube mode: the two printed ends, in the segment's frame (the tube runs between them)."""
    near_bottom, far_bottom = socket_bottoms(t, g)
    near, near_drills, _ = _bracket(t, t.output, g, distal=False)
    collar, cutters = _socket(t, g, near_bottom, 1.0)
    proximal = _minus(_union([near, collar]), near_drills + cutters)
    if g.foot_radius:
        far = _sphere(g.foot_radius, [g.length, 0, 0])
        far_drills: list[Manifold] = []
    else:
        far, far_drills, _ = _bracket(t, t.housing, g, distal=True)
    collar, cutters = _socket(t, g, far_bottom, -1.0)
    distal = _minus(_union([far, collar]), far_drills + cutters)
    return _mesh(proximal), _mesh(distal)


# parts of a design -----------------------------------------------------------------------------
def segment_geometry(model: RobotModel, link: str) -> SegmentGeometry:
    """A fabricated link's geometry from the robot model: its length, its tube, the actuators at
    its two joints (or its foot)."""
    spec = model.description.link(link)
    outer, inner = (r * 1000 for r in next(p.size for p in spec.parts if p.shape == "tube"))
    driving = next(j for j in model.joints if j.child == link)
    following = next((j for j in model.joints if j.parent == link), None)
    feet = [p.size[0] * 1000 for p in spec.parts if p.name == "foot"]

    def actuator(joint: Any) -> tuple[float, float]:
        return joint.actuator.radius * 1000, joint.actuator.length * 500

    return SegmentGeometry(
        length=model.link(link).length * 1000,
        tube_outer=outer,
        tube_inner=inner,
        proximal_actuator=actuator(driving),
        distal_actuator=None if feet else actuator(following),
        foot_radius=feet[0] if feet else None,
    )


def _screws(interface: Interface) -> tuple[str, float, int, float]:
    return (interface.screw, interface.screw_length, interface.bolt_count, interface.screw_mass)


def segment_masses(parts: list[Part]) -> dict[str, float]:
    """Fabricated link -> kg of its segment as assembled (the model takes it, `design as-built
    --mass` replaces it with a weighed one)."""
    return {link: p.mass for p in parts for link in p.links}


def design_parts(design: Design, robot: str, template: SegmentTemplate, mode: str) -> list[Part]:
    """One Part per distinct fabricated link (robot.toml `fabricated = true`): the same link of
    the limbs of one group (a left/right pair) is the same part (a mirrored leg takes it turned
    over), so Daisy's quantities are 2 each."""
    if mode not in MODES:
        raise LabError(f"--mode {mode!r}: expected one of {', '.join(MODES)}")
    model = RobotModel(design, robot)
    if not model.description.fabricated:
        raise LabError(
            f"robot {robot} has no fabricated links ({model.description.path} marks none `fabricated = true`): "
            "nothing to export"
        )
    same_part: dict[tuple[str, str], list[str]] = {}  # (group, link in the limb) -> links
    for spec in model.description.links:
        if spec.fabricated:
            local = spec.name.rpartition("/")[2]
            same_part.setdefault((spec.group or spec.limb or spec.name, local), []).append(spec.name)
    parts = []
    for (pair, segment), links in same_part.items():
        g = segment_geometry(model, links[0])
        name, n = f"{pair}-{segment}", len(links)
        fasteners = [_screws(template.output)]
        if not g.foot_radius:
            fasteners.append(_screws(template.housing))
        if mode == "solid":
            mesh = solid_segment(template, g)
            meshes = {f"{name}-x{n}": mesh}
            mass = mesh.volume * 1e-9 * template.print_density
            cut, span = None, None
        else:
            near_bottom, far_bottom = socket_bottoms(template, g)
            cut, span = far_bottom - near_bottom, (near_bottom, far_bottom)
            if cut <= 0:
                raise LabError(
                    f"{name}: a {g.length:.1f} mm segment is too short for tube mode; use --mode solid"
                )
            proximal, distal = socketed_ends(template, g)
            meshes = {f"{name}-proximal-x{n}": proximal, f"{name}-{g.ends[1]}-x{n}": distal}
            tube_volume = math.pi * (g.tube_outer**2 - g.tube_inner**2) * cut
            mass = (proximal.volume + distal.volume) * 1e-9 * template.print_density
            mass += tube_volume * 1e-9 * template.tube_density
            if template.retention == "set-screw":
                fasteners.append((template.set_screw, 0.0, 2, template.set_screw_mass))
            elif template.retention == "pin":
                fasteners.append(
                    (f"{template.pin_diameter:g} mm dowel pin through the tube", 0.0, 2, template.pin_mass)
                )
        mass += sum(count * grams for _, _, count, grams in fasteners) * 1e-3
        far = g.foot_radius or template.housing.plate_diameter / 2
        overall = g.length + template.output.plate_diameter / 2 + far
        parts.append(
            Part(
                name,
                pair,
                segment,
                n,
                g.length,
                meshes,
                cut,
                span,
                mass,
                overall,
                g,
                tuple(links),
                tuple(fasteners),
            )
        )
    return parts


# the bill of materials ---------------------------------------------------------------------------
def bill_of_materials(
    parts: list[Part], template: SegmentTemplate, model: RobotModel, mode: str
) -> dict[str, Any]:
    """What a workshop orders and makes for one design: printed parts, tube stock, fasteners,
    the joint-limit offsets the controller applies, and the assembly order."""
    printed = [
        {
            "file": stem,
            "part": p.name,
            "quantity": p.quantity,
            "material": template.print_material,
            "infill_percent": template.infill,
            "orientation": template.orientation,
            "mass_kg": round(mesh.volume * 1e-9 * template.print_density, 4),
            "fits_bed": p.fits_bed(template.bed),
        }
        for p in parts
        for stem, mesh in sorted(p.meshes.items())
    ]
    stock = [
        {
            "part": p.name,
            "profile": f"{2 * p.geometry.tube_outer:g} x {p.geometry.tube_outer - p.geometry.tube_inner:g} mm round tube",
            "material": template.tube_material,
            "cut_length_mm": round(p.cut_length, 2),
            "quantity": p.quantity,
        }
        for p in parts
        if p.cut_length is not None
    ]
    fasteners: dict[tuple[str, float], int] = {}
    for p in parts:
        for item, length, count, _ in p.fasteners:
            fasteners[(item, length)] = fasteners.get((item, length), 0) + count * p.quantity
    offsets = [
        {
            "parameter": parameter.name,
            "value_rad": value,
            "joints": [t.element for t in targets],
            "meaning": "software: the controller shifts these joints' limits by this much; nothing to build",
        }
        for parameter, targets, value in zip(
            model.design.space.parameters, model.design.space.targets, model.design.values
        )
        if targets[0].attribute == "offset"
    ]
    return {
        "mode": mode,
        "segments": [
            {
                "part": p.name,
                "pair": p.pair,
                "segment": p.segment,
                "quantity": p.quantity,
                "links": list(p.links),
                "ends": list(p.geometry.ends),
                "centre_to_centre_mm": round(p.centre_to_centre, 2),
                "overall_length_mm": round(p.overall_length, 2),
                "mass_kg": round(p.mass, 4),
            }
            for p in parts
        ],
        "printed": printed,
        "tube_stock": stock,
        "tube_stock_total_mm": round(
            sum((s["cut_length_mm"] + template.kerf) * s["quantity"] for s in stock), 1
        ),
        "fasteners": [
            {"item": item, "length_mm": length or None, "count": count}
            for (item, length), count in sorted(fasteners.items())
        ],
        "joint_limit_offsets": offsets,
        "interfaces": {i.kind: i.source for i in (template.output, template.housing)},
        "assembly_order": assembly_order(parts, template, mode),
    }


def assembly_order(parts: list[Part], template: SegmentTemplate, mode: str) -> list[str]:
    steps = []
    if mode == "tube":
        steps.append(f"Cut the tube stock to the cut lengths ({template.kerf:g} mm kerf per cut); deburr.")
        how = {
            "set-screw": f"tap each collar's hole and lock the tube with {template.set_screw}",
            "pin": f"drill the tube through each collar's {template.pin_diameter:g} mm hole and pin it",
            "glue": "glue the tube in (the bore leaves the adhesive's gap)",
        }[template.retention]
        steps.append(f"Push each tube into its proximal and distal ends, to the socket bottoms; {how}.")
    steps += [
        f"Bolt each segment's output plate (flat face down) to the output of the actuator that drives it, "
        f"with {template.output.bolt_count} x {template.output.screw} {template.output.screw_length:g} mm.",
        f"Bolt each upper segment's distal plate to the housing of the next actuator, with "
        f"{template.housing.bolt_count} x {template.housing.screw} {template.housing.screw_length:g} mm.",
        "A right-hand (mirrored) leg takes the same part turned over.",
        "Set the joint-limit offsets in the controller (software, listed below); then record the "
        "measured lengths with `coadapt-lab design as-built`.",
    ]
    return steps


def _bom_csv(bom: dict[str, Any]) -> bytes:
    """One row per item to make or order: kind, item, quantity, length, material, detail."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["kind", "item", "quantity", "length_mm", "material", "detail"])
    for row in bom["printed"]:
        writer.writerow(["printed", row["file"], row["quantity"], "", row["material"],
                         f"{row['infill_percent']}% infill; {row['mass_kg']} kg; fits bed: {'yes' if row['fits_bed'] else 'no'}"])  # fmt: skip
    for row in bom["tube_stock"]:
        writer.writerow(
            ["tube", row["part"], row["quantity"], row["cut_length_mm"], row["material"], row["profile"]]
        )
    for row in bom["fasteners"]:
        writer.writerow(["fastener", row["item"], row["count"], row["length_mm"] or "", "", ""])
    for row in bom["joint_limit_offsets"]:
        writer.writerow(
            [
                "software",
                row["parameter"],
                "",
                "",
                "",
                f"{row['value_rad']:+.4f} rad on {' '.join(row['joints'])}",
            ]
        )
    return buffer.getvalue().encode()


def _table(rows: list[dict[str, Any]], columns: list[str]) -> list[str]:
    def cell(value: Any) -> str:
        return (
            " / ".join(map(str, value))
            if isinstance(value, list)
            else "yes"
            if value is True
            else "no"
            if value is False
            else str(value)
        )

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    return lines + ["| " + " | ".join(cell(r[c]) for c in columns) + " |" for r in rows]


def _bom_md(bom: dict[str, Any], label: str, template: SegmentTemplate) -> bytes:
    lines = [
        f"# Parts for {label} ({bom['mode']} mode)",
        "",
        "Millimetres. Masses: printed parts from their meshes' volumes, tube from its stock, screws and pins from the template.",
        "",
    ]
    lines += [
        "## Segments",
        "",
        *_table(
            bom["segments"],
            ["part", "quantity", "ends", "centre_to_centre_mm", "overall_length_mm", "mass_kg"],
        ),
    ]
    lines += [
        "",
        f"## Printed parts ({template.print_material})",
        "",
        *_table(bom["printed"], ["file", "quantity", "infill_percent", "mass_kg", "fits_bed"]),
    ]
    lines += ["", f"Orientation: {template.orientation}."]
    if not all(r["fits_bed"] for r in bom["printed"]):
        lines += [
            f"Some parts do not fit the {' x '.join(f'{v:g}' for v in template.bed)} mm bed: use `--mode tube`."
        ]
    if bom["tube_stock"]:
        lines += [
            "",
            "## Tube stock",
            "",
            *_table(bom["tube_stock"], ["part", "profile", "cut_length_mm", "quantity"]),
        ]
        lines += [
            "",
            f"Order at least {bom['tube_stock_total_mm']:g} mm of {template.tube_material} ({template.kerf:g} mm kerf per cut).",
        ]
    lines += ["", "## Fasteners", "", *_table(bom["fasteners"], ["item", "length_mm", "count"])]
    if bom["joint_limit_offsets"]:
        lines += ["", "## Joint-limit offsets (software, nothing to build)", ""]
        lines += _table(bom["joint_limit_offsets"], ["parameter", "value_rad", "joints"])
    if bom["assembly_problems"]:
        lines += ["", "## Assembly check: problems", ""] + [
            f"- {problem}" for problem in bom["assembly_problems"]
        ]
    else:
        lines += [
            "",
            "Assembly check: the parts go together standing, clear of the actuators, and neighbouring legs do not meet in the commanded joint ranges (sampled poses).",
        ]
    lines += ["", "## Interfaces", ""] + [f"- {kind}: {source}" for kind, source in bom["interfaces"].items()]
    lines += ["", "## Assembly", ""] + [
        f"{i}. {step}" for i, step in enumerate(bom["assembly_order"], start=1)
    ]
    return ("\n".join(lines) + "\n").encode()


# files ------------------------------------------------------------------------------------------
def write_parts(
    design: Design,
    label: str,
    robot: str,
    out_dir: Path,
    fmt: str = "stl",
    mode: str = "solid",
    template: SegmentTemplate | None = None,
) -> tuple[list[Part], dict[str, Any]]:
    """Build everything and check the assembly first, then write into a temporary folder and swap
    it into place: an error writes nothing and a reader never sees half the parts. Returns the
    parts and the bill of materials (with the assembly check's problems)."""
    from coadapt_lab.fabrication.assembly import assembly_problems, assembly_scene

    if fmt not in FORMATS:
        raise LabError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if out_dir.exists() and not out_dir.is_dir():
        raise LabError(f"--out {out_dir}: is a file; expected a folder")
    template = template or SegmentTemplate.load()
    parts = design_parts(design, robot, template, mode)
    model = RobotModel(design, robot)
    bom = bill_of_materials(parts, template, model, mode)
    bom["assembly_problems"] = assembly_problems(model, parts, template)
    files = {
        f"{stem}.{fmt}": _mesh_bytes(mesh, fmt) for p in parts for stem, mesh in sorted(p.meshes.items())
    }
    files["bom.csv"] = _bom_csv(bom)
    files["bom.md"] = _bom_md(bom, label, template)
    files["bom.json"] = (json.dumps(bom, indent=1) + "\n").encode()
    files["assembly.glb"] = assembly_scene(model, parts).export(file_type="glb")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        for name, data in files.items():
            (staging / name).write_bytes(data)
        os.chmod(staging, 0o755)
        if out_dir.exists():
            old = out_dir.with_name(f".{out_dir.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(out_dir, old)
            os.replace(staging, out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(staging, out_dir)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return parts, bom


def _mesh_bytes(mesh: trimesh.Trimesh, fmt: str) -> bytes:
    data = mesh.export(file_type=fmt)
    data = data if isinstance(data, bytes) else data.encode()
    return _deterministic_3mf(data) if fmt == "3mf" else data


def _deterministic_3mf(data: bytes) -> bytes:
    """trimesh writes random production-extension UUIDs; derive them from the content instead,
    so the same design gives the same bytes."""
    source = zipfile.ZipFile(io.BytesIO(data))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as target:
        for info in source.infolist():
            content = source.read(info)
            if info.filename.endswith(".model"):
                content = _content_uuids(content)
            target.writestr(info, content)
    return buffer.getvalue()


def _content_uuids(model_xml: bytes) -> bytes:
    digest = hashlib.sha256(re.sub(rb'UUID="[^"]*"', b"", model_xml)).hexdigest()
    parts = re.split(rb'UUID="[^"]*"', model_xml)
    uuids = [
        f'UUID="{uuid.uuid5(uuid.NAMESPACE_URL, f"{digest}/{i}")}"'.encode() for i in range(len(parts) - 1)
    ]
    return b"".join(part + (uuids[i] if i < len(uuids) else b"") for i, part in enumerate(parts))
