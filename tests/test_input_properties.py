"""Property-based tests of every input surface (issue 36 item 6): whatever a hostile user or a
broken logger sends, each reader either takes it or refuses it with one LabError line naming
the file; no other exception escapes, and nothing is written. In-process, so a few hundred
generated inputs cost seconds: the CLI's own one-line handling of LabError is held by the
regression tests beside each surface."""

import csv
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_robot_description import SMALL

from coadapt_lab.adapters.joint_calibration import JointCalibration
from coadapt_lab.adapters.pose_sources import _parse_pose
from coadapt_lab.episodes.episode_csv import episode_from_csv, write_checked
from coadapt_lab.errors import LabError
from coadapt_lab.project.directory import MANAGED
from coadapt_lab.robots.description import parse_description
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.tasks import WalkForward

HOSTILE_TEXT = st.one_of(
    st.text(max_size=40),
    st.sampled_from(
        ["nan", "inf", "-inf", "1_0", "1e308", "1e17", "-1e400", "0x10", " ", "", "true", "1e-400"]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
)
ONE_LINE = dict(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def one_line(error: LabError) -> None:
    assert "\n" not in str(error) and str(error).strip()


@pytest.fixture(scope="module")
def model():
    return RobotModel(DesignSpace.for_robot("daisy").original(), "daisy")


def _good_rows(model, n=6):
    names = model.joint_names
    header = ["time", *(f"{j}/position" for j in names), *(f"{j}/target" for j in names)]
    header += ["base/x", "base/y", "base/z", "base/qx", "base/qy", "base/qz", "base/qw"]
    stand = list(model.stand_pose)
    rows = [[t / 20, *stand, *stand, 0.01 * t, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0] for t in range(n)]
    return header, [[repr(float(v)) for v in row] for row in rows]


@settings(**ONE_LINE)
@given(row=st.integers(0, 5), column=st.integers(0, 43), text=HOSTILE_TEXT)
def test_a_csv_with_any_one_cell_changed_is_taken_or_refused_in_one_line(tmp_path, model, row, column, text):
    header, rows = _good_rows(model)
    rows[row][column] = text
    path = tmp_path / "trial.csv"
    with path.open("w", newline="") as handle:
        csv.writer(handle).writerows([header, *rows])
    out = tmp_path / "trial.npz"
    layout_task = WalkForward()
    try:
        episode = episode_from_csv(path, model, 20.0, layout_task, max_steps=1000)
    except LabError as error:
        one_line(error)
        assert not out.exists()
        return
    assert np.all(np.isfinite(episode.observations)) and np.all(np.abs(episode.actions) <= 1.0)


@settings(max_examples=300, deadline=None)
@given(
    data=st.one_of(
        st.binary(max_size=300),
        st.recursive(
            st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=8),
            lambda inner: (
                st.lists(inner, max_size=8) | st.dictionaries(st.text(max_size=12), inner, max_size=6)
            ),
            max_leaves=30,
        ).map(lambda value: json.dumps(value).encode()),
        st.builds(
            lambda position, orientation, seq: json.dumps(
                {"position": position, "orientation": orientation, "seq": seq}
            ).encode(),
            st.lists(st.one_of(st.floats(), st.booleans(), st.integers()), max_size=4),
            st.lists(st.one_of(st.floats(), st.booleans()), max_size=5),
            st.one_of(st.none(), st.floats(), st.integers(), st.text(max_size=3)),
        ),
    )
)
def test_any_datagram_is_a_pose_or_rejected_and_never_raises(data):
    parsed = _parse_pose(data)
    if parsed is not None:
        pose, order = parsed
        assert pose.shape == (7,) and np.all(np.isfinite(pose))
        assert abs(np.linalg.norm(pose[3:]) - 1.0) <= 1e-3 and (order is None or np.isfinite(order))


KEY_LINES = [
    i for i, line in enumerate(SMALL.splitlines()) if " = " in line and not line.lstrip().startswith("#")
]


@settings(**ONE_LINE)
@given(
    line=st.sampled_from(KEY_LINES), value=HOSTILE_TEXT | st.sampled_from(["[]", "{}", "[1, 2]", '"x"', "-1"])
)
def test_a_robot_description_with_any_value_changed_is_taken_or_refused_in_one_line(tmp_path, line, value):
    lines = SMALL.splitlines()
    key = lines[line].split(" = ")[0]
    lines[line] = f"{key} = {value}"
    path = tmp_path / "robot.toml"
    path.write_text("\n".join(lines) + "\n")
    try:
        parse_description("stick", path)
    except LabError as error:
        one_line(error)
        assert str(error).startswith(f"{path}")


@settings(**ONE_LINE)
@given(
    joint=st.sampled_from(["leg1/base", "leg2/elbow", "leg9/knee", "", "leg1"]),
    key=st.sampled_from(["sign", "zero", "gain"]),
    value=HOSTILE_TEXT | st.sampled_from(["1", "-1", "0.1", "[1]", "{}", "true"]),
)
def test_a_calibration_entry_of_any_kind_is_taken_or_refused_in_one_line(tmp_path, model, joint, key, value):
    path = tmp_path / "calibration.toml"
    path.write_text(f'["{joint}"]\n{key} = {value}\n')
    try:
        calibration = JointCalibration.load(path, model.joint_names)
    except LabError as error:
        one_line(error)
        return
    assert set(np.unique(calibration.sign)) <= {-1.0, 1.0} and np.all(np.abs(calibration.zero) <= np.pi)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    name=st.sampled_from(MANAGED),
    below=st.lists(st.sampled_from(["a", "b.npz", "..", "."]), max_size=3),
)
def test_no_output_path_reaches_into_the_projects_own_files(project, name, below):
    target = project.root / name
    for part in below:
        target = target / part
    resolved = target.resolve()
    reaches = any(
        resolved == (project.root / m).resolve() or resolved.is_relative_to((project.root / m).resolve())
        or (project.root / m).resolve().is_relative_to(resolved)
        for m in MANAGED
    )  # fmt: skip
    if reaches:
        with pytest.raises(LabError) as refused:
            project.refuse_own_paths(target)
        one_line(refused.value)
    else:
        project.refuse_own_paths(target)  # outside the project's own files: allowed


def test_write_checked_leaves_nothing_behind_when_the_importer_refuses(tmp_path, project, model):
    header, rows = _good_rows(model)
    leg = header.index("leg1/elbow/position")
    rows[3][leg] = "10.0"  # a position past the joint's limits: ingest refuses it
    tmp_path = tmp_path / "logs"
    tmp_path.mkdir()
    path = tmp_path / "trial.csv"
    with path.open("w", newline="") as handle:
        csv.writer(handle).writerows([header, *rows])
    layout, task = project.episode_layout(), project.config.task
    episode = episode_from_csv(path, model, layout.control_hz, task, max_steps=layout.max_steps)
    with pytest.raises(LabError, match="would be refused by ingest-episodes") as refused:
        write_checked(path, tmp_path / "out.npz", episode, {"robot": "daisy", "design_id": 1}, layout, task)
    one_line(refused.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trial.csv"]
