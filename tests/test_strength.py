"""The strength check of export-parts (issue 37 item 1): each printed section against the torque
limit of the actuator it bolts to. One section's figure is held to an independent calculation
on the exported mesh itself (the exact torsion series on the section cut from it, not the
check's table);
the margins follow the template's parameters; export-parts names each weak part, its weakest
section and what would strengthen it, and --json carries every section."""

import json
from dataclasses import replace

import numpy as np
import pytest
import trimesh
from conftest import assert_user_error, run_cli

from coadapt_lab.fabrication.parts import design_parts
from coadapt_lab.fabrication.strength import check_part, strength_problems, strength_report
from coadapt_lab.fabrication.template import SegmentTemplate
from coadapt_lab.resources import data_root
from coadapt_lab.robots.designs import DesignSpace

TEMPLATE = SegmentTemplate.load()
STOCK = DesignSpace.for_robot("daisy").original()


def rectangle_peak_shear(torque: float, b: float, t: float, terms: int = 50) -> float:
    """Peak shear (MPa) of a solid b x t rectangle (mm, b >= t) twisted by `torque` (N*mm), from
    the exact series of Saint-Venant's solution (Timoshenko & Goodier, Theory of Elasticity,
    section 109), not from a table: tau = T / (k2 b t^2), k2 = k1 / k."""
    odd = np.arange(1, 2 * terms, 2, dtype=float)
    ratio = np.pi * b / (2 * t)
    k = 1 - 8 / np.pi**2 * np.sum(1 / (odd**2 * np.cosh(odd * ratio)))
    k1 = (1 - 192 / np.pi**5 * (t / b) * np.sum(np.tanh(odd * ratio) / odd**5)) / 3
    return torque / (k1 / k * b * t * t)


def test_the_web_torsion_agrees_with_the_exact_solution_on_the_section_cut_from_the_mesh():
    solid = replace(TEMPLATE, infill=100)  # a solid section: the hand formula is Roark's rectangle
    part = next(p for p in design_parts(STOCK, "daisy", solid, "solid") if p.name == "front-upper")
    mesh = part.meshes["front-upper"]
    # the proximal web, cut across its length (y) between the beam (15 mm) and the plate (37.5 mm)
    lines = trimesh.intersections.mesh_plane(mesh, plane_normal=[0, 1, 0], plane_origin=[0, 26.0, 0])
    thickness, height = np.ptp(lines[:, :, 0]), np.ptp(lines[:, :, 2])  # measured on the mesh
    assert thickness == pytest.approx(TEMPLATE.web_thickness, abs=0.01)  # the cut holds the web alone
    independent = rectangle_peak_shear(part.geometry.proximal_torque * 1000.0, height, thickness)
    row = next(r for r in check_part(part, solid, "solid", 200.0) if r["section"] == "proximal web (torsion)")
    assert row["stress_mpa"] == pytest.approx(independent, rel=0.02)  # the table interpolates


def test_a_thicker_web_is_stronger_and_one_thick_enough_passes():
    def web_margin(template):
        part = design_parts(STOCK, "daisy", template, "solid")[0]
        return next(r["margin"] for r in check_part(part, template, "solid", 200.0) if "web" in r["section"])

    thin, stock, thick = (web_margin(replace(TEMPLATE, web_thickness=t)) for t in (8.0, 20.0, 30.0))
    assert thin < 0 < stock < thick  # the old 8 mm web did not hold a 20 N*m shoulder at a factor of 2
    walls_only = web_margin(replace(TEMPLATE, infill=40))  # the infill counted as nothing
    assert walls_only < stock
    loose = replace(TEMPLATE, strength=replace(TEMPLATE.strength, safety_factor=1.0))
    assert web_margin(loose) > stock


def test_the_stock_template_holds_every_section_of_the_stock_design():
    for mode in ("solid", "tube"):
        report = strength_report(design_parts(STOCK, "daisy", TEMPLATE, mode), TEMPLATE, mode, 21.1)
        assert report["weakest"]["margin"] >= 0, report["weakest"]


def test_each_weak_part_is_named_once_with_its_weakest_section_and_the_fix():
    weak = replace(TEMPLATE, web_thickness=8.0, infill=40)
    parts = design_parts(STOCK, "daisy", weak, "tube")
    report = strength_report(parts, weak, "tube", 21.1)
    assert report["weakest"]["margin"] == min(r["margin"] for r in report["sections"])
    lines = strength_problems(report)
    weak_parts = {r["part"] for r in report["sections"] if r["margin"] < 0}
    assert len(lines) == len(weak_parts) and all(
        any(line.startswith(p) for line in lines) for p in weak_parts
    )
    worst = report["weakest"]
    assert any(worst["section"] in line and worst["fix"] in line for line in lines)
    # every end of every part: 3 sections an actuator end and one socket per end in tube mode,
    # and the tube itself (in solid mode, the printed beam instead of the sockets and the tube)
    ends = sum(2 for p in parts)  # an upper: two actuator ends; a lower: an actuator end and a foot
    actuator_ends = sum(1 if p.geometry.distal_torque is None else 2 for p in parts)
    assert len(report["sections"]) == 3 * actuator_ends + ends + len(parts)


