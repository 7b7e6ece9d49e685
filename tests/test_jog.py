"""`coadapt-lab jog` (issue 35 item 3) on HEBI's imitation group: a joint or leg turned a little
and back with the others held, the description's foot motion said, the person's answer taken,
a "no" naming the calibration entry to flip, and confirmed jogs in the pre-trial checklist."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_user_error, run_python
from test_hebi_daisy import WITH_BENCH_ROBOT, ImitationAsRobot, ModuleAgainstAnObstacle, imitation

from coadapt_lab.errors import LabError
from coadapt_lab.project.directory import start_design
from coadapt_lab.trials.checklist import checklist
from coadapt_lab.trials.jog import foot_motion, jog, joints_to_jog

pytest.importorskip("hebi")


@pytest.fixture
def designed(project):
    start_design(project, project.design_space.original().as_dict(), "initial")
    return project


def assert_stopped_with(result, *parts):
    """Exit 1 with the error as the last line (the jog's lines and questions come before it)."""
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert all(part in last for part in parts), last


def jog_at_terminal(project, answers, *args):
    """The jog command on the bench robot (the imitation group taken for a real one), with the
    person's answers on stdin."""
    return subprocess.run(
        [sys.executable, "-c", WITH_BENCH_ROBOT, "jog", "-p", str(project.root), "--adapter", "bench-daisy", *args],
        input=answers, capture_output=True, text=True, timeout=120,
        env={**__import__("os").environ, "PYTHONPATH": str(Path(__file__).parent)},
    )  # fmt: skip


def test_a_positive_shoulder_or_elbow_lifts_the_foot_and_a_base_swings_it_round_on_both_sides():
    """What the jog tells the person, from the description's model (docs/conventions.md): from
    the leg straight out, a positive shoulder or elbow angle raises the foot; a positive base
    angle swings the leg forward, on either side (mirrored)."""
    adapter = imitation()
    try:
        model = adapter.model
        straight = np.zeros(model.n_joints)
        for leg in (1, 2):
            shoulder, elbow = (
                model.joint_names.index(f"leg{leg}/shoulder"),
                model.joint_names.index(f"leg{leg}/elbow"),
            )
            for joint in (shoulder, elbow):
                assert "mm up" in foot_motion(model, straight, joint, 0.1).split(",")[0]
                assert "mm down" in foot_motion(model, straight, joint, -0.1).split(",")[0]
        middle_left, middle_right = model.joint_names.index("leg3/base"), model.joint_names.index("leg4/base")
        for base in (middle_left, middle_right):  # legs 3 and 4 point +y and -y: both swing forward
            assert foot_motion(model, straight, base, 0.1).split(",")[0].endswith("mm forward")
            assert foot_motion(model, straight, base, -0.1).split(",")[0].endswith("mm back")
    finally:
        adapter.close()


def test_a_joint_is_named_by_joint_module_or_leg():
    adapter = imitation()
    try:
        model, names = adapter.model, adapter.names
        assert joints_to_jog(model, names, "leg2/elbow") == joints_to_jog(model, names, "L2_J3_elbow") == [5]
        assert joints_to_jog(model, names, "leg2") == [3, 4, 5]
        with pytest.raises(
            LabError, match=r"jog 'knee': expected a joint \(leg1/base\), its module \(L1_J1_base\) or a leg"
        ):
            joints_to_jog(model, names, "knee")
    finally:
        adapter.close()


def test_a_jog_moves_one_joint_out_and_back_and_holds_the_others():
    adapter = imitation(soft_start_speed=4.0)
    try:
        adapter.reset(0)  # standing
        elbow = adapter.model.joint_names.index("leg2/elbow")
        result = jog(adapter, elbow, 0.1)
        sent = np.array(adapter.sent)
    finally:
        adapter.close()
    stand = adapter.model.stand_pose
    assert result.joint == "leg2/elbow" and result.module == "L2_J3_elbow"
    assert result.jog_rad == pytest.approx(0.1) and result.moved_rad == pytest.approx(0.1, abs=1e-6)
    others = [j for j in range(18) if j != elbow]
    np.testing.assert_allclose(sent[:, others], np.tile(stand[others], (len(sent), 1)), atol=1e-6)
    assert sent[:, elbow].max() == pytest.approx(stand[elbow] + 0.1, abs=1e-6)
    np.testing.assert_allclose(sent[-1], stand, atol=1e-6)  # and back
    assert np.abs(np.diff(sent[:, elbow])).max() <= 4.0 / 200 + 1e-9  # no faster than the ramp's speed


def test_a_module_that_does_not_follow_is_named():
    adapter = imitation()
    try:
        adapter.reset(0)
        shoulder = adapter.model.joint_names.index("leg2/shoulder")  # a right shoulder: module = +joint
        stands_at = adapter.calibration.to_modules(adapter.model.stand_pose)[shoulder]
        adapter.group = ModuleAgainstAnObstacle(adapter.group, shoulder, stands_at, 0.0, pushes=False)
        with pytest.raises(
            LabError,
            match=r"leg2/shoulder \(L2_J2_shoulder\) moved \+0\.000 rad when jogged \+0\.100 rad: it did not follow",
        ):
            jog(adapter, shoulder, 0.1)
    finally:
        adapter.close()


def test_a_dry_run_jogs_the_imitation_group_and_records_nothing(designed):
    before = designed.store.events()
    result = run_python(
        "from coadapt_lab.cli import main; main()", "jog", "leg2", "-p", str(designed.root),
        "--adapter", "hebi-daisy", "--dry-run", "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["adapter"] == "hebi-daisy-imitation" and report["recorded"] is False
    assert [j["joint"] for j in report["jogs"]] == ["leg2/base", "leg2/shoulder", "leg2/elbow"]
    assert all(abs(j["moved_rad"] - j["jog_rad"]) < 1e-6 and j["effort_nm"] is None for j in report["jogs"])
    assert designed.store.events() == before  # nothing recorded
    assert_user_error(
        run_python(
            "from coadapt_lab.cli import main; main()",
            "jog",
            "leg1",
            "-p",
            str(designed.root),
            "--adapter",
            "pybullet-sim",
        ),
        "adapter pybullet-sim cannot jog single joints",
    )


def test_the_person_confirms_each_jog_and_a_no_names_the_entry_to_flip(designed):
    robot = ImitationAsRobot()
    try:
        row = designed.store.current_design()
        assert any(
            "not yet: leg1, leg2, leg3, leg4, leg5, leg6: coadapt-lab jog leg1" in i
            for i in checklist(designed, row, robot)
        )

        refused = jog_at_terminal(designed, "y\ny\n", "leg2")  # base and shoulder yes, then no answer
        assert_stopped_with(refused, "no answer for leg2/elbow: jog it at a terminal")
        turned = jog_at_terminal(designed, "y\nn\n", "leg4")
        assert_stopped_with(
            turned,
            "leg4/shoulder (L4_J2_shoulder) turned the other way: its module is mounted reversed against the "
            "calibration in use",
            'a table ["leg4/shoulder"] with sign = -1; now +1',
        )
        whole = jog_at_terminal(designed, "y\ny\ny\n", "leg2")
        assert whole.returncode == 0, whole.stderr
        assert "Did leg2/foot move " in whole.stderr and "mm up" in whole.stderr
        jogs = [json.loads(e["data"]) for e in designed.store.events() if e["command"] == "jog"]
        assert [[j["joint"] for j in e["jogs"]] for e in jogs] == [
            ["leg2/base", "leg2/shoulder", "leg2/elbow"]
        ]
        assert any("not yet: leg1, leg3, leg4, leg5, leg6" in i for i in checklist(designed, row, robot))
    finally:
        robot.close()
