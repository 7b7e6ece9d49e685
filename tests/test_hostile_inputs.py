"""Ids and TOML as a hostile user gives them (issue 36): a 23-digit id is a usage error of the
command that takes it, never SQLite's OverflowError; TOML nested 100,000 deep is one line naming
the file wherever TOML is read, never a RecursionError; and nothing is written."""

import pytest
from conftest import assert_user_error, run_cli

from coadapt_lab.adapters.joint_calibration import JointCalibration
from coadapt_lab.errors import LabError
from coadapt_lab.project.directory import start_design

HUGE = "1" * 23
DEEP = "a = " + "[" * 100_000 + "]" * 100_000 + "\n"


@pytest.mark.parametrize(
    "argv",
    [
        ("design", "show", HUGE),
        ("design", "abandon", HUGE, "--reason", "x"),
        ("export-parts", HUGE),
        ("episode", "list", "--design", HUGE),
        ("episode", "quarantine", HUGE, "--reason", "x"),
        ("export-policy", "--design", HUGE, "--out", "p.onnx"),
        ("view", "--episode", HUGE, "--print"),
    ],
    ids=lambda argv: " ".join(argv[:2]),
)
def test_an_id_beyond_sqlites_integers_is_a_usage_error(project, argv):
    start_design(project, project.design_space.original().as_dict(), "initial")
    result = run_cli(*argv, "-p", str(project.root))
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and "OverflowError" not in result.stderr
    assert "9223372036854775807" in result.stderr  # the range it takes


def test_toml_nested_too_deep_is_one_line_naming_the_file(project, tmp_path):
    config = project.root / "coadapt.toml"
    config.write_text(config.read_text() + DEEP)
    assert_user_error(
        run_cli("status", "-p", str(project.root)), f"{config}: nests arrays or tables too deep"
    )

    robots = tmp_path / "robots"
    (robots / "deep").mkdir(parents=True)
    (robots / "deep" / "robot.toml").write_text(DEEP)
    described = run_cli(
        "init", str(tmp_path / "new-lab"), "--robot", "deep", env={"COADAPT_LAB_ROBOTS": str(robots)}
    )
    assert_user_error(described, "robot.toml: nests arrays or tables too deep")
    assert not (tmp_path / "new-lab").exists()

    calibration = tmp_path / "calibration.toml"
    calibration.write_text(DEEP)
    with pytest.raises(LabError, match=f"{calibration}: nests arrays or tables too deep"):
        JointCalibration.load(calibration, ["leg1/base"])

    study = tmp_path / "study"
    study.mkdir()
    (study / "study.toml").write_text(DEEP)
    assert_user_error(run_cli("study", "status", str(study)), "study.toml: nests arrays or tables too deep")
