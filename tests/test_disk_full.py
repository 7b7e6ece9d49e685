"""A full disk (issue 21): an import that runs out of space stops with one line, every episode it
reported is stored and every stored one was reported, the database stays whole, and the same
command finishes the job once there is space. Tested on a real, small tmpfs."""

import sqlite3
import subprocess
from contextlib import closing

import pytest
from conftest import run_cli
from test_quarantine import _lab, episode_files  # noqa: F401 (a fixture)

FREE_BYTES = (0, 40_000, 120_000)  # not enough to open, to store the first file, to train on it


@pytest.fixture
def small_disk(tmp_path):
    """A 16 MB tmpfs (needs the right to mount: skipped where the machine does not give it)."""
    mount_point = tmp_path / "disk"
    mount_point.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(mount_point)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip("cannot mount a tmpfs here: a full disk needs a small file system to test")
    try:
        yield mount_point
    finally:
        unmounted = subprocess.run(["umount", str(mount_point)], capture_output=True, text=True)
        assert unmounted.returncode == 0, unmounted.stderr


def _fill(disk, leave: int):
    """Fill the disk until `leave` bytes are free."""
    import os

    stat = os.statvfs(disk)
    free = stat.f_bavail * stat.f_frsize
    with open(disk / "filler", "wb") as handle:
        handle.write(b"\0" * max(0, free - leave))


def _stored_ids(root):
    with closing(sqlite3.connect(root / "coadapt.db")) as db:
        assert db.execute("pragma integrity_check").fetchone() == ("ok",)
        return {row[0] for row in db.execute("select id from episodes")}


@pytest.mark.parametrize("leave", FREE_BYTES)
def test_an_import_onto_a_full_disk_keeps_exactly_what_it_reported(small_disk, episode_files, leave):  # noqa: F811
    with _lab(small_disk / "lab") as lab:
        root = lab.root
    _fill(small_disk, leave)
    files = list(map(str, episode_files))
    result = run_cli("ingest-episodes", *files, "-p", str(root), "--no-record")
    assert "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    reported = {
        int(line.rsplit("episode-", 1)[1]) for line in result.stdout.splitlines() if " as episode-" in line
    }
    if result.returncode == 0:
        assert reported == {1, 2, 3, 4} and not errors
    else:
        assert result.returncode == 1 and len(errors) == 1, result.stderr
        assert "No space left on device" in errors[0] or "is full" in errors[0], errors[0]
    (small_disk / "filler").unlink()  # (SQLite needs a little space even to read a WAL database)
    assert _stored_ids(root) == reported
    again = run_cli("ingest-episodes", *files, "-p", str(root), "--no-record")
    assert again.returncode == 0, again.stderr
    assert _stored_ids(root) == {1, 2, 3, 4}
    with closing(sqlite3.connect(root / "coadapt.db")) as db:  # every episode trained on, in the end
        assert db.execute("select max(after_episode_id) from checkpoints").fetchone() == (4,)
    assert not list(root.rglob("*.tmp")), "temporary files of the refused writes are gone"
