"""ingest-episodes: trials on daisy-sim, the episode file importer (fuzzed: every bad file is
rejected with its message and the database is unchanged), as-built designs and kill -9 safety.
"""

import hashlib
import json
import signal
import time

import numpy as np
import pytest
from conftest import assert_user_error, configure, run_cli, spawn_cli

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.episodes.episode import Episode
from coadapt_lab.episodes.episode_file import write_episode_file
from coadapt_lab.learn.learner import Learner
from coadapt_lab.project.directory import open_project, start_design
from coadapt_lab.robots.tasks import WalkForward
from coadapt_lab.trials.ingest import import_files, run_trials, write_template


def small(project, **extra):
    """Trials of 12 steps and a handful of updates: the test is about data, not learning."""
    settings = dict(
        sim__episode_steps=12,
        sac__hidden_size=32,
        sac__batch_size=32,
        schedule__individual_updates_per_episode=3,
        schedule__population_updates_per_episode=2,
        schedule__population_policy_episodes=1,
        schedule__eval_every=2,
    )
    return configure(project, **{**settings, **extra})


@pytest.fixture
def lab(project):
    project = small(project)
    start_design(project, project.design_space.original().as_dict(), "initial")
    return project


def trials(project, n):
    adapter = PyBulletSimAdapter(project.config.sim)
    try:
        return run_trials(project, adapter, "daisy-sim", n)
    finally:
        adapter.close()


def test_trials_on_daisy_sim_store_n_episodes_and_a_second_run_continues(lab):
    first = trials(lab, 3)
    train = [e for e in first.episodes if e["purpose"] == "train"]
    assert len(train) == 3 and [e["policy"] for e in train] == ["population", "individual", "individual"]
    evals = [e for e in first.episodes if e["purpose"] == "eval"]
    assert len(evals) == 1  # after the second training episode (eval_every = 2)
    summaries = lab.store.episode_summaries()
    assert [s.design_id for s in summaries] == [1] * 4
    assert all(s.n_steps <= 12 for s in summaries)
    assert lab.store.design(1).status == "active"
    second = trials(lab, 2)
    assert [e["id"] for e in second.episodes][0] == first.episodes[-1]["id"] + 1
    learner = Learner.open(lab)
    n_train_steps = sum(s.n_steps for s in lab.store.episode_summaries() if s.purpose == "train")
    assert learner.replay.n_transitions == n_train_steps
    assert len(learner.replay.start_states()[0]) == 5
    assert learner.untrained_episodes() == []


# the file importer --------------------------------------------------------------------------
def episode_arrays(rng, n_steps=15):
    poses = np.zeros((n_steps + 1, 7), np.float32)
    poses[:, 6] = 1.0
    poses[:, 0] = np.linspace(0, 0.3, n_steps + 1)  # walks 0.3 m along +x, its heading
    poses[:, 2] = 0.24  # with the chassis up at its standing height
    observations = (0.1 * rng.normal(size=(n_steps + 1, 43))).astype(np.float32)
    observations[:, 42] += 0.24  # the chassis height
    observations[0, 41] = 0.0  # yaw counts from the start's heading (docs/conventions.md)
    return Episode(
        observations=observations,
        actions=rng.uniform(-1, 1, (n_steps, 18)).astype(np.float32),
        rewards=np.zeros(n_steps, np.float32),
        terminated=False,
        truncated=True,
        base_poses=poses,
    )


def write_file(path, episode, metadata=None, with_rewards=False):
    write_episode_file(
        path, episode, {"robot": "daisy", "design_id": 1, **(metadata or {})}, 20.0, with_rewards
    )
    return path


def edit_npz(path, **changes):
    """Rewrite fields of an episode file (None deletes one)."""
    with np.load(path, allow_pickle=False) as archive:
        fields = {k: archive[k] for k in archive.files}
    for key, value in changes.items():
        if value is None:
            fields.pop(key, None)
        else:
            fields[key] = value
    np.savez(path, **fields)
    return path


def database_bytes(project):
    digest = hashlib.sha256()
    for suffix in ("", "-wal"):
        path = project.root / f"coadapt.db{suffix}"
        if path.exists():
            digest.update(path.read_bytes())
    return digest.hexdigest()


def test_an_imported_file_is_stored_with_rewards_from_its_base_poses(lab, tmp_path):
    episode = episode_arrays(np.random.default_rng(0))
    report = import_files(lab, [write_file(tmp_path / "a.npz", episode)], train=False)
    assert len(report.imported) == 1 and not report.rejected
    stored = lab.store.episode(report.imported[0][1])
    expected = WalkForward().rewards(episode.base_poses.astype(np.float64), 20.0)
    assert np.allclose(stored.rewards, expected) and stored.episode_return > 0
    assert stored.source == "file:a.npz"
    again = import_files(lab, [tmp_path], train=False)
    assert again.skipped and not again.imported  # re-running an import is harmless


