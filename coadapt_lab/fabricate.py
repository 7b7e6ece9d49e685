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

from coadapt_lab.designs import Design
from coadapt_lab.errors import ConfigError, LabError
from coadapt_lab.resources import data_root, load_toml
from coadapt_lab.robot import RobotModel
from coadapt_lab.robot_meshes import posed_scene

SECTIONS = 64  # facets around a circle: hole volumes within 0.2 % of the true cylinder
MODES = ("solid", "tube")
FORMATS = ("stl", "3mf")


@dataclass(frozen=True)
class SegmentTemplate:
    """cad/leg_segment.toml, validated; lengths in mm, densities in kg/m^3."""

    plate_diameter: float
    thickness: float
    bolt_count: int
    bolt_circle_diameter: float
    bolt_hole_diameter: float
    collar_wall: float
    socket_depth: float
    print_material: str
    print_density: float
    bed: tuple[float, float, float]
    tube_material: str
    tube_density: float

    @classmethod
    def load(cls, path: Path | None = None) -> SegmentTemplate:
        path = path or data_root() / "cad" / "leg_segment.toml"
        raw = load_toml(path)

        def number(section: str, key: str, integer: bool = False) -> Any:
            value = raw.get(section, {}).get(key)
            if value is None:
                raise ConfigError(f"{path}: [{section}] {key} is missing")
            if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
                raise ConfigError(
                    f"{path}: [{section}] {key} = {value!r}: expected {'an integer' if integer else 'a number'}"
                )
            if value <= 0:
                raise ConfigError(f"{path}: [{section}] {key} = {value!r}: expected a positive value")
            return value if integer else float(value)

        bed = raw.get("print", {}).get("bed")
        if not (
            isinstance(bed, list)
            and len(bed) == 3
            and all(isinstance(v, (int, float)) and v > 0 for v in bed)
        ):
            raise ConfigError(f"{path}: [print] bed = {bed!r}: expected three positive sizes in mm")
        template = cls(
            plate_diameter=number("interface", "plate_diameter"),
            thickness=number("interface", "thickness"),
            bolt_count=number("interface", "bolt_count", integer=True),
            bolt_circle_diameter=number("interface", "bolt_circle_diameter"),
            bolt_hole_diameter=number("interface", "bolt_hole_diameter"),
            collar_wall=number("interface", "collar_wall"),
            socket_depth=number("interface", "socket_depth"),
            print_material=str(raw.get("print", {}).get("material", "printed")),
            print_density=number("print", "density"),
            bed=(float(bed[0]), float(bed[1]), float(bed[2])),
            tube_material=str(raw.get("tube_stock", {}).get("material", "tube stock")),
            tube_density=number("tube_stock", "density"),
        )
        if template.bolt_circle_diameter + template.bolt_hole_diameter >= template.plate_diameter:
            raise ConfigError(
                f"{path}: [interface] the bolt circle and its holes must fit inside plate_diameter"
            )
        return template


@dataclass(frozen=True)
class Part:
    name: str  # e.g. "front-upper"
    pair: str
    segment: str  # upper | lower
    quantity: int
    centre_to_centre: float  # mm, joint axis to joint axis (or to the foot centre)
    meshes: dict[str, trimesh.Trimesh]  # file stem -> mesh (one for solid, two for tube mode)
    cut_length: float | None  # mm of tube stock (tube mode)
    mass: float  # kg, estimated, per segment
    overall_length: float  # mm, along the segment axis

    def fits_bed(self, bed: tuple[float, float, float]) -> bool:
        return all(_fits(mesh, bed) for mesh in self.meshes.values())


def _fits(mesh: trimesh.Trimesh, bed: tuple[float, float, float]) -> bool:
    return all(e <= b + 1e-9 for e, b in zip(sorted(mesh.extents), sorted(bed)))


# geometry --------------------------------------------------------------------------------------
def _cylinder(radius: float, start: np.ndarray, end: np.ndarray) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=radius, segment=np.array([start, end]), sections=SECTIONS)


def _x(value: float) -> np.ndarray:
    return np.array([value, 0.0, 0.0])


