"""export-parts: parts a workshop can assemble. Closed one-body meshes whose axis-to-axis length
is the simulated link length; bolt holes that are open and mating faces that are flat; sockets
with the template's clearance; masses from the meshes; a bill of materials that adds up; an
assembly check that passes on the stock design and names the parts of a constructed clash;
byte-identical output; clean refusals."""

import hashlib
import json
import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import assert_user_error, run_cli
from hypothesis import given, settings
from hypothesis import strategies as st

from coadapt_lab.errors import LabError
from coadapt_lab.fabrication.assembly import assembly_problems
from coadapt_lab.fabrication.export import write_parts
from coadapt_lab.fabrication.parts import design_parts
from coadapt_lab.fabrication.printing import print_pose
from coadapt_lab.fabrication.template import SegmentTemplate, bolt_positions, segment_geometry
from coadapt_lab.project.directory import start_design
from coadapt_lab.resources import data_root
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.model import RobotModel

TEMPLATE = SegmentTemplate.load()


def unit_designs():
    return st.lists(st.floats(-1, 1), min_size=9, max_size=9).map(np.array)


@given(unit_designs(), st.sampled_from(["solid", "tube"]))
@settings(max_examples=6, deadline=None)
def test_every_mesh_is_one_closed_body_spanning_the_simulated_link_length(space, unit, mode):
    design = space.validate(space.from_unit(unit))
    model = RobotModel(design, "daisy")
    try:
        parts = design_parts(design, "daisy", TEMPLATE, mode)
    except LabError as refused:  # tube mode: an upper too short for its two sockets
        g = segment_geometry(model, "leg1/upper")
        sockets = (
            g.proximal_actuator[0]
            + g.distal_actuator[0]
            + 2 * (TEMPLATE.bracket_clearance + TEMPLATE.web_thickness)
        )
        shortest = min(v for name, v in design.as_dict().items() if name.endswith("_upper")) * 1000
        assert mode == "tube" and "too short for tube mode" in str(refused) and shortest <= sockets
        return
    assert sum(p.quantity for p in parts) == 12
    for part in parts:
        for mesh in part.meshes.values():
            assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
            assert mesh.body_count == 1
        simulated = model.link(part.links[0]).length * 1000
        assert abs(part.centre_to_centre - simulated) < 0.05
        if mode == "solid":
            (mesh,) = part.meshes.values()
            far = part.geometry.foot_radius or TEMPLATE.housing.plate_diameter / 2
            axis_to_axis = (mesh.bounds[1, 0] - far) - (
                mesh.bounds[0, 0] + TEMPLATE.output.plate_diameter / 2
            )
            assert abs(axis_to_axis - simulated) < 0.05
            screws = sum(count * grams for _, _, count, grams in part.fasteners) * 1e-3
            assert 0.003 < screws < 0.01  # kg: 4 screws per plate, about 1 g each, the foot has none
            assert mesh.volume * 1e-9 * TEMPLATE.print_density + screws == pytest.approx(part.mass, rel=1e-9)
        else:
            assert part.cut_length > 0 and part.tube_span[1] - part.tube_span[0] == pytest.approx(
                part.cut_length
            )


def _hits(mesh, origin, direction) -> bool:
    return bool(mesh.ray.intersects_any(np.array([origin], float), np.array([direction], float))[0])


@pytest.mark.parametrize("mode", ["solid", "tube"])
def test_bolt_holes_are_open_and_the_material_around_them_is_there(space, mode):
    """A ray along the joint axis through each hole of each plate meets nothing; one 3 mm off the
    hole meets the plate (so the test can fail)."""
    parts = design_parts(space.original(), "daisy", TEMPLATE, mode)
    upper = next(p for p in parts if p.segment == "upper")
    mesh = next(iter(upper.meshes.values())) if mode == "solid" else None
    g = upper.geometry
    for interface, at_x, part_mesh in (
        (TEMPLATE.output, 0.0, mesh or upper.meshes["front-upper-proximal"]),
        (TEMPLATE.housing, g.length, mesh or upper.meshes["front-upper-housing"]),
    ):
        for x, z in bolt_positions(interface, at_x):
            assert not _hits(part_mesh, [x, -200, z], [0, 1, 0]), (interface.kind, x, z)
            off = interface.bolt_hole_diameter / 2 + 3.0
            assert _hits(part_mesh, [x + off * math.copysign(1, x - at_x), -200, z], [0, 1, 0])


