"""Every command's --out (issue 36 item 1): an output never replaces, holds or lies inside the
project's own files (a template written over coadapt.db lost every design and episode), and an
existing file or folder the tool did not write is replaced only with --force; what the tool
wrote before is replaced as before. Each refusal is one line, and the project is unchanged."""

import pytest
from conftest import assert_user_error, run_cli

from coadapt_lab.project.directory import start_design


@pytest.fixture
def lab(project):
    start_design(project, project.design_space.original().as_dict(), "initial")
    project.close()
    return project.root


def snapshot(root):
    """Every file's bytes, but the writer lock's (empty, made by the first command that writes)."""
    return {
        path.relative_to(root): path.read_bytes()
        for path in sorted(root.rglob("*"))
        if path.is_file() and path.name != ".coadapt.lock"
    }


@pytest.mark.parametrize(
    "command, target, relation",
    [
        (("episode", "template"), "coadapt.db", "is the project's own coadapt.db"),
        (("episode", "template"), "coadapt.toml", "is the project's own coadapt.toml"),
        (("export-policy", "--population"), "networks/policy.onnx", "lies inside the project's own networks"),
        (("export-parts",), "recordings", "is the project's own recordings"),
        (("export-parts",), ".", "holds the project's own coadapt.toml"),
        (("export-parts",), "parts", "is the project's own parts"),
        (("report",), "networks", "is the project's own networks"),
    ],
    ids=["template-over-db", "template-over-toml", "policy-in-networks", "parts-over-recordings",
         "parts-over-project", "parts-over-all-parts", "report-in-networks"],
)  # fmt: skip
def test_an_output_over_the_projects_own_files_is_refused_and_changes_nothing(lab, command, target, relation):
    before = snapshot(lab)
    result = run_cli(*command, "--out", str(lab / target), "-p", str(lab))
    assert_user_error(result, f"--out {lab / target}: {relation}; choose a path outside the project's files")
    assert snapshot(lab) == before


def test_a_file_the_tool_did_not_write_is_replaced_only_with_force_and_its_own_always(lab, tmp_path):
    theirs = tmp_path / "notes.npz"
    theirs.write_bytes(b"a lab's own file")
    refused = run_cli("episode", "template", "--out", str(theirs), "-p", str(lab))
    assert_user_error(refused, f"--out {theirs}: a file coadapt-lab did not write is there", "--force")
    assert theirs.read_bytes() == b"a lab's own file"
    assert run_cli("episode", "template", "--out", str(theirs), "--force", "-p", str(lab)).returncode == 0
    assert theirs.read_bytes() != b"a lab's own file"
    again = run_cli("episode", "template", "--out", str(theirs), "-p", str(lab))  # its own: replaced
    assert again.returncode == 0, again.stderr

    policy = tmp_path / "policy.onnx"
    policy.with_name("policy.onnx.json").write_text("{}")  # a JSON of the lab's where the sidecar goes
    assert_user_error(
        run_cli("export-policy", "--population", "--out", str(policy), "-p", str(lab)),
        f"--out {policy}.json: a file coadapt-lab did not write is there",
    )
    assert not policy.exists()
    policy.with_name("policy.onnx.json").unlink()
    assert run_cli("export-policy", "--population", "--out", str(policy), "-p", str(lab)).returncode == 0
    assert run_cli("export-policy", "--population", "--out", str(policy), "-p", str(lab)).returncode == 0

    folder = tmp_path / "cad-work"  # export-parts replaces its folder whole: never a lab's folder
    folder.mkdir()
    (folder / "bracket.step").write_text("the lab's CAD")
    assert_user_error(
        run_cli("export-parts", "--out", str(folder), "-p", str(lab)),
        f"--out {folder}: a folder coadapt-lab did not write is there",
    )
    assert (folder / "bracket.step").read_text() == "the lab's CAD"