def interface_plate(t: SegmentTemplate, at_x: float, holes: bool = True) -> trimesh.Trimesh:
    """The round plate on the joint axis at x = at_x, normal along y, with its bolt holes."""
    half = t.thickness / 2
    plate = _cylinder(t.plate_diameter / 2, np.array([at_x, -half, 0]), np.array([at_x, half, 0]))
    if not holes:
        return plate
    drills = [
        _cylinder(
            t.bolt_hole_diameter / 2,
            np.array([at_x + r * math.cos(a), -half - 1, r * math.sin(a)]),
            np.array([at_x + r * math.cos(a), half + 1, r * math.sin(a)]),
        )
        for r in [t.bolt_circle_diameter / 2]
        for a in (2 * math.pi * (k + 0.5) / t.bolt_count for k in range(t.bolt_count))
    ]
    return plate.difference(trimesh.util.concatenate(drills), engine="manifold")


def hole_volume(t: SegmentTemplate) -> float:
    """mm^3 the bolt holes take out of one plate (of the faceted cylinders used)."""
    r = t.bolt_hole_diameter / 2
    polygon_area = 0.5 * SECTIONS * r * r * math.sin(2 * math.pi / SECTIONS)
    return t.bolt_count * polygon_area * t.thickness


def solid_segment(
    t: SegmentTemplate, length: float, tube_outer: float, foot_radius: float | None
) -> trimesh.Trimesh:
    """One printed segment: interface at x = 0, tube to x = length, then an interface or the foot."""
    parts = [interface_plate(t, 0.0), _cylinder(tube_outer, _x(0.0), _x(length))]
    if foot_radius is None:
        parts.append(interface_plate(t, length))
    else:
        parts.append(
            trimesh.creation.icosphere(subdivisions=4, radius=foot_radius).apply_translation(_x(length))
        )
    return trimesh.boolean.union(parts, engine="manifold")


def socketed_end(
    t: SegmentTemplate, tube_outer: float, foot_radius: float | None
) -> tuple[trimesh.Trimesh, float]:
    """Tube mode: a printed interface (or foot) with a socket along +x for the tube stock, built
    at x = 0; returns it and the distance from its axis to where the tube's end stops."""
    stop = t.plate_diameter / 2 if foot_radius is None else foot_radius * 0.5
    collar_end = stop + t.socket_depth
    body = [
        interface_plate(t, 0.0)
        if foot_radius is None
        else trimesh.creation.icosphere(subdivisions=4, radius=foot_radius),
        _cylinder(tube_outer + t.collar_wall, _x(0.0), _x(collar_end)),
    ]
    socket = _cylinder(tube_outer, _x(stop), _x(collar_end + 1))
    end = trimesh.boolean.union(body, engine="manifold").difference(socket, engine="manifold")
    return end, stop