def test_each_plate_leaves_its_mating_face_flat(space):
    """Nothing of the segment crosses the plane an actuator face lies in, over the plate's disc;
    the face itself is there."""
    (upper,) = [
        p for p in design_parts(space.original(), "daisy", TEMPLATE, "solid") if p.name == "front-upper"
    ]
    (mesh,) = upper.meshes.values()
    g = upper.geometry
    for at_x, face, side, interface in (
        (0.0, g.proximal_actuator[1], 1.0, TEMPLATE.output),
        (g.length, -g.distal_actuator[1], -1.0, TEMPLATE.housing),
    ):
        on_disc = np.hypot(mesh.vertices[:, 0] - at_x, mesh.vertices[:, 2]) <= interface.plate_diameter / 2
        beyond = side * (mesh.vertices[on_disc, 1] - face) < -1e-6
        assert not beyond.any()  # nothing towards the actuator
        assert np.isclose(mesh.vertices[on_disc, 1], face).sum() >= 3 * interface.bolt_count


@pytest.mark.parametrize(
    "retention, gap", [("set-screw", TEMPLATE.tube_clearance), ("glue", TEMPLATE.glue_gap)]
)
def test_sockets_take_the_tube_with_the_templates_clearance(space, retention, gap):
    from dataclasses import replace

    template = replace(TEMPLATE, retention=retention)
    (lower,) = [
        p for p in design_parts(space.original(), "daisy", template, "tube") if p.name == "front-lower"
    ]
    socket = lower.meshes["front-lower-proximal"]
    middle = lower.tube_span[0] + template.socket_depth / 2
    # from the tube's axis downwards (away from the set-screw hole): the bore's wall
    distance = socket.ray.intersects_location(np.array([[middle, 0, 0]]), np.array([[0, 0, -1.0]]))[0]
    bore = np.abs(distance[:, 2]).min()
    expected = lower.geometry.tube_outer + gap / 2
    assert bore == pytest.approx(expected * math.cos(math.pi / 64), abs=0.02)  # the 64-gon's inner radius
    assert (bore - lower.geometry.tube_outer) > 0  # the tube fits


def test_the_bill_of_materials_adds_up(space, tmp_path):
    design = space.from_mapping({"front_base_offset": 0.1}, base=space.original())
    _, bom = write_parts(design, "design-0001", "daisy", tmp_path / "tube", mode="tube")
    bolts = sum(f["count"] for f in bom["fasteners"] if f["item"] == TEMPLATE.output.screw)
    assert bolts == 12 * TEMPLATE.output.bolt_count + 6 * TEMPLATE.housing.bolt_count
    assert sum(f["count"] for f in bom["fasteners"] if f["item"] == TEMPLATE.set_screw) == 24
    total = sum((s["cut_length_mm"] + TEMPLATE.kerf) * s["quantity"] for s in bom["tube_stock"])
    assert bom["tube_stock_total_mm"] == pytest.approx(total, abs=0.1) and total > 0
    assert {s["profile"] for s in bom["tube_stock"]} == {"30 x 2 mm round tube"}
    offsets = {o["parameter"]: o["value_rad"] for o in bom["joint_limit_offsets"]}
    assert offsets["front_base_offset"] == 0.1 and bom["assembly_problems"] == []
    text = (tmp_path / "tube" / "bom.md").read_text()
    assert "Joint-limit offsets (software" in text and "Order at least" in text
    rows = (tmp_path / "tube" / "bom.csv").read_text().splitlines()
    assert rows[0] == "kind,item,quantity,length_mm,material,detail"
    assert sum(int(r.split(",")[2]) for r in rows if r.startswith("printed,")) == 24  # two ends per segment
    assert json.loads((tmp_path / "tube" / "bom.json").read_text())["fasteners"] == bom["fasteners"]


def test_the_printed_foot_is_where_the_model_puts_the_foot(space):
    """The kit's foot sits 44 mm beside the elbow's mid-plane (HEBI's inline output); a printed
    lower segment puts its foot there too, so the model describes the leg the lab builds."""
    stock = space.original()
    model = RobotModel(stock, "daisy")
    lower = next(p for p in design_parts(stock, "daisy", TEMPLATE, "solid") if p.geometry.foot_radius)
    link = lower.links[0]
    _, (x, y, _), radius = model.contact_points[f"{model.description.link(link).limb}/foot"]
    assert abs(y) > 0.04
    (mesh,) = lower.meshes.values()
    np.testing.assert_allclose(mesh.bounds[:, 1].min(), 1000 * (y - radius), atol=0.5)
    np.testing.assert_allclose(mesh.bounds[1, 0], 1000 * (x + radius), atol=0.5)
    assert mesh.body_count == 1  # the foot's arm joins it to the beam


