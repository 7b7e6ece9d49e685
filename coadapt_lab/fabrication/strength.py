"""Does each printed part hold what its actuators can apply? (issue 37) A hand check of the
sections that carry a joint's torque from an actuator's face into the beam, and of the sockets
in tube mode, against the template's allowable stresses at its safety factor
(cad/leg_segment.toml [strength]). The print's walls carry the load: below 100 % infill the
infill is counted as carrying nothing, which is conservative at any infill.

For an end bolted to an actuator whose torque limit is T (the robot description's effort_limit),
in the segment's frame (the beam along x, joint axes along y; fabrication/solids.py):
- the web, from the plate's arm down to the beam, is twisted by T about its length (y): its
  section is the web's thickness along x by the beam's height along z; as the walls' closed
  thin-walled tube, tau = T / (2 A_m t_w) (Bredt), or solid at 100 % infill,
  tau = T / (alpha b t^2) (Roark's rectangle);
- the tongue, the plate's arm along x towards the web, is bent by T: sigma = T / S over the
  plate's thickness (y) by the beam's height (z), S of its walls (or solid);
- the plate's bolts share T on their circle: each of n at radius r bears T / (n r) over the
  hole's diameter times the plate under the counterbore;
- in solid mode the printed beam, a round tube of the template's wall, bent by T at the joint:
  sigma = T / S, S = pi (D^4 - d^4) / (32 D) (its print is as solid as the wall; in tube mode the
  beam is the stock aluminium tube, checked below);
- in tube mode, a socket takes the beam's bending moment into its collar over its depth L:
  bearing 6 M / (D L^2), M = T at a joint end; at the foot, the whole robot's weight on the foot
  times its lever to the socket's mouth (a landing on one foot); and the stock tube itself is
  bent by the larger of those moments, sigma = M / S, against its metal's yield strength
  ([tube_stock] yield_strength).
The screws' tightening torque follows from the plate under their heads (`screw_torque`).
A section's margin is allowable / (safety factor x stress) - 1: below 0 it is weaker than the
template asks.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coadapt_lab.fabrication.parts import Part
from coadapt_lab.fabrication.solids import socket_bottoms
from coadapt_lab.fabrication.template import Interface, SegmentTemplate

GRAVITY = 9.81  # m/s^2
# Roark's rectangle in torsion, tau_max = T / (alpha b t^2), b >= t: alpha against b / t
ROARK_RATIO = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 10.0, 1e9)
ROARK_ALPHA = (0.208, 0.231, 0.246, 0.258, 0.267, 0.282, 0.291, 0.299, 0.312, 0.333)


def solid_torsion_stress(torque: float, b: float, t: float) -> float:
    """Peak shear (MPa) of a solid b x t rectangle (mm) twisted by `torque` (N*mm)."""
    b, t = max(b, t), min(b, t)
    alpha = float(np.interp(b / t, ROARK_RATIO, ROARK_ALPHA))
    return torque / (alpha * b * t * t)


def _torsion_stress(torque: float, b: float, t: float, wall: float | None) -> float:
    """Peak shear (MPa) of a b x t section (mm): its walls' closed tube (Bredt), or solid."""
    if wall is None or 2 * wall >= min(b, t):
        return solid_torsion_stress(torque, b, t)
    enclosed = (b - wall) * (t - wall)
    return torque / (2 * enclosed * wall)


def _bending_stress(moment: float, width: float, height: float, wall: float | None) -> float:
    """Peak bending stress (MPa) of a width x height section (mm) bent across its height."""
    inertia = width * height**3 / 12
    if wall is not None and 2 * wall < min(width, height):
        inertia -= (width - 2 * wall) * (height - 2 * wall) ** 3 / 12
    return moment / (inertia / (height / 2))


