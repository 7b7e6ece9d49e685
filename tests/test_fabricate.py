"""export-parts: closed meshes whose axis-to-axis length is the simulated link length, real bolt
holes, a BOM that adds up, the bed-fit flag, byte-identical output, and clean refusals."""

import hashlib

import numpy as np
import pytest
from conftest import assert_user_error, run_cli
from hypothesis import given, settings
from hypothesis import strategies as st

from coadapt_lab.fabricate import SegmentTemplate, design_parts, hole_volume, interface_plate, write_parts
from coadapt_lab.project import start_design
from coadapt_lab.resources import data_root
from coadapt_lab.robot import RobotModel

TEMPLATE = SegmentTemplate.load()


def unit_designs():
    return st.lists(st.floats(-1, 1), min_size=9, max_size=9).map(np.array)


@given(unit_designs(), st.sampled_from(["solid", "tube"]))
@settings(max_examples=6, deadline=None)
def test_every_mesh_is_closed_and_spans_the_simulated_link_length(space, unit, mode):
    design = space.validate(space.from_unit(unit))
    model = RobotModel(design, "daisy")
    parts = design_parts(design, "daisy", TEMPLATE, mode)
    assert sum(p.quantity for p in parts) == 12
    half_plate = TEMPLATE.plate_diameter / 2
    for part in parts:
        for mesh in part.meshes.values():
            assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
            assert len(mesh.faces) == len(mesh.nondegenerate_faces())
        simulated = (
            model.link(
                f"{'leg1' if part.pair == 'front' else 'leg3' if part.pair == 'middle' else 'leg5'}/{part.segment}"
            ).length
            * 1000
        )
        assert abs(part.centre_to_centre - simulated) < 0.05
        if mode == "solid":
            (mesh,) = part.meshes.values()
            far = model.foot_radius * 1000 if part.segment == "lower" else half_plate
            axis_to_axis = (mesh.bounds[1, 0] - far) - (mesh.bounds[0, 0] + half_plate)
            assert abs(axis_to_axis - simulated) < 0.05
            assert abs(mesh.extents[0] - part.overall_length) < 0.05
        else:
            ends = sum(m.extents[0] for m in part.meshes.values())
            sockets = 2 * TEMPLATE.socket_depth
            assert part.cut_length > 0 and abs(part.cut_length + ends - sockets - part.overall_length) < 0.05


def test_the_bolt_holes_take_out_their_volume():
    solid = interface_plate(TEMPLATE, 0.0, holes=False)
    drilled = interface_plate(TEMPLATE, 0.0)
    assert solid.volume - drilled.volume == pytest.approx(hole_volume(TEMPLATE), rel=0.01)
    assert drilled.is_watertight


def test_a_segment_longer_than_the_bed_is_flagged_and_tube_mode_fits(space):
    long = space.from_mapping({"front_upper": 0.5}, base=space.original())
    solid = {p.name: p.fits_bed(TEMPLATE.bed) for p in design_parts(long, "daisy", TEMPLATE, "solid")}
    assert solid["front-upper"] is False
    tube = {p.name: p.fits_bed(TEMPLATE.bed) for p in design_parts(long, "daisy", TEMPLATE, "tube")}
    assert tube["front-upper"] is True
    short = space.from_mapping(
        {n: 0.15 for n in space.names if not n.endswith("offset")}, base=space.original()
    )
    assert all(p.fits_bed(TEMPLATE.bed) for p in design_parts(short, "daisy", TEMPLATE, "solid"))


def digests(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize("fmt", ["stl", "3mf"])
def test_the_same_design_gives_byte_identical_files(space, tmp_path, fmt):
    design = space.from_mapping({"rear_lower": 0.41}, base=space.original())
    write_parts(design, "design-0001", "daisy", tmp_path / "a", fmt)
    write_parts(design, "design-0001", "daisy", tmp_path / "b", fmt)
    first = digests(tmp_path / "a")
    assert first == digests(tmp_path / "b")
    assert {"bom.csv", "bom.md", "assembly.glb", f"rear-lower-x2.{fmt}"} <= set(first)


def test_the_cli_writes_the_parts_folder_and_the_bom(project):
    start_design(project, project.design_space.original().as_dict(), "initial")
    result = run_cli("export-parts", "--json", "-p", str(project.root))
    assert result.returncode == 0, result.stderr
    folder = project.root / "parts" / "design-0001"
    assert (folder / "front-upper-x2.stl").is_file() and (folder / "assembly.glb").is_file()
    bom = (folder / "bom.csv").read_text().splitlines()
    assert len(bom) == 7 and sum(int(line.split(",")[2]) for line in bom[1:]) == 12
    assert "do not fit the printer bed; try --mode tube" in result.stderr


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
    broken.write_text(text.replace("thickness = 8.0", "thickness = -8.0"))
    assert_user_error(run_cli("export-parts", "--template", str(broken), "-p", root), "thickness", "positive")
    broken.write_text(text.replace("bolt_count = 4\n", ""))
    assert_user_error(run_cli("export-parts", "--template", str(broken), "-p", root), "bolt_count is missing")
    assert list((project.root / "parts").iterdir()) == [] and not (tmp_path / "policy.onnx").exists()