def test_a_part_thinner_than_its_load_is_refused_naming_it_and_allow_weak_writes_it(tmp_path):
    lab = tmp_path / "lab"
    assert run_cli("init", str(lab), "--preset", "quick").returncode == 0
    assert run_cli("next-design", "-p", str(lab), "--no-record").returncode == 0
    text = (data_root() / "cad" / "leg_segment.toml").read_text()
    thin = tmp_path / "thin.toml"
    thin.write_text(text.replace("web_thickness = 20.0", "web_thickness = 8.0"))
    refused = run_cli("export-parts", "-p", str(lab), "--template", str(thin))
    assert_user_error(
        refused, "front-upper: proximal web (torsion)", "margin -0.", "web_thickness", "nothing written"
    )
    assert not (lab / "parts" / "design-0001").exists()
    result = run_cli("export-parts", "-p", str(lab), "--template", str(thin), "--allow-weak", "--json")
    assert result.returncode == 0, result.stderr
    strength = json.loads(result.stdout)["strength"]
    warned = [line for line in result.stderr.splitlines() if line.startswith("warning: strength: ")]
    assert len(warned) == len({r["part"] for r in strength["sections"] if r["margin"] < 0}) > 0
    assert strength["safety_factor"] == 2.0 and strength["source"]
    bom = (lab / "parts" / "design-0001" / "bom.md").read_text()
    assert "## Strength" in bom and "proximal web (torsion)" in bom


def test_the_printed_beam_is_checked_in_bending_against_the_circular_tube_formula():
    """Solid mode prints the beam: a round tube of [solid] wall, bent by the joint's torque."""
    part = design_parts(STOCK, "daisy", TEMPLATE, "solid")[0]
    (row,) = [r for r in check_part(part, TEMPLATE, "solid", 200.0) if r["section"] == "beam (bending)"]
    outer, inner = 2 * part.geometry.tube_outer, 2 * part.geometry.tube_outer - 2 * TEMPLATE.solid_wall
    expected = part.geometry.proximal_torque * 1000.0 * 32 * outer / (np.pi * (outer**4 - inner**4))
    assert row["stress_mpa"] == pytest.approx(expected, abs=0.01)
    thinner = replace(TEMPLATE, solid_wall=1.5)
    (weaker,) = [r for r in check_part(part, thinner, "solid", 200.0) if r["section"] == "beam (bending)"]
    assert weaker["margin"] < row["margin"] and "[solid] wall" in weaker["fix"]


def test_in_tube_mode_the_stock_tube_is_checked_in_bending_against_its_metals_yield():
    """The aluminium tube is bent by the larger of its ends' moments (the shoulder's 20 N*m on an
    upper segment): sigma = M 32 D / (pi (D^4 - d^4)), the description's 30 x 26 mm tube, against
    6061-T6's 276 MPa yield at the safety factor of 2; a metal a tenth as strong fails there."""
    parts = design_parts(STOCK, "daisy", TEMPLATE, "tube")
    upper = next(p for p in parts if p.name.endswith("upper"))
    (row,) = [r for r in check_part(upper, TEMPLATE, "tube", 200.0) if r["section"] == "tube (bending)"]
    outer, inner = 30.0, 26.0  # mm: hardware/daisy/robot.toml's stock tube
    expected = 20.0e3 * 32 * outer / (np.pi * (outer**4 - inner**4))
    assert row["stress_mpa"] == pytest.approx(expected, rel=1e-3)  # 17.3 MPa
    assert row["allowable_mpa"] == 276.0
    assert row["margin"] == pytest.approx(276.0 / (2 * expected) - 1, abs=1e-3)
    soft = replace(TEMPLATE, tube_yield=27.6)
    report = strength_report([upper], soft, "tube", 20.0)
    (problem,) = strength_problems(report)
    assert "tube (bending)" in problem and "[tube_stock] material" in problem


def test_the_bom_gives_each_screws_tightening_torque_from_the_plate_under_its_head(tmp_path):
    """Preload F = T / (K d) (K = 0.2, Shigley) may press the PLA under an M3 head (5.5 mm on a
    3.4 mm hole) with at most 26 MPa / 2: T = 0.2 x 13 MPa x 14.68 mm^2 x 3 mm = 0.11 N*m."""
    from coadapt_lab.fabrication.export import write_parts
    from coadapt_lab.fabrication.strength import screw_torque

    area = np.pi / 4 * (5.5**2 - 3.4**2)
    expected = 0.2 * (26.0 / 2) * area * 3.0 / 1000.0
    assert screw_torque(TEMPLATE.output, TEMPLATE) == pytest.approx(expected, rel=1e-6)
    _, bom = write_parts(STOCK, "design-0001", "daisy", tmp_path / "parts", mode="solid")
    assert bom["screw_torque_nm"] == {"output": round(expected, 3), "housing": round(expected, 3)}
    assert sum(f"at most {expected:.2f} N*m" in step for step in bom["assembly_order"]) == 2
    wider = replace(TEMPLATE.output, screw_head_diameter=6.5)  # a bigger head bears on more plate
    assert screw_torque(wider, TEMPLATE) > screw_torque(TEMPLATE.output, TEMPLATE)