def test_the_assembly_check_passes_on_the_stock_design_and_names_the_parts_of_a_clash(
    space, tmp_path, monkeypatch
):
    stock = space.original()
    parts = design_parts(stock, "daisy", TEMPLATE, "solid")
    assert assembly_problems(RobotModel(stock), parts, TEMPLATE) == []
    # a front-upper printed 0.3 mm long at its output end: its holes miss the actuators' bolts
    shifted = {stem: mesh.copy().apply_translation([0.3, 0, 0]) for stem, mesh in parts[0].meshes.items()}
    off = assembly_problems(RobotModel(stock), [replace(parts[0], meshes=shifted), *parts[1:]], TEMPLATE)
    assert off and all("(front-upper)" in p and "not coaxial" in p for p in off)
    assert any(
        "leg2/upper (front-upper): the output plate's holes" in p and "leg2/shoulder" in p for p in off
    )
    # a data-only variant of Daisy with the left middle leg mounted 20 degrees from the front one
    text = (
        (data_root() / "hardware" / "daisy" / "robot.toml")
        .read_text()
        .replace('name = "daisy"', 'name = "crowded"', 1)
    )
    middle = 'name = "leg3"\ntemplate = "leg"\nmount = "chassis"\ngroup = "middle"\nmirrored = false\nmount_radius = 0.1875\nmount_angle_deg = 90.0'
    assert middle in text
    (tmp_path / "crowded").mkdir()
    (tmp_path / "crowded" / "robot.toml").write_text(text.replace(middle, middle.replace("90.0", "50.0")))
    monkeypatch.setenv("COADAPT_LAB_ROBOTS", str(tmp_path))
    crowded = DesignSpace.for_robot("crowded").original()
    problems = assembly_problems(
        RobotModel(crowded, "crowded"), design_parts(crowded, "crowded", TEMPLATE, "solid"), TEMPLATE
    )
    assert problems and all("leg1" in p and "leg3" in p for p in problems)
    assert any("leg1/upper (front-upper) hits leg3/hip actuator" in p for p in problems)


def digests(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize("fmt", ["stl", "3mf"])
def test_the_same_design_gives_byte_identical_files(space, tmp_path, fmt):
    design = space.from_mapping({"rear_lower": 0.41}, base=space.original())
    write_parts(design, "design-0001", "daisy", tmp_path / "a", fmt)
    write_parts(design, "design-0001", "daisy", tmp_path / "b", fmt)
    first = digests(tmp_path / "a")
    assert first == digests(tmp_path / "b")
    assert {"bom.csv", "bom.md", "bom.json", "assembly.glb", f"rear-lower.{fmt}"} <= set(first)


def test_the_cli_writes_the_parts_and_a_table_that_is_never_cut_in_a_pipe(project):
    start_design(project, project.design_space.original().as_dict(), "initial")
    result = run_cli("export-parts", "-p", str(project.root))
    assert result.returncode == 0, result.stderr
    folder = project.root / "parts" / "design-0001"
    assert (folder / "front-upper.stl").is_file() and (folder / "assembly.glb").is_file()
    header = next(line for line in result.stdout.splitlines() if "part" in line and "quantity" in line)
    assert "centre-to-centre (mm)" in header and "mass (kg)" in header  # whole, not "centre-to-ce…"
    assert "fasteners: 72 x M3 ISO 4762 socket head 12 mm" in result.stdout
    assert "do not fit the printer bed; try --mode tube" in result.stderr
    as_json = json.loads(run_cli("export-parts", "--json", "--mode", "tube", "-p", str(project.root)).stdout)
    assert as_json["mode"] == "tube" and len(as_json["tube_stock"]) == 6


def test_bad_input_is_refused_and_nothing_is_written(project, tmp_path):
    root = str(project.root)
    assert_user_error(run_cli("export-parts", "-p", root), "no current design")
    out = str(tmp_path / "policy.onnx")
    assert_user_error(run_cli("export-policy", "--out", out, "-p", root), "no current design")
    assert_user_error(run_cli("export-parts", "7", "-p", root), "design-0007 does not exist")
    empty = project.store.add_design({}, "manual")
    assert_user_error(run_cli("export-parts", str(empty), "-p", root), "missing")
    start_design(project, project.design_space.original().as_dict(), "manual")
    a_file = tmp_path / "taken"
    a_file.write_text("x")
    assert_user_error(run_cli("export-parts", "--out", str(a_file), "-p", root), "is a file")
    broken = tmp_path / "segment.toml"
    text = (data_root() / "cad" / "leg_segment.toml").read_text()
    for change, needles in (
        (("thickness = 12.0", "thickness = -12.0"), ("[interfaces.output] thickness", "positive")),
        (("bolt_count = 4\n", ""), ("bolt_count is missing",)),
        (('retention = "set-screw"', 'retention = "tape"'), ("[tube] retention", "set-screw or pin or glue")),
        (("safety_factor = 2.0", "safety_factor = 0"), ("[strength] safety_factor", "positive")),
        (
            ("counterbore_depth = 5.5", "counterbore_depth = 13.0"),
            ("counterbore_depth", "less than thickness"),
        ),
        (
            ("screw_head_diameter = 5.5", "screw_head_diameter = 8.0"),
            ("[interfaces.output] screw_head_diameter", "at most counterbore_diameter"),
        ),
        (("yield_strength = 276.0", 'yield_strength = "high"'), ("[tube_stock] yield_strength", "a number")),
    ):
        broken.write_text(text.replace(*change, 1))
        assert_user_error(run_cli("export-parts", "--template", str(broken), "-p", root), *needles)
    assert list((project.root / "parts").iterdir()) == [] and not (tmp_path / "policy.onnx").exists()


@pytest.mark.parametrize("mode", ["solid", "tube"])
def test_a_new_designs_bom_reuses_exactly_the_parts_a_built_design_already_has(space, tmp_path, mode):
    """Front upper segments 5 cm longer: in solid mode their printed parts change and every
    other print is the built design's; in tube mode every printed end stays (the same shape,
    only placed elsewhere along the segment) and only the front upper tubes are cut anew."""
    built_design = space.original()
    _, built = write_parts(built_design, "design-0001", "daisy", tmp_path / "built", mode=mode)
    longer = space.from_mapping(
        {"front_upper": built_design.as_dict()["front_upper"] + 0.05}, base=built_design
    )
    _, bom = write_parts(
        longer, "design-0002", "daisy", tmp_path / "new", mode=mode, built=("design-0001", built)
    )
    reuse = bom["reuse"]
    reused = {row["file"] for row in reuse["printed"]}
    printed = {row["file"] for row in bom["printed"]}
    if mode == "solid":
        assert printed - reused == {f for f in printed if f.startswith("front-upper")} != set()
    else:
        assert reused == printed
        assert {t["part"] for t in reuse["tube_stock"]} == {t["part"] for t in bom["tube_stock"]} - {
            "front-upper"
        }
    assert reuse["prints_needed"] == sum(r["quantity"] for r in bom["printed"] if r["file"] not in reused)
    assert "## Already built: the parts of design-0001 to reuse" in (tmp_path / "new" / "bom.md").read_text()


@pytest.mark.parametrize("mode", ["solid", "tube"])
def test_every_exported_file_lies_on_a_flat_face_on_the_bed(space, tmp_path, mode):
    """Each STL as written rests on z = 0 on a whole flat face of the part (the largest it can
    rest on), nothing below it: the slicer prints it as it comes. The segment-frame mesh is the
    same solid, turned and moved."""
    import trimesh

    parts, bom = write_parts(space.original(), "design-0001", "daisy", tmp_path / mode, mode=mode)
    meshes = {stem: mesh for part in parts for stem, mesh in part.meshes.items()}
    for row in bom["printed"]:
        laid = trimesh.load(tmp_path / mode / f"{row['file']}.stl")
        assert laid.bounds[0] == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)
        down = np.abs(laid.triangles[:, :, 2]).max(axis=1) < 1e-5  # faces lying on the bed
        assert np.allclose(laid.face_normals[down], [0, 0, -1], atol=1e-6)
        area = float(laid.area_faces[down].sum())
        _, expected = print_pose(meshes[row["file"]])
        assert area == pytest.approx(expected, rel=1e-3) and area > 250.0  # a real face, not an edge
        assert f"({expected:.0f} mm^2)" in row["orientation"]
        assert laid.volume == pytest.approx(meshes[row["file"]].volume, rel=1e-6)