def check_part(part: Part, template: SegmentTemplate, mode: str, robot_weight: float) -> list[dict[str, Any]]:
    """Every checked section of one part (each of its ends), with its stress, allowable and margin."""
    g, rules = part.geometry, template.strength
    wall = None if template.infill >= 100 else template.walls * template.line_width
    files = list(part.meshes)  # the proximal end's file first (one file for both in solid mode)
    proximal_file, distal_file = files[0], files[-1]
    height = 2 * g.tube_outer  # the web's and tongue's extent along z
    rows: list[dict[str, Any]] = []

    def add(file: str, section: str, load: str, stress: float, allowable: float, fix: str) -> None:
        margin = allowable / (rules.safety_factor * stress) - 1.0
        rows.append(
            {
                "file": file, "part": part.name, "section": section, "load": load,
                "stress_mpa": round(stress, 2), "allowable_mpa": allowable, "margin": round(margin, 3),
                "fix": fix,
            }
        )  # fmt: skip

    ends: list[tuple[str, str, Interface, float]] = [
        ("proximal", proximal_file, template.output, g.proximal_torque)
    ]
    if g.distal_torque is not None:
        ends.append(("distal", distal_file, template.housing, g.distal_torque))
    for end, file, interface, torque_nm in ends:
        torque, load = torque_nm * 1000.0, f"{torque_nm:g} N*m, the {end} actuator's torque limit"
        add(
            file, f"{end} web (torsion)", load,
            _torsion_stress(torque, height, template.web_thickness, wall), rules.shear,
            "[bracket] web_thickness, [print] walls or infill = 100",
        )  # fmt: skip
        add(
            file, f"{end} tongue (bending)", load,
            _bending_stress(torque, interface.thickness, height, wall), rules.tensile,
            f"[interfaces.{interface.kind}] thickness, [print] walls or infill = 100",
        )  # fmt: skip
        per_bolt = torque / (interface.bolt_count * interface.bolt_circle_diameter / 2)
        under_head = interface.thickness - interface.counterbore_depth
        add(
            file, f"{end} plate (bolt bearing)", load,
            per_bolt / (interface.bolt_hole_diameter * under_head), rules.bearing,
            f"[interfaces.{interface.kind}] bolt_circle_diameter, bolt_count, thickness",
        )  # fmt: skip
    if mode == "solid":  # the printed beam itself, bent by the joint's torque where it leaves the joint
        outer = 2 * g.tube_outer
        inner = outer - 2 * template.solid_wall
        modulus = np.pi * (outer**4 - inner**4) / (32 * outer)
        add(
            proximal_file, "beam (bending)", f"{g.proximal_torque:g} N*m, the proximal actuator's torque limit",
            g.proximal_torque * 1000.0 / modulus, rules.tensile, "[solid] wall",
        )  # fmt: skip
    if mode == "tube":
        depth, diameter = template.socket_depth, 2 * g.tube_outer
        sockets = [
            (end, file, torque_nm * 1000.0, f"the {end} actuator's torque limit")
            for end, file, _, torque_nm in ends
        ]
        if g.distal_torque is None:  # the robot's weight on this foot, at its lever to the socket's mouth
            lever = g.length - (socket_bottoms(template, g)[1] - depth)
            sockets.append(("foot", distal_file, robot_weight * lever, "the robot's weight on this foot"))
        for end, file, moment, why in sockets:
            add(
                file, f"{end} socket (bearing)", f"{moment / 1000:.3g} N*m, {why}",
                6 * moment / (diameter * depth**2), rules.bearing, "[tube] socket_depth",
            )  # fmt: skip
        # the stock tube, bent where the larger moment enters it (listed with the proximal end's file)
        _, _, moment, why = max(sockets, key=lambda socket: socket[2])
        inner = 2 * g.tube_inner
        modulus = np.pi * (diameter**4 - inner**4) / (32 * diameter)
        add(
            proximal_file, "tube (bending)", f"{moment / 1000:.3g} N*m, {why}",
            moment / modulus, template.tube_yield, "the tube's diameters (robot.toml) or [tube_stock] material",
        )  # fmt: skip
    return rows


def screw_torque(interface: Interface, template: SegmentTemplate) -> float:
    """The most torque (N*m) to tighten one of an interface's screws with: the preload
    F = T / (K d) may press the printed plate under the head with at most its bearing allowable
    over the safety factor (a harder pull crushes the plate and the joint loosens)."""
    rules = template.strength
    area = np.pi / 4 * (interface.screw_head_diameter**2 - interface.bolt_hole_diameter**2)
    preload = rules.bearing * area / rules.safety_factor  # N
    return float(rules.nut_factor * preload * interface.screw_diameter / 1000.0)


def strength_report(
    parts: list[Part], template: SegmentTemplate, mode: str, robot_mass: float
) -> dict[str, Any]:
    """The BOM's `strength`: the rules it was checked to and every part's sections."""
    rules = template.strength
    sections = [row for p in parts for row in check_part(p, template, mode, robot_mass * GRAVITY)]
    return {
        "safety_factor": rules.safety_factor,
        "allowable_mpa": {"tensile": rules.tensile, "shear": rules.shear, "bearing": rules.bearing},
        "source": rules.source,
        "walls": template.walls,
        "infill_percent": template.infill,
        "sections": sections,
        "weakest": min(sections, key=lambda row: row["margin"]) if sections else None,
    }


def strength_problems(report: dict[str, Any]) -> list[str]:
    """One line per part with sections below the safety factor: how many, the weakest with its
    stress, load, allowable and margin, and the template's parameters that would strengthen it."""
    weak: dict[str, list[dict[str, Any]]] = {}
    for row in report["sections"]:
        if row["margin"] < 0:
            weak.setdefault(row["part"], []).append(row)
    lines = []
    for part, rows in weak.items():
        row = min(rows, key=lambda r: r["margin"])
        others = f" and {len(rows) - 1} more (bom.md lists every section)" if len(rows) > 1 else ""
        lines.append(
            f"{part}: {row['section']} of {row['file']}: {row['stress_mpa']:g} MPa under {row['load']}, "
            f"{row['allowable_mpa']:g} MPa allowable at a safety factor of {report['safety_factor']:g} "
            f"(margin {row['margin']:+.2f}){others}; stronger with {row['fix']}"
        )
    return lines