def _mirror_x(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The same end facing -x (the far end of a segment), still outward-oriented."""
    flipped = mesh.copy()
    flipped.apply_transform(trimesh.transformations.rotation_matrix(math.pi, [0, 0, 1]))
    return flipped


# parts of a design -----------------------------------------------------------------------------
def design_parts(design: Design, robot: str, template: SegmentTemplate, mode: str) -> list[Part]:
    """One Part per distinct fabricated link (robot.toml `fabricated = true`): the same link of
    the limbs of one group (a left/right pair) is the same part (it is symmetric about its x-z
    plane), so Daisy's quantities are 2 each. A link's tube and foot come from its parts."""
    if mode not in MODES:
        raise LabError(f"--mode {mode!r}: expected one of {', '.join(MODES)}")
    description = RobotModel(design, robot).description
    if not description.fabricated:
        raise LabError(
            f"robot {robot} has no fabricated links ({description.path} marks none `fabricated = true`): "
            "nothing to export"
        )
    model = RobotModel(design, robot)
    same_part: dict[tuple[str, str], list[str]] = {}  # (group, link in the limb) -> links
    for spec in model.description.links:
        if spec.fabricated:
            local = spec.name.rpartition("/")[2]
            same_part.setdefault((spec.group or spec.limb or spec.name, local), []).append(spec.name)
    parts = []
    for (pair, segment), legs in same_part.items():
        spec = model.description.link(legs[0])
        tube_outer, tube_inner = (r * 1000 for r in next(p.size for p in spec.parts if p.shape == "tube"))
        feet = [p.size[0] * 1000 for p in spec.parts if p.name == "foot"]
        length = model.link(legs[0]).length * 1000
        foot_radius = feet[0] if feet else None
        name = f"{pair}-{segment}"
        far = foot_radius if foot_radius else template.plate_diameter / 2
        overall = length + template.plate_diameter / 2 + far
        if mode == "solid":
            mesh = solid_segment(template, length, tube_outer, foot_radius)
            meshes = {f"{name}-x{len(legs)}": mesh}
            mass = mesh.volume * 1e-9 * template.print_density
            cut = None
        else:
            near, near_stop = socketed_end(template, tube_outer, None)
            far_end, far_stop = socketed_end(template, tube_outer, foot_radius)
            cut = length - near_stop - far_stop
            if cut <= 0:
                raise LabError(
                    f"{name}: a {length:.1f} mm segment is too short for tube mode; use --mode solid"
                )
            meshes = {
                f"{name}-proximal-x{len(legs)}": near,
                f"{name}-{'foot' if foot_radius else 'distal'}-x{len(legs)}": _mirror_x(far_end),
            }
            tube_volume = math.pi * (tube_outer**2 - tube_inner**2) * cut
            mass = (
                near.volume + far_end.volume
            ) * 1e-9 * template.print_density + tube_volume * 1e-9 * template.tube_density
        parts.append(Part(name, pair, segment, len(legs), length, meshes, cut, mass, overall))
    return parts


# files ------------------------------------------------------------------------------------------
def bom_rows(parts: list[Part], template: SegmentTemplate) -> list[dict[str, Any]]:
    return [
        {
            "part": p.name,
            "leg pair": p.pair,
            "quantity": p.quantity,
            "centre-to-centre (mm)": round(p.centre_to_centre, 2),
            "overall length (mm)": round(p.overall_length, 2),
            "tube cut length (mm)": "" if p.cut_length is None else round(p.cut_length, 2),
            "estimated mass (kg)": round(p.mass, 4),
            "fits printer bed": "yes" if p.fits_bed(template.bed) else "no",
            "files": " ".join(sorted(p.meshes)),
        }
        for p in parts
    ]


def _bom_csv(rows: list[dict[str, Any]]) -> bytes:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue().encode()


def _bom_md(rows: list[dict[str, Any]], label: str, mode: str, template: SegmentTemplate) -> bytes:
    header = list(rows[0])
    lines = [
        f"# Parts for {label} ({mode} mode)",
        "",
        f"Printed in {template.print_material}; tube stock {template.tube_material}. Millimetres.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    lines += ["| " + " | ".join(str(r[h]) for h in header) + " |" for r in rows]
    if any(r["fits printer bed"] == "no" for r in rows):
        lines += [
            "",
            f"Some parts do not fit the {' x '.join(f'{v:g}' for v in template.bed)} mm bed: "
            "use `--mode tube` to print only the ends and cut the tube from stock.",
        ]
    return ("\n".join(lines) + "\n").encode()


def write_parts(
    design: Design,
    label: str,
    robot: str,
    out_dir: Path,
    fmt: str = "stl",
    mode: str = "solid",
    template: SegmentTemplate | None = None,
) -> tuple[list[Part], list[dict[str, Any]]]:
    """Build everything first, then write into a temporary folder and swap it into place: an
    error writes nothing and a reader never sees half the parts."""
    if fmt not in FORMATS:
        raise LabError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if out_dir.exists() and not out_dir.is_dir():
        raise LabError(f"--out {out_dir}: is a file; expected a folder")
    template = template or SegmentTemplate.load()
    parts = design_parts(design, robot, template, mode)
    rows = bom_rows(parts, template)
    model = RobotModel(design, robot)
    files = {
        f"{stem}.{fmt}": _mesh_bytes(mesh, fmt) for p in parts for stem, mesh in sorted(p.meshes.items())
    }
    files["bom.csv"] = _bom_csv(rows)
    files["bom.md"] = _bom_md(rows, label, mode, template)
    files["assembly.glb"] = posed_scene(model, model.stand_pose).export(file_type="glb")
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
    return parts, rows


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
