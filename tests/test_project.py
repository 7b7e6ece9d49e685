import os
import signal
import subprocess
import sys
import time

import pytest

from coadapt_lab.errors import ConfigError, ProjectExists, ProjectLocked, ProjectNotFound
from coadapt_lab.project.directory import find_project_root, init_project, open_project, start_design


def test_init_creates_the_project_directory_and_reopens(tmp_path):
    root = tmp_path / "lab"
    init_project(root, "daisy", 5, "paper").close()
    assert {p.name for p in root.iterdir()} >= {
        "coadapt.toml",
        "coadapt.db",
        "networks",
        "parts",
        "recordings",
    }
    with open_project(root) as project:
        assert project.seed == 5 and project.config.project.preset == "paper"
        assert project.config.provenance["coadapt_lab"]
        assert "torch" in project.config.provenance and "pybullet" in project.config.provenance
        assert project.store.events()[0]["command"] == "init"


def test_init_refuses_an_existing_project_and_a_non_empty_directory(tmp_path):
    init_project(tmp_path / "lab", "daisy", 0, "paper").close()
    before = sorted(p.name for p in (tmp_path / "lab").iterdir())
    with pytest.raises(ProjectExists):
        init_project(tmp_path / "lab", "daisy", 0, "paper")
    assert sorted(p.name for p in (tmp_path / "lab").iterdir()) == before
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("keep me")
    with pytest.raises(ProjectExists):
        init_project(tmp_path / "other", "daisy", 0, "paper")
    assert [p.name for p in (tmp_path / "other").iterdir()] == ["notes.txt"]


def test_init_with_an_unknown_robot_writes_nothing(tmp_path):
    with pytest.raises(ConfigError, match="unknown robot 'spot'"):
        init_project(tmp_path / "lab", "spot", 0, "paper")
    assert list(tmp_path.iterdir()) == []


def test_discovery_prefers_flag_then_env_then_parents(tmp_path, monkeypatch):
    a = tmp_path / "a"
    b = tmp_path / "b"
    init_project(a, "daisy", 0, "quick").close()
    init_project(b, "daisy", 0, "quick").close()
    (a / "parts" / "deep").mkdir()
    monkeypatch.delenv("COADAPT_PROJECT", raising=False)
    assert find_project_root(cwd=a / "parts" / "deep") == a.resolve()
    monkeypatch.setenv("COADAPT_PROJECT", str(b))
    assert find_project_root(cwd=a / "parts") == b.resolve()
    assert find_project_root(explicit=a) == a.resolve()
    monkeypatch.delenv("COADAPT_PROJECT")
    with pytest.raises(ProjectNotFound, match="not inside a coadapt-lab project"):
        find_project_root(cwd=tmp_path)


def test_a_second_writer_fails_fast_naming_the_holder(project):
    with project.lock():
        with pytest.raises(ProjectLocked, match=f"locked by PID {os.getpid()}"):
            with open_project(project.root) as other, other.lock():
                pass


def test_a_killed_lock_holder_does_not_block(project):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from coadapt_lab.project.directory import open_project\n"
            "p = open_project(sys.argv[1])\n"
            "with p.lock():\n    print('locked', flush=True); time.sleep(60)",
            str(project.root),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline().strip() == "locked"
    with pytest.raises(ProjectLocked, match=f"PID {holder.pid}"):
        with project.lock():
            pass
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    with project.lock():  # the OS released the dead holder's lock
        pass


def test_wait_blocks_until_the_holder_releases(project):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from coadapt_lab.project.directory import open_project\n"
            "p = open_project(sys.argv[1])\n"
            "with p.lock():\n    print('locked', flush=True); time.sleep(1.0)",
            str(project.root),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline().strip() == "locked"
    started = time.monotonic()
    with project.lock(wait=True):
        waited = time.monotonic() - started
    holder.wait()
    assert waited > 0.3


def test_a_new_design_retires_or_abandons_the_previous_one(project, space):
    first = start_design(project, space.original().as_dict(), "initial")
    second = start_design(project, space.original().as_dict(), "manual")
    assert project.store.design(first).status == "abandoned"
    assert project.store.current_design().id == second