def bad_files(tmp_path, rng):
    """(name, file, words its error must contain) for every way a file can be wrong."""
    good = episode_arrays(rng)
    cases = []

    def case(name, words, **changes):
        path = write_file(tmp_path / f"{name}.npz", good)
        cases.append((name, edit_npz(path, **changes) if changes else path, words))

    not_npz = tmp_path / "notes.npz"
    not_npz.write_text("this is not an episode")
    cases.append(("not an npz", not_npz, ["not a readable .npz"]))
    cases.append(("missing", tmp_path / "missing.npz", ["no such file"]))
    truncated = write_file(tmp_path / "truncated.npz", good)
    truncated.write_bytes(truncated.read_bytes()[:200])
    cases.append(("truncated", truncated, ["not a readable .npz"]))
    nan = good.observations.copy()
    nan[3, 4] = np.nan
    case("nan", ["observations", "NaN or inf"], observations=nan)
    inf_actions = good.actions.copy()
    inf_actions[0, 0] = np.inf
    case("inf", ["actions", "NaN or inf"], actions=inf_actions)
    case("wide observations", ["observations", "(16, 43)"], observations=np.zeros((16, 44), np.float32))
    case("short observations", ["observations", "(16, 43)"], observations=np.zeros((10, 43), np.float32))
    case("wrong action dims", ["actions", "(T, 18)"], actions=np.zeros((15, 12), np.float32))
    case(
        "empty",
        ["0 steps"],
        actions=np.zeros((0, 18), np.float32),
        observations=np.zeros((1, 43), np.float32),
    )
    case(
        "huge",
        ["at most 100", "max_episode_steps"],
        actions=np.zeros((101, 18), np.float32),
        observations=np.zeros((102, 43), np.float32),
        base_poses=None,
        rewards=np.zeros(101, np.float32),
    )
    case("actions out of range", ["actions reach 2.99", "[-1, 1]"], actions=good.actions * 3)
    case("integer actions", ["actions", "dtype int64"], actions=np.zeros((15, 18), np.int64))
    case("unknown version", ["format_version = 9", "expected 1"], format_version=np.array(9))
    case("missing actions", ["'actions' is missing"], actions=None)
    case("no rewards", ["rewards", "base_poses"], base_poses=None)
    case("wrong rewards", ["rewards", "(15,)"], rewards=np.zeros(4, np.float32))
    case(
        "wrong design",
        ["design_id = 99", "does not exist"],
        metadata=np.array(json.dumps({"robot": "daisy", "design_id": 99})),
    )
    case("wrong robot", ["metadata.robot", "'daisy'"], metadata=np.array(json.dumps({"robot": "spot"})))
    case("bad metadata", ["metadata is not valid JSON"], metadata=np.array("{robot"))
    far = {"robot": "daisy", "design_id": 1, "design": {"front_upper": 0.45}}
    case("design far from its id", ["front_upper", "expected within"], metadata=np.array(json.dumps(far)))
    case("bad rate", ["control_hz"], control_hz=np.array(-5.0))
    return cases


def test_every_bad_file_is_rejected_with_its_reason_and_the_database_is_unchanged(lab, tmp_path):
    lab = configure(lab, ingest__max_episode_steps=100)
    for name, path, words in bad_files(tmp_path, np.random.default_rng(1)):
        before = database_bytes(lab)
        report = import_files(lab, [path], train=True)
        assert not report.imported and len(report.rejected) == 1, name
        message = report.rejected[0][1]
        assert str(path) in message, (name, message)
        for word in words:
            assert word in message, (name, message)
        assert database_bytes(lab) == before, name
    assert lab.store.episode_summaries() == []


def test_a_batch_import_reports_counts_and_exits_non_zero_on_a_rejection(lab, tmp_path):
    rng = np.random.default_rng(2)
    folder = tmp_path / "runs"
    folder.mkdir()
    write_file(folder / "1.npz", episode_arrays(rng))
    write_file(folder / "2.npz", episode_arrays(rng))
    edit_npz(write_file(folder / "3.npz", episode_arrays(rng)), format_version=np.array(7))
    lab.close()
    result = run_cli("ingest-episodes", str(folder), "--no-train", "-p", str(lab.root))
    assert result.returncode == 1
    assert "2 imported, 0 skipped, 1 rejected" in result.stdout
    assert_user_error(result, "3.npz", "format_version = 7")
    again = run_cli("ingest-episodes", str(folder / "1.npz"), "-p", str(lab.root))
    assert again.returncode == 0 and "0 imported, 1 skipped, 0 rejected" in again.stdout
    with open_project(lab.root) as project:
        assert len(project.store.episode_summaries()) == 2


def test_the_template_file_imports(lab, tmp_path):
    write_template(lab, tmp_path / "template.npz")
    report = import_files(lab, [tmp_path / "template.npz"], train=False)
    assert len(report.imported) == 1
    assert lab.store.episode(report.imported[0][1]).n_steps == 20


