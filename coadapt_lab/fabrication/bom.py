"""The bill of materials of a design's parts: quantities, print and tube cut lists, screws and
the assembly order, as CSV, Markdown and JSON."""

from __future__ import annotations

import csv
import hashlib
import io
from typing import Any

import numpy as np
import trimesh

from coadapt_lab.fabrication.parts import Part
from coadapt_lab.fabrication.printing import print_pose, supports
from coadapt_lab.fabrication.strength import screw_torque
from coadapt_lab.fabrication.template import SegmentTemplate
from coadapt_lab.robots.model import RobotModel


def bill_of_materials(
    parts: list[Part], template: SegmentTemplate, model: RobotModel, mode: str
) -> dict[str, Any]:
    """What a workshop orders and makes for one design: printed parts, tube stock, fasteners,
    the joint-limit offsets the controller applies, and the assembly order."""
    printed = [_printed(p, stem, mesh, template) for p in parts for stem, mesh in sorted(p.meshes.items())]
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
        # N*m per screw, at most: the printed plate under the heads limits the preload (strength.py)
        "screw_torque_nm": {
            i.kind: round(screw_torque(i, template), 3) for i in (template.output, template.housing)
        },
        "assembly_order": assembly_order(parts, template, mode),
    }


def _printed(part: Part, stem: str, mesh: trimesh.Trimesh, template: SegmentTemplate) -> dict[str, Any]:
    """One printed file's BOM row: what it is for, how to print it as it lies, its mass and shape."""
    pose, face_area = print_pose(mesh)
    return {
        "file": stem,
        "part": part.name,
        "quantity": part.quantity,
        "legs": [link.partition("/")[0] for link in part.links],  # one print for each
        "material": template.print_material,
        "infill_percent": template.infill,
        "walls": template.walls,
        "layer_height_mm": template.layer_height,
        "supports": supports(mesh.copy().apply_transform(pose)),
        "orientation": f"on its largest flat face ({face_area:.0f} mm^2), as the file lies",
        "mass_kg": round(mesh.volume * 1e-9 * template.print_density, 4),
        "fits_bed": part.fits_bed(template.bed),
        "shape_sha256": shape_hash(mesh),
    }


def shape_hash(mesh: trimesh.Trimesh) -> str:
    """The part's shape wherever it sits (its corner moved to the origin, to 0.1 um): equal for
    two prints that come out the same, so a part a built design already has is printed once."""
    vertices = np.round(mesh.vertices - mesh.bounds[0], 4) + 0.0  # + 0.0: no negative zeros
    digest = hashlib.sha256(vertices.astype("<f8").tobytes())
    digest.update(np.asarray(mesh.faces, dtype="<i8").tobytes())
    return digest.hexdigest()


def reuse_from_built(bom: dict[str, Any], built: dict[str, Any], built_label: str) -> dict[str, Any]:
    """What of this design's BOM the built design's already is: printed parts of the same shape
    and tubes of the same profile and cut, with what printing and cutting only the rest saves."""
    built_prints = {row.get("shape_sha256"): row for row in built.get("printed", [])}
    printed = [
        {"file": row["file"], "same_as": built_prints[row["shape_sha256"]]["file"],
         "quantity": min(row["quantity"], built_prints[row["shape_sha256"]]["quantity"]), "mass_kg": row["mass_kg"]}
        for row in bom["printed"]
        if row["shape_sha256"] in built_prints
    ]  # fmt: skip
    built_tubes = {(t["profile"], t["cut_length_mm"]): t for t in built.get("tube_stock", [])}
    tubes = [
        {"part": t["part"], "cut_length_mm": t["cut_length_mm"],
         "quantity": min(t["quantity"], built_tubes[(t["profile"], t["cut_length_mm"])]["quantity"])}
        for t in bom["tube_stock"]
        if (t["profile"], t["cut_length_mm"]) in built_tubes
    ]  # fmt: skip
    return {
        "from": built_label,
        "printed": printed,
        "tube_stock": tubes,
        "prints_reused": sum(r["quantity"] for r in printed),
        "prints_needed": sum(r["quantity"] for r in bom["printed"]) - sum(r["quantity"] for r in printed),
        "filament_kg_saved": round(sum(r["quantity"] * r["mass_kg"] for r in printed), 4),
        "cuts_reused": sum(t["quantity"] for t in tubes),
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
    output, housing = template.output, template.housing
    steps += [
        f"Bolt each segment's output plate (flat face down) to the output of the actuator that drives it, "
        f"with {output.bolt_count} x {output.screw} {output.screw_length:g} mm, each tightened to at most "
        f"{screw_torque(output, template):.2f} N*m (more crushes the printed plate under the head).",
        f"Bolt each upper segment's distal plate to the housing of the next actuator, with "
        f"{housing.bolt_count} x {housing.screw} {housing.screw_length:g} mm, each tightened to at most "
        f"{screw_torque(housing, template):.2f} N*m.",
        "A right-hand (mirrored) leg takes the same part turned over.",
        "Set the joint-limit offsets in the controller (software, listed above); then record the "
        "measured lengths with `coadapt-lab design as-built`.",
    ]
    return steps


def bom_csv(bom: dict[str, Any]) -> bytes:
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
            else "-"
            if value is None
            else str(value)
        )

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    return lines + ["| " + " | ".join(cell(r[c]) for c in columns) + " |" for r in rows]


def bom_md(bom: dict[str, Any], label: str, template: SegmentTemplate) -> bytes:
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
        *_table(
            bom["printed"],
            [
                "file",
                "quantity",
                "legs",
                "infill_percent",
                "walls",
                "layer_height_mm",
                "supports",
                "mass_kg",
                "fits_bed",
            ],
        ),
    ]
    lines += [
        "",
        "Orientation: each file lies on its largest flat face on z = 0 (a face the part rests on whole): "
        "print it as it comes, no rotation in the slicer.",
    ]
    reuse = bom.get("reuse")
    if reuse:
        lines += [
            "",
            f"## Already built: the parts of {reuse['from']} to reuse",
            "",
            f"{reuse['prints_reused']} of {reuse['prints_reused'] + reuse['prints_needed']} prints are the shape of a "
            f"part {reuse['from']} has (print only the other {reuse['prints_needed']}: {reuse['filament_kg_saved']:g} kg "
            f"of filament saved), and {reuse['cuts_reused']} tube cuts its length:",
            "",
            *_table(reuse["printed"], ["file", "same_as", "quantity"]),
        ]
        if reuse["tube_stock"]:
            lines += ["", *_table(reuse["tube_stock"], ["part", "cut_length_mm", "quantity"])]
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
    strength = bom["strength"]
    lines += [
        "",
        "## Strength",
        "",
        f"Every section against its actuator's torque limit at a safety factor of {strength['safety_factor']:g}, "
        f"the walls ({strength['walls']}) carrying it: {', '.join(f'{k} {v:g} MPa' for k, v in strength['allowable_mpa'].items())} "
        f"({strength['source']}). A margin below 0 is weaker than that (fabrication/strength.py).",
        "",
        *_table(strength["sections"], ["file", "section", "stress_mpa", "allowable_mpa", "margin"]),
    ]
    lines += ["", "## Interfaces", ""] + [f"- {kind}: {source}" for kind, source in bom["interfaces"].items()]
    lines += ["", "## Assembly", ""] + [
        f"{i}. {step}" for i, step in enumerate(bom["assembly_order"], start=1)
    ]
    return ("\n".join(lines) + "\n").encode()
