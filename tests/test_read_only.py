"""A project on a read-only disk or share (issue 21): the commands that only read work and write
nothing; a writer is refused in one line."""

import subprocess

import pytest
from conftest import assert_user_error, run_cli


@pytest.fixture
def read_only_lab(tmp_path):
    """A project seen through a read-only bind mount (needs the right to mount: skipped where the
    machine does not give it, as permissions alone do not stop root)."""
    source, view = tmp_path / "source", tmp_path / "view"
    source.mkdir()
    view.mkdir()
    assert run_cli("init", str(source / "lab"), "--preset", "quick").returncode == 0
    assert run_cli("next-design", "-p", str(source / "lab")).returncode == 0
    mounted = subprocess.run(["mount", "--bind", str(source), str(view)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip("cannot bind-mount here: a read-only project needs a read-only file system to test")
    try:
        if subprocess.run(["mount", "-o", "remount,ro,bind", str(view)], capture_output=True).returncode != 0:
            pytest.skip("cannot remount read-only here")
        yield source / "lab", view / "lab"
    finally:
        subprocess.run(["umount", str(view)], capture_output=True)


def test_readers_work_on_a_read_only_project_and_writers_are_refused(read_only_lab):
    source, lab = read_only_lab
    before = {p.name: p.read_bytes() for p in source.iterdir() if p.is_file()}
    status = run_cli("status", "-p", str(lab))
    assert status.returncode == 0, status.stderr
    assert "design-0001" in status.stdout
    assert run_cli("design", "show", "1", "-p", str(lab)).returncode == 0
    assert_user_error(
        run_cli("next-design", "--replace", "-p", str(lab)), "is read-only", "this command writes"
    )
    assert_user_error(run_cli("train", "-p", str(lab)), "is read-only")
    assert {p.name: p.read_bytes() for p in source.iterdir() if p.is_file()} == before


def test_a_project_the_user_cannot_write_opens_read_only(tmp_path, monkeypatch):
    """Without a mount: where the OS says the folder is not writable, the store opens read-only
    and a writer's lock is refused before any file is touched."""
    import coadapt_lab.project.directory as project_module
    from coadapt_lab.errors import ProjectReadOnly
    from coadapt_lab.project.directory import open_project, status_report

    assert run_cli("init", str(tmp_path / "lab"), "--preset", "quick").returncode == 0
    db = tmp_path / "lab" / "coadapt.db"
    before = db.read_bytes()
    monkeypatch.setattr(project_module.os, "access", lambda path, mode: False)
    with open_project(tmp_path / "lab") as project:
        assert project.read_only and status_report(project)["designs"] == []
        with pytest.raises(ProjectReadOnly, match="is read-only"):
            with project.lock():
                pass
    assert db.read_bytes() == before and not (tmp_path / "lab" / ".lock").exists()