def test_the_bom_says_where_a_print_needs_support_as_it_lies(space, tmp_path):
    """Faces above the bed leaning out more than 45 deg need support: a block lying on a face has
    none; a tube-mode end, its collar's underside held up in the air, has; the BOM states the
    print settings of every file (walls, layer height, infill)."""
    import trimesh

    from coadapt_lab.fabrication.printing import overhang_area, supports

    block = trimesh.creation.box(extents=[40.0, 20.0, 10.0]).apply_translation([20.0, 10.0, 5.0])
    assert overhang_area(block) == 0.0 and supports(block) == "none"
    bridge = trimesh.util.concatenate(  # a slab held 10 mm up over the bed by two posts
        [
            trimesh.creation.box(extents=[5.0, 20.0, 10.0]).apply_translation([2.5, 10.0, 5.0]),
            trimesh.creation.box(extents=[5.0, 20.0, 10.0]).apply_translation([37.5, 10.0, 5.0]),
            trimesh.creation.box(extents=[40.0, 20.0, 4.0]).apply_translation([20.0, 10.0, 12.0]),
        ]
    )
    assert overhang_area(bridge) == pytest.approx(40.0 * 20.0, rel=0.01)  # the slab's underside
    _, bom = write_parts(space.original(), "design-0001", "daisy", tmp_path / "tube", mode="tube")
    for row in bom["printed"]:
        assert row["supports"].startswith("under ") and row["walls"] == TEMPLATE.walls
        assert row["layer_height_mm"] == TEMPLATE.layer_height and row["infill_percent"] == TEMPLATE.infill
