"""Hostile episode files (issue 21): values that would be stored as inf, zip-level tricks, members
that unpack far beyond what an episode needs, metadata bombs and physically impossible values.
Each is refused with one `error:` line naming the file, no traceback, and coadapt.db unchanged."""

import io
import json
import zipfile

import numpy as np
import pytest
from conftest import assert_user_error, run_cli

from coadapt_lab.episodes.episode import Episode
from coadapt_lab.episodes.episode_file import write_episode_file
from coadapt_lab.project.directory import init_project, start_design


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    root = tmp_path_factory.mktemp("hostile") / "lab"
    with init_project(root, robot="daisy", seed=0, preset="quick") as project:
        start_design(project, project.design_space.original().as_dict(), "initial")
    return root


def _good(tmp_path) -> dict[str, np.ndarray]:
    """The fields of a valid file, as numpy arrays (to be mutated)."""
    rng = np.random.default_rng(0)
    observations = (0.1 * rng.normal(size=(9, 43))).astype(np.float32)
    observations[0, 41] = 0.0
    observations[:, 42] += 0.24
    poses = np.zeros((9, 7), np.float32)
    poses[:, 6], poses[:, 2] = 1.0, 0.24
    episode = Episode(observations, rng.uniform(-1, 1, (8, 18)).astype(np.float32), np.zeros(8, np.float32),
                      False, True, poses)  # fmt: skip
    path = tmp_path / "good.npz"
    write_episode_file(path, episode, {"robot": "daisy", "design_id": 1}, 20.0)
    with np.load(path) as archive:
        return {name: archive[name] for name in archive.files}


def _npz(path, fields, compression=zipfile.ZIP_DEFLATED):
    with zipfile.ZipFile(path, "w", compression=compression) as archive:
        for name, array in fields.items():
            buffer = io.BytesIO()
            np.save(buffer, array)
            archive.writestr(f"{name}.npy", buffer.getvalue())
    return path


def _refused(lab, path, *needles):
    before = (lab / "coadapt.db").read_bytes()
    result = run_cli("ingest-episodes", str(path), "-p", str(lab), "--no-train")
    assert_user_error(result, str(path.name), *needles)
    assert (lab / "coadapt.db").read_bytes() == before


@pytest.mark.parametrize(
    "field, value, needle",
    [
        ("observations", 1e39, "beyond float32"),
        ("rewards", 1e39, "beyond float32"),
        ("base_poses", 1e300, "beyond float32"),
    ],
)
def test_values_finite_in_float64_but_not_in_float32_are_refused(lab, tmp_path, field, value, needle):
    """The brick: stored as inf, these made every later checkpoint NaN."""
    fields = _good(tmp_path)
    array = fields[field].astype(np.float64)
    array.flat[5] = value
    fields[field] = array
    _refused(lab, _npz(tmp_path / "big.npz", fields), field, needle)


def test_an_infinite_control_rate_and_other_dtypes_are_refused(lab, tmp_path):
    fields = _good(tmp_path)
    _refused(lab, _npz(tmp_path / "inf.npz", {**fields, "control_hz": np.array(np.inf)}), "control_hz")
    half = {**fields, "observations": fields["observations"].astype(np.float16)}
    _refused(lab, _npz(tmp_path / "half.npz", half), "observations has dtype float16")


def test_impossible_physical_values_are_refused(lab, tmp_path):
    fields = _good(tmp_path)
    bent = fields["observations"].copy()
    bent[3, 1] = 7.0  # a shoulder at 7 rad: degrees fed as radians, or a wrapped encoder
    _refused(lab, _npz(tmp_path / "bent.npz", {**fields, "observations": bent}), "leg1/shoulder/position = 7")
    poses = fields["base_poses"].copy()
    poses[2, 3:7] = [0.0, 0.0, 0.0, 2.0]
    _refused(lab, _npz(tmp_path / "q.npz", {**fields, "base_poses": poses}), "unit quaternion")


def test_zip_level_tricks_are_one_line_each(lab, tmp_path):
    fields = _good(tmp_path)
    good = _npz(tmp_path / "g.npz", fields)
    data = bytearray(good.read_bytes())
    # corrupt deflate data: flip bytes inside the first member's compressed stream
    offset = data.index(b"observations.npy") + len("observations.npy") + 40
    data[offset : offset + 16] = bytes(16)
    (tmp_path / "corrupt.npz").write_bytes(bytes(data))
    _refused(lab, tmp_path / "corrupt.npz", "not readable")
    # a member flagged encrypted
    flagged = bytearray(good.read_bytes())
    central = flagged.index(b"PK\x01\x02")
    flagged[central + 8] |= 0x1
    (tmp_path / "encrypted.npz").write_bytes(bytes(flagged))
    _refused(lab, tmp_path / "encrypted.npz", "encrypted")
    _refused(lab, _npz(tmp_path / "bz.npz", fields, zipfile.ZIP_BZIP2), "compression method 12")
    with zipfile.ZipFile(tmp_path / "odd.npz", "w") as archive:
        archive.writestr("observations", b"not npy")
    _refused(lab, tmp_path / "odd.npz", "member 'observations'", "one .npy member per field")
    with zipfile.ZipFile(tmp_path / "junk.npz", "w") as archive:
        archive.writestr("observations.npy", b"\x93NUMPY junk")
    _refused(lab, tmp_path / "junk.npz", "not readable .npy data")
    np.save(tmp_path / "plain.npy", fields["observations"])
    (tmp_path / "plain.npz").write_bytes((tmp_path / "plain.npy").read_bytes())
    _refused(lab, tmp_path / "plain.npz", "not a readable .npz episode file")


