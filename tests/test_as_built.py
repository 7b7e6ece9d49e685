"""What a prototype was built as (issues 19 and 20): one leg's length measured on its own, the
segments' masses from the exported parts and from the scales, and the simulated body built from
that record rather than from the proposal."""

import hashlib
import json

import numpy as np
import pytest
from conftest import assert_user_error, run_cli

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.fabrication.as_built import updated_record
from coadapt_lab.project.directory import open_project, start_design
from coadapt_lab.robots.model import RobotModel, _part_mass


@pytest.fixture
def built(project):
    start_design(project, project.design_space.original().as_dict(), "initial")
    return project


def _record(project, settings=None, params=None, masses=None):
    """updated_record on design 1, stored as `design as-built` stores it."""
    record = updated_record(
        project, project.store.design(1), params or {}, settings or {}, masses or {}, False
    )
    project.store.set_as_built(1, record.params, record.settings)
    project.store.set_segment_masses(1, record.masses)
    return record


def _segment_length(adapter, limb):
    """Shoulder axis to elbow axis of one leg, as PyBullet placed the joints."""
    frames = adapter.link_world_frames()
    return float(np.linalg.norm(frames[f"{limb}/lower"][:3, 3] - frames[f"{limb}/upper"][:3, 3]))


def test_one_leg_measured_on_its_own_is_simulated_so_and_the_networks_see_the_pair_s_mean(built):
    record = _record(built, settings={"leg1/upper.length": "0.331"})
    # its mirror twin keeps the pair's value, and the vector takes the mean of the two
    assert record.settings == {"leg1/upper.length": 0.331, "leg2/upper.length": 0.325}
    assert record.params["front_upper"] == pytest.approx(0.328)
    adapter = PyBulletSimAdapter(built.config.sim)
    adapter.mount(built.built_design(built.store.design(1)))
    adapter.reset(0)
    assert _segment_length(adapter, "leg1") == pytest.approx(0.331, abs=1e-6)
    assert _segment_length(adapter, "leg2") == pytest.approx(0.325, abs=1e-6)
    assert _segment_length(adapter, "leg3") == pytest.approx(0.325, abs=1e-6)
    adapter.close()
    # measuring the parameter as a whole again replaces the legs' single values
    again = _record(built, params={"front_upper": "0.33"})
    assert again.settings == {} and again.params["front_upper"] == 0.33


def test_a_later_measurement_keeps_what_was_recorded_before(built):
    _record(built, settings={"leg3/lower.length": "0.33"})
    record = _record(built, params={"rear_upper": "0.32"}, masses={"leg5/upper": "0.21"})
    assert record.settings["leg3/lower.length"] == 0.33 and record.params["rear_upper"] == 0.32
    assert record.params["middle_lower"] == pytest.approx(0.3275)
    assert record.masses == {"leg5/upper": {"kg": 0.21, "source": "weighed"}}


def _other_parts_mass(model, link):
    """The link's actuators and foot: what a segment's recorded mass does not replace."""
    spec = next(s for s in model.description.links if s.name == link)
    length = model.lengths[link]
    return sum(_part_mass(p, length) for p in spec.parts if p.actuator is not None or p.name == "foot")


def test_exported_and_weighed_masses_go_into_the_simulated_body(built):
    root = str(built.root)
    exported = run_cli("export-parts", "--json", "-p", root)
    assert exported.returncode == 0, exported.stderr
    segments = {s["part"]: s["mass_kg"] for s in json.loads(exported.stdout)["segments"]}
    with open_project(built.root) as project:
        row = project.store.design(1)
        assert row.segment_masses["leg1/upper"]["source"] == "export-parts, solid mode"
        assert row.segment_masses["leg1/upper"]["kg"] == pytest.approx(segments["front-upper"], abs=1e-4)
        assert row.segment_masses["leg6/lower"]["kg"] == pytest.approx(segments["rear-lower"], abs=1e-4)
    assert run_cli("design", "as-built", "1", "--mass", "leg1/upper=0.25", "-p", root).returncode == 0
    # a re-export in tube mode updates the exported masses and keeps the weighed one
    assert run_cli("export-parts", "--mode", "tube", "-p", root).returncode == 0
    shown = run_cli("design", "show", "1", "-p", root).stdout
    assert "leg1/upper = 0.250 kg (weighed)" in shown and "leg2/upper" in shown and "tube mode" in shown
    with open_project(built.root) as project:
        row = project.store.design(1)
        design = project.built_design(row)
        model = RobotModel(design)
        for link, record in row.segment_masses.items():
            assert model.link(link).inertial.mass == pytest.approx(
                record["kg"] + _other_parts_mass(model, link)
            )
        adapter = PyBulletSimAdapter(project.config.sim)
        adapter.mount(design)
        assert adapter.total_mass() == pytest.approx(model.total_mass)
        proposed = RobotModel(project.design_space.from_mapping(row.params))
        assert model.total_mass != pytest.approx(proposed.total_mass, abs=0.1)  # the model changed
        adapter.close()


def test_bad_measurements_get_one_line_and_change_nothing(built):
    root = str(built.root)
    db = built.root / "coadapt.db"
    built.close()  # its write-ahead log folded in: from here on only the commands touch the file
    before = hashlib.sha256(db.read_bytes()).hexdigest()
    cases = [
        (["--set", "leg9/upper.length=0.3"], ("leg9/upper.length", "expected one of", "leg1/upper.length")),
        (["--set", "leg1/upper.length=abc"], ("leg1/upper.length", "expected a number")),
        (["--set", "leg1/upper.length=0.36"], ("differs by", "as_built_tolerance_m", "--force")),
        (["--set", "leg1/upper.length=9", "--force"], ("bounds",)),
        (["--set", "leg1/base.offset=nan"], ("leg1/base.offset", "finite")),
        (["--mass", "leg1/upper=-1"], ("leg1/upper", "expected kg")),
        (["--mass", "leg1/upper=410"], ("leg1/upper", "(0, 50]")),
        (["--mass", "chassis=6"], ("chassis", "not a fabricated segment")),
        (["--set", "leg1/upper.length"], ("expected NAME=VALUE",)),
        ([], ("--param, --set or --mass",)),
    ]
    for args, needles in cases:
        assert_user_error(run_cli("design", "as-built", "1", *args, "-p", root), *needles)
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before