# as built -----------------------------------------------------------------------------------
def test_as_built_dimensions_are_checked_and_used_by_the_learner(lab):
    root = str(lab.root)
    assert_user_error(
        run_cli("design", "as-built", "1", "--param", "front_upper=0.40", "-p", root),
        "front_upper",
        "expected within 0.01",
        "--force",
    )
    assert run_cli("design", "as-built", "1", "--param", "front_upper=0.331", "-p", root).returncode == 0
    with open_project(lab.root) as project:
        assert project.store.design(1).as_built["front_upper"] == pytest.approx(0.331)
        scaled = Learner.open(project).scaled_design(1)
        assert scaled[0] == pytest.approx(project.design_space.to_unit(np.r_[0.331, [0.325] * 5, [0] * 3])[0])
    assert (
        run_cli("design", "as-built", "1", "--param", "front_upper=0.40", "--force", "-p", root).returncode
        == 0
    )


def test_a_file_carrying_a_measured_vector_records_it_as_built(lab, tmp_path):
    measured = {**lab.design_space.original().as_dict(), "middle_lower": 0.328}
    path = write_file(tmp_path / "m.npz", episode_arrays(np.random.default_rng(3)), {"design": measured})
    assert import_files(lab, [path], train=False).imported
    assert lab.store.design(1).as_built["middle_lower"] == pytest.approx(0.328)


# crash safety -------------------------------------------------------------------------------
def ingest_process(root, *extra):
    return spawn_cli(
        "ingest-episodes", "--adapter", "daisy-sim", "--episodes", "200", "-p", str(root), *extra
    )


def reported_episodes(process, n):
    """Read stderr until n training episodes are reported; returns their ids."""
    ids = []
    deadline = time.monotonic() + 120
    while len(ids) < n and time.monotonic() < deadline:
        line = process.stderr.readline()
        if not line:
            break
        if " train " in line:
            ids.append(int(line.split()[0].removeprefix("episode-")))
    return ids


def test_a_kill_during_training_keeps_every_reported_episode_and_ingest_goes_on(lab):
    lab = configure(lab, schedule__individual_updates_per_episode=200)  # the kill lands in training
    lab.close()
    process = ingest_process(lab.root)
    reported = reported_episodes(process, 3)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    assert len(reported) == 3
    with open_project(lab.root) as project:
        stored = {s.id for s in project.store.episode_summaries()}
        assert set(reported) <= stored
        learner = Learner.open(project)  # opens; trains what the kill left untrained
        learner.catch_up()
        assert learner.untrained_episodes() == []
    result = run_cli("ingest-episodes", "--adapter", "daisy-sim", "--episodes", "1", "-p", str(lab.root))
    assert result.returncode == 0, result.stderr


# The two Ctrl-C tests below run without training: no round between the episodes, so the signal
# lands in the episode whatever a round costs on this machine (the first one loads torch's
# compiler machinery, 1.5 s); a stop in training is test_a_kill_during_training_... above.
def test_ctrl_c_stores_the_episode_in_flight_and_exits_130(lab):
    lab = configure(lab, sim__episode_steps=400)
    lab.close()
    process = ingest_process(lab.root, "--no-train")
    reported_episodes(process, 1)
    time.sleep(0.5)  # into the next episode's steps
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr and "run the same command to continue" in stderr
    with open_project(lab.root) as project:
        last = project.store.episode_summaries()[-1]
        assert last.truncated and 0 < last.n_steps < 400
    assert f"stored as episode-{last.id:04d} (truncated at {last.n_steps} steps)" in stderr


def test_ctrl_c_during_an_evaluation_says_it_was_dropped(lab):
    lab = configure(lab, sim__episode_steps=3000, schedule__eval_every=1)
    lab.close()
    process = ingest_process(lab.root, "--no-train")
    reported_episodes(process, 1)  # the evaluation after it starts now (3000 steps, seconds)
    time.sleep(0.3)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "interrupted: the evaluation in flight was dropped" in stderr and "Traceback" not in stderr
    with open_project(lab.root) as project:
        assert [e.purpose for e in project.store.episode_summaries()] == ["train"]


def test_an_evaluation_a_stop_left_owed_runs_first_and_finishes_the_design(lab):
    """A kill or Ctrl-C between a design's last training episode and its evaluation left the
    design without it, and `run` moved on to the next design: the evaluation is owed, run first
    by the next trials, and the design is finished only with it."""
    from coadapt_lab.propose.schedule import evaluations_owed, finished_designs

    lab = configure(lab, schedule__eval_every=0, schedule__episodes_initial_design=2)
    trials(lab, 2)  # as if stopped before the evaluation
    lab = configure(lab, schedule__eval_every=2)
    assert evaluations_owed(lab, 1) == 1 and finished_designs(lab) == []
    report = trials(lab, 0)
    assert [e["purpose"] for e in report.episodes] == ["eval"]
    assert evaluations_owed(lab, 1) == 0 and finished_designs(lab) == [1]
    assert [e["purpose"] for e in trials(lab, 0).episodes] == []  # owed once, run once