def test_members_that_unpack_beyond_any_episode_are_refused_before_they_are_read(lab, tmp_path):
    fields = _good(tmp_path)
    # 50 MB of zeros in a 50 kB file: more than the largest episode max_episode_steps allows
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in fields.items():
            if name == "rewards":
                continue
            buffer = io.BytesIO()
            np.save(buffer, array)
            archive.writestr(f"{name}.npy", buffer.getvalue())
        with archive.open("rewards.npy", "w") as member:
            for _ in range(50):
                member.write(bytes(1 << 20))
    assert path.stat().st_size < 200_000
    _refused(lab, path, "declares", "bytes: expected at most")
    # a .npy header that declares 10^12 rows
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f4", "fortran_order": False, "shape": (10**12, 43)}
    )
    with zipfile.ZipFile(tmp_path / "huge-shape.npz", "w") as archive:
        for name, array in fields.items():
            buffer = io.BytesIO()
            np.save(buffer, array)
            archive.writestr(
                f"{name}.npy", header.getvalue() if name == "observations" else buffer.getvalue()
            )
    _refused(lab, tmp_path / "huge-shape.npz", "not readable .npy data")


@pytest.mark.parametrize(
    "metadata, needle",
    [
        ('{"robot": "daisy", "design_id": 1e30}', "metadata.design_id"),
        ('{"robot": "daisy", "design_id": ' + "9" * 5000 + "}", "metadata"),
        ('{"robot": "daisy", "design": {"front_upper": ' + "9" * 400 + "}}", "metadata.design"),
        ('{"robot": "daisy", "x": ' + "[" * 200_000 + "]" * 200_000 + "}", "metadata is"),
        ('{"robot": "daisy", "x": ' + "[" * 40 + "]" * 40 + "}", "nests deeper"),
    ],
)
def test_metadata_bombs_are_refused(lab, tmp_path, metadata, needle):
    fields = _good(tmp_path)
    _refused(lab, _npz(tmp_path / "meta.npz", {**fields, "metadata": np.array(metadata)}), needle)


def test_the_refused_files_leave_a_valid_file_importable(lab, tmp_path):
    path = _npz(tmp_path / "fine.npz", _good(tmp_path))
    result = run_cli("ingest-episodes", str(path), "-p", str(lab), "--no-train")
    assert result.returncode == 0, result.stderr
    assert json.loads(run_cli("status", "-p", str(lab), "--json").stdout)["totals"]["episodes"] == 1


def test_rewards_beyond_any_task_are_refused(lab, tmp_path):
    fields = _good(tmp_path)
    _refused(
        lab,
        _npz(tmp_path / "r.npz", {**fields, "rewards": np.full(8, 1e5, np.float32)}),
        "rewards reach 1e+05",
    )


def test_training_that_turns_the_networks_non_finite_is_undone(tmp_path, caplog):
    """Defence in depth: an episode stored before these checks (1e39 rewards stored as inf) must not brick
    the project: its round is skipped, the networks stay as they were and keep learning after."""
    import torch
    from conftest import configure

    from coadapt_lab.learn.learner import Learner
    from coadapt_lab.trials.ingest import store_episode

    with init_project(tmp_path / "lab", robot="daisy", seed=0, preset="quick") as project:
        project = configure(project, sac__hidden_size=16, sac__batch_size=8,
                            schedule__individual_updates_per_episode=4, schedule__population_policy_episodes=0)  # fmt: skip
        start_design(project, project.design_space.original().as_dict(), "initial")
        fields = _good(tmp_path)
        sane = Episode(
            fields["observations"],
            fields["actions"],
            np.zeros(8, np.float32),
            False,
            True,
            fields["base_poses"],
        )
        first = store_episode(project, 1, sane)
        learner = Learner.open(project)
        learner.catch_up()
        before = {k: v.clone() for k, v in learner.agent.individual.actor.state_dict().items()}
        from dataclasses import replace

        poisoned = store_episode(
            project, 1, replace(sane, rewards=np.full(8, np.inf, np.float32), truncated=False)
        )
        learner.add_stored_episode(poisoned, 1, replace(sane, rewards=np.full(8, np.inf, np.float32)))
        learner.catch_up()
        assert learner.skipped_rounds == [poisoned] and learner.agent.is_finite()
        after = learner.agent.individual.actor.state_dict()
        assert all(torch.equal(before[k], after[k]) for k in before)
        assert "its updates were skipped" in caplog.text
        assert first < poisoned
        reopened = Learner.open(project)  # the checkpoint written after the skipped round
        assert reopened.agent.is_finite() and reopened.last_trained_episode == poisoned
