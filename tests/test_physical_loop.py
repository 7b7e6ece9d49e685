"""The physical loop without the simulation (issue 20), as a lab with a real robot goes round it:
conventions ingest can check, as-built designs that match within tolerance, a schedule that says
what to run when it cannot exploit, warnings where a lab could lose a proposal, progress against
each design's budget, and trials logged as CSV."""

import csv
import json

import numpy as np
import pytest
from conftest import assert_user_error, configure, run_cli

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.episodes.episode_file import read_episode_file, write_episode_file
from coadapt_lab.errors import LabError
from coadapt_lab.project.directory import init_project, open_project, start_design
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.trials.ingest import run_trials


def _small(project, **extra):
    return configure(
        project,
        **{
            "sim__episode_steps": 12, "sac__hidden_size": 32, "sac__batch_size": 32,
            "schedule__individual_updates_per_episode": 3, "schedule__population_updates_per_episode": 2,
            "schedule__population_policy_episodes": 1, "schedule__eval_every": 100, **extra,
        },
    )  # fmt: skip


@pytest.fixture
def lab(tmp_path):
    """A quick project with one design and a simulated trial written as a robot's file would be."""
    with init_project(tmp_path / "lab", robot="daisy", seed=0, preset="quick") as project:
        project = _small(project)
        start_design(project, project.design_space.original().as_dict(), "initial")
        adapter = PyBulletSimAdapter(project.config.sim)
        adapter.mount(project.design_space.original())
        from coadapt_lab.adapters.rollout import run_episode

        episode, _ = run_episode(adapter, lambda o: np.zeros(18), 0, project.config.task)
        adapter.close()
        project.close()
    return tmp_path / "lab", episode


def _write(path, episode, control_hz=20.0, **metadata):
    write_episode_file(
        path, episode, {"robot": "daisy", "design_id": 1, **metadata}, control_hz, with_rewards=False
    )
    return path


# conventions ingest checks ------------------------------------------------------------------
def test_a_file_at_another_control_rate_is_refused_resampled_or_forced(lab, tmp_path):
    root, episode = lab
    fast = _write(tmp_path / "fast.npz", episode, control_hz=40.0)
    assert_user_error(
        run_cli("ingest-episodes", str(fast), "-p", str(root), "--no-train"),
        "control_hz = 40",
        "20 Hz",
        "--resample",
    )
    resampled = run_cli("ingest-episodes", str(fast), "-p", str(root), "--no-train", "--resample")
    assert resampled.returncode == 0, resampled.stderr
    forced = run_cli(
        "ingest-episodes",
        str(_write(tmp_path / "f.npz", episode, 40.0, note="x")),
        "-p",
        str(root),
        "--no-train",
        "--force",
    )
    assert forced.returncode == 0, forced.stderr
    with open_project(root) as project:
        first, second = project.store.episode_summaries()
        assert first.n_steps == episode.n_steps // 2  # 12 steps at 40 Hz are 6 at 20 Hz
        assert second.n_steps == episode.n_steps
        stored = {"observations": project.store.episode(first.id).observations}
    # the resampled trial keeps every second observation of the original exactly
    np.testing.assert_allclose(
        stored["observations"], episode.observations[::2][: first.n_steps + 1], atol=1e-6
    )


def test_a_file_whose_yaw_does_not_start_at_zero_is_refused(lab, tmp_path):
    root, episode = lab
    observations = episode.observations.copy()
    observations[:, 41] += 1.2  # a motion-capture yaw fed as it is
    from dataclasses import replace

    turned = _write(tmp_path / "turned.npz", replace(episode, observations=observations))
    assert_user_error(
        run_cli("ingest-episodes", str(turned), "-p", str(root)),
        "base/yaw = 1.2",
        "heading at the episode's start",
    )


# as built -----------------------------------------------------------------------------------
def test_as_built_matches_within_tolerance_and_force_takes_a_file_beyond_it(lab, tmp_path):
    root, episode = lab
    built = {"front_upper": 0.33}  # 5 mm from the proposal's 0.325: within 10 mm
    assert run_cli("design", "as-built", "1", "--param=front_upper=0.33", "-p", str(root)).returncode == 0
    near = _write(tmp_path / "near.npz", episode, design={"front_upper": 0.331})  # 1 mm off
    assert run_cli("ingest-episodes", str(near), "-p", str(root), "--no-train").returncode == 0
    far = _write(tmp_path / "far.npz", episode, design={"front_upper": 0.36}, n=2)
    assert_user_error(
        run_cli("ingest-episodes", str(far), "-p", str(root), "--no-train"),
        "recorded as-built vector",
        "--force",
    )
    assert run_cli("ingest-episodes", str(far), "-p", str(root), "--no-train", "--force").returncode == 0
    shown = run_cli("design", "show", "1", "-p", str(root))
    assert "as built" in shown.stdout and "330.0 mm" in shown.stdout and "325.0 mm" in shown.stdout
    with open_project(root) as project:
        assert project.store.design(1).as_built["front_upper"] == built["front_upper"]  # kept


def test_after_a_forced_as_built_the_tools_own_template_is_accepted(lab, tmp_path):
    root, _ = lab
    assert (
        run_cli("design", "as-built", "1", "--param=rear_lower=0.2", "--force", "-p", str(root)).returncode
        == 0
    )
    template = tmp_path / "template.npz"
    assert run_cli("episode", "template", "--out", str(template), "-p", str(root)).returncode == 0
    ran = run_cli("ingest-episodes", str(template), "-p", str(root), "--no-train")
    assert ran.returncode == 0, ran.stderr


# the schedule never stalls silently ---------------------------------------------------------
def test_an_untrained_population_critic_says_what_to_run_and_force_warns(tmp_path):
    with init_project(tmp_path / "lab", robot="daisy", seed=0, preset="quick") as project:
        # a small search: the subject is what the schedule says (on the kit's geometry most
        # designs an untrained critic leads to fail the support check, at 0.1-0.4 s each)
        project = _small(project, schedule__n_initial_designs=1, schedule__episodes_initial_design=2,
                         proposal__min_episodes_to_exploit=2, proposal__pso_particles=50,
                         proposal__pso_iterations=10)  # fmt: skip
        start_design(project, project.design_space.original().as_dict(), "initial")
        adapter = PyBulletSimAdapter(project.config.sim)
        run_trials(project, adapter, "pybullet-sim", 2)  # the first design: no population training
        adapter.close()
        project.close()
    root = tmp_path / "lab"
    assert_user_error(run_cli("next-design", "-p", str(root)), "untrained", "coadapt-lab train --updates")
    forced = run_cli("next-design", "-p", str(root), "--force", "--json")
    assert forced.returncode == 0, forced.stderr
    assert json.loads(forced.stdout)["warning"].startswith("untrained critic")
    assert run_cli("design", "abandon", "2", "-p", str(root)).returncode == 0
    assert run_cli("train", "--updates", "5", "-p", str(root)).returncode == 0
    trained = run_cli("next-design", "-p", str(root), "--json")
    assert trained.returncode == 0, trained.stderr
    assert "warning" not in json.loads(trained.stdout)


def test_design_add_warns_near_an_infeasible_design_and_says_it_replaces_the_proposal(tmp_path):
    root = tmp_path / "lab"
    run_cli("init", str(root), "--preset", "quick")
    assert run_cli("next-design", "-p", str(root)).returncode == 0
    assert (
        run_cli(
            "design", "abandon", "1", "--infeasible", "--reason", "shoulder stalls", "-p", str(root)
        ).returncode
        == 0
    )
    assert run_cli("next-design", "-p", str(root)).returncode == 0  # design 2, proposed
    with open_project(root) as project:
        stock = project.store.design(1).params
    near = {**stock, "front_upper": stock["front_upper"] + 0.001}
    added = run_cli("design", "add", *[f"--param={k}={v}" for k, v in near.items()], "-p", str(root))
    assert added.returncode == 0, added.stderr
    assert "keep-out of infeasible design-0001 (shoulder stalls)" in added.stderr
    assert "design-0002 is no longer the current design (abandoned)" in added.stderr


# visibility -----------------------------------------------------------------------------------
def test_status_shows_each_designs_episodes_against_its_budget_and_init_points_to_next_design(lab):
    root, _ = lab
    status = json.loads(run_cli("status", "-p", str(root), "--json").stdout)
    assert status["designs"][0]["episode_budget"] == 10  # quick preset's initial budget
    assert "0/10" in run_cli("status", "-p", str(root)).stdout
    fresh = run_cli("init", str(root.parent / "fresh"))
    assert "Next: coadapt-lab next-design" in fresh.stderr
    proposed = run_cli("next-design", "-p", str(root.parent / "fresh"))
    assert "initial by initial" not in proposed.stdout and "search took" not in proposed.stdout


# trials logged as CSV ------------------------------------------------------------------------
def _number(value) -> str:
    return repr(float(value))


def _csv_of(path, episode, model, control_hz, times=None):
    """The trial as a lab's logger would write it: positions, velocities, targets, base pose."""
    names = model.joint_names
    n = len(names)
    times = np.arange(episode.n_steps + 1) / control_hz if times is None else times
    targets = np.vstack(
        [
            [model.action_to_positions(a) for a in episode.actions],
            model.action_to_positions(episode.actions[-1]),
        ]
    )
    header = [
        "time",
        *(f"{j}/position" for j in names),
        *(f"{j}/velocity" for j in names),
        *(f"{j}/target" for j in names),
    ]
    header += [
        "base/x",
        "base/y",
        "base/z",
        "base/qx",
        "base/qy",
        "base/qz",
        "base/qw",
        "base/vx",
        "base/vy",
        "base/vz",
    ]
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for t in range(episode.n_steps + 1):
            obs = episode.observations[t].astype(np.float64)
            writer.writerow([_number(times[t]), *map(_number, obs[:n]), *map(_number, obs[n : 2 * n]), *map(_number, targets[t]),
                             *map(_number, episode.base_poses[t].astype(np.float64)), *map(_number, obs[36:39])])  # fmt: skip
    return path


def test_a_csv_trial_round_trips_to_the_same_episode_as_the_npz_path(lab, tmp_path):
    root, episode = lab
    with open_project(root) as project:
        model = RobotModel(project.design_space.original())
        layout, task = project.episode_layout(), project.config.task
    direct = read_episode_file(_write(tmp_path / "direct.npz", episode), layout, task).episode
    logged = _csv_of(tmp_path / "trial.csv", episode, model, 20.0)
    converted = run_cli(
        "episode", "from-csv", str(logged), "--out", str(tmp_path / "csv.npz"), "-p", str(root)
    )
    assert converted.returncode == 0, converted.stderr
    via_csv = read_episode_file(tmp_path / "csv.npz", layout, task).episode
    np.testing.assert_allclose(via_csv.observations, direct.observations, atol=2e-5)
    np.testing.assert_allclose(via_csv.actions, direct.actions, atol=2e-5)
    np.testing.assert_allclose(via_csv.rewards, direct.rewards, atol=1e-4)
    np.testing.assert_allclose(via_csv.base_poses, direct.base_poses, atol=1e-6)
    assert (
        run_cli("ingest-episodes", str(tmp_path / "csv.npz"), "-p", str(root), "--no-train").returncode == 0
    )


def test_a_csv_logged_at_its_own_uneven_times_is_resampled_onto_the_control_rate(lab, tmp_path):
    root, episode = lab
    with open_project(root) as project:
        model = RobotModel(project.design_space.original())
    jitter = np.random.default_rng(0).uniform(-0.01, 0.01, episode.n_steps + 1)
    times = np.arange(episode.n_steps + 1) / 20.0 + jitter
    times[0] = 0.0
    logged = _csv_of(tmp_path / "uneven.csv", episode, model, 20.0, times)
    ran = run_cli("episode", "from-csv", str(logged), "--out", str(tmp_path / "u.npz"), "-p", str(root))
    assert ran.returncode == 0, ran.stderr
    assert "steps at 20 Hz" in ran.stdout
    assert run_cli("ingest-episodes", str(tmp_path / "u.npz"), "-p", str(root), "--no-train").returncode == 0


def test_a_bad_csv_is_one_line_naming_the_row_and_column_and_writes_nothing(lab, tmp_path):
    root, episode = lab
    with open_project(root) as project:
        model = RobotModel(project.design_space.original())
    logged = _csv_of(tmp_path / "bad.csv", episode, model, 20.0)
    lines = logged.read_text().splitlines()
    cells = lines[3].split(",")
    cells[5] = "nan"
    lines[3] = ",".join(cells)
    logged.write_text("\n".join(lines) + "\n")
    out = tmp_path / "bad.npz"
    result = run_cli("episode", "from-csv", str(logged), "--out", str(out), "-p", str(root))
    assert_user_error(result, "bad.csv:4", "leg2/shoulder/position", "finite number")
    assert not out.exists()


def test_the_report_lists_infeasible_designs_with_reasons_and_marks_as_built_values(lab, tmp_path):
    root, episode = lab
    assert run_cli("design", "as-built", "1", "--param=front_upper=0.33", "-p", str(root)).returncode == 0
    assert (
        run_cli("design", "as-built", "1", "--set=leg4/lower.length=0.322", "-p", str(root)).returncode == 0
    )
    assert (
        run_cli(
            "ingest-episodes", str(_write(tmp_path / "e.npz", episode)), "-p", str(root), "--no-train"
        ).returncode
        == 0
    )
    assert run_cli("design", "add", "--param=front_upper=0.5", "-p", str(root)).returncode == 0
    assert (
        run_cli(
            "design", "abandon", "2", "--infeasible", "--reason", "elbow hits chassis", "-p", str(root)
        ).returncode
        == 0
    )
    assert run_cli("report", "-p", str(root), "--out", str(tmp_path / "report")).returncode == 0
    text = (tmp_path / "report" / "report.md").read_text()
    assert "| design-0002 | infeasible | elbow hits chassis |" in text
    row = next(line for line in text.splitlines() if line.startswith("| design-0001"))
    assert "| as built |" in row and "330.0 mm" in row and "323.5 mm" in row  # middle_lower's mean
    assert "- design-0001: leg3/lower.length = 0.325, leg4/lower.length = 0.322" in text


def test_training_on_an_imported_file_reports_its_updates_as_they_go(lab, tmp_path):
    from coadapt_lab.trials.ingest import import_files

    root, episode = lab
    heard = []
    with open_project(root) as project:
        # trained on at once (a design's first episodes otherwise only collect, with no updates)
        project = configure(project, schedule__population_policy_episodes=0)
        report = import_files(project, [_write(tmp_path / "t.npz", episode)], train=True,
                              training=lambda done, total: heard.append((done, total)))  # fmt: skip
        project.close()
    assert report.trained_rounds == 1
    total = 3  # the individual updates of one round (the population does not train on design 1)
    assert heard and heard[-1] == (total, total) and all(done <= total for done, _ in heard)


def test_fix_on_a_reused_proposal_is_not_silently_ignored(tmp_path):
    root = tmp_path / "lab"
    run_cli("init", str(root), "--preset", "quick")
    assert run_cli("next-design", "-p", str(root)).returncode == 0  # design 1, no episodes yet
    again = run_cli("next-design", "-p", str(root), "--fix", "front_upper=0.325")  # what it has
    assert again.returncode == 0 and "is still the proposal" in again.stdout
    assert_user_error(
        run_cli("next-design", "-p", str(root), "--fix", "front_upper=0.2"),
        "design-0001 is still the proposal", "front_upper", "--replace",
    )  # fmt: skip


def test_a_lab_imports_its_own_evaluations_and_stopped_trials_from_csv(lab, tmp_path):
    """`from-csv --purpose eval` makes a deterministic evaluation (it ranks the design; nothing
    trains on it); `--truncated REASON` a trial stopped early, with its reason, as the adapter's
    own trials are stored; `--terminated` a fall. The contradictions are refused."""
    root, episode = lab
    with open_project(root) as project:
        model = RobotModel(project.design_space.original())
    logged = _csv_of(tmp_path / "trial.csv", episode, model, 20.0)
    cut_short = tmp_path / "cut.csv"  # the same trial, stopped after 6 steps
    cut_short.write_text("\n".join(logged.read_text().splitlines()[:8]) + "\n")

    def from_csv(name, *options, csv_file=logged):
        out = str(tmp_path / name)
        return run_cli("episode", "from-csv", str(csv_file), "--out", out, "-p", str(root), *options)

    assert from_csv("eval.npz", "--purpose", "eval").returncode == 0
    stopping = ("--truncated", "e-stop: a leg caught the cable")
    assert from_csv("stopped.npz", *stopping, csv_file=cut_short).returncode == 0
    imported = run_cli(
        "ingest-episodes",
        str(tmp_path / "eval.npz"),
        str(tmp_path / "stopped.npz"),
        "-p",
        str(root),
        "--json",
    )
    assert imported.returncode == 0, imported.stderr
    assert json.loads(imported.stdout)["trained_rounds"] == 1  # the training trial only
    with open_project(root) as project:
        evaluation, stopped = project.store.episode_summaries()
        assert (evaluation.purpose, stopped.purpose) == ("eval", "train")
        assert not stopped.terminated
        assert project.store.episode(stopped.id).metadata["stop_reason"] == "e-stop: a leg caught the cable"
        status = json.loads(run_cli("status", "-p", str(root), "--json").stdout)
    best = status["designs"][0]["best_evaluation"]  # what ranks the design: the imported evaluation
    assert best["episode_id"] == evaluation.id and best["return"] == pytest.approx(
        evaluation.episode_return, abs=1e-3
    )

    assert from_csv("x.npz", "--terminated", "--truncated", "fell").returncode == 2
    assert from_csv("x.npz", "--purpose", "test").returncode == 2
    assert_user_error(
        from_csv("x.npz", "--purpose", "eval", "--truncated", "e-stop"), "an evaluation stopped early"
    )
    assert not (tmp_path / "x.npz").exists()
    bad = _write(tmp_path / "bad-purpose.npz", episode, purpose="test")
    with open_project(root) as project:
        with pytest.raises(LabError, match=r"metadata.purpose = 'test': expected 'train' or 'eval'"):
            read_episode_file(bad, project.episode_layout(), project.config.task)


def _edited(path, row, column_name, value):
    """The CSV with one cell (data row `row`, 0 = the first sample) replaced."""
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[row + 1].split(",")
    cells[header.index(column_name)] = value
    lines[row + 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    "row, column, value, needles",
    [
        (-1, "time", "1e7", ("the samples span", "expected at most 100000 (ingest.max_episode_steps)")),
        (2, "base/x", "9" * 200_000, ("not a CSV row", "field larger than field limit")),
        (
            2,
            "leg1/shoulder/position",
            "1_0",
            (":4: leg1/shoulder/position = '1_0': expected a finite number",),
        ),
        (2, "base/x", "1e308", (":4: base/x = '1e308': expected a finite number within +-1e+09",)),
        (-1, "time", "1e17", ("time = '1e17': expected a finite number within",)),
        (3, "leg1/base/target", "100", (":5: leg1/base/target = 100: expected within the joint's limits",)),
        (3, "base/qw", "0", (":5: base/qx..qw has norm 0: expected a unit quaternion",)),
        (3, "leg1/elbow/position", "10", ("would be refused by ingest-episodes", "leg1/elbow")),
    ],
    ids=[
        "span-1e7-s",
        "huge-field",
        "underscore",
        "1e308",
        "time-1e17",
        "target-100-rad",
        "zero-quaternion",
        "position-10-rad",
    ],  # fmt: skip
)
def test_a_hostile_csv_is_one_line_and_writes_nothing(lab, tmp_path, row, column, value, needles):
    root, episode = lab
    with open_project(root) as project:
        model = RobotModel(project.design_space.original())
    logged = _csv_of(tmp_path / "trial.csv", episode, model, 20.0)
    if column == "base/qw":  # a zero quaternion: every component of the row's orientation
        for name in ("base/qx", "base/qy", "base/qz"):
            _edited(logged, row, name, "0")
    if row == -1:
        row = episode.n_steps
    _edited(logged, row, column, value)
    out = tmp_path / "trial.npz"
    result = run_cli("episode", "from-csv", str(logged), "--out", str(out), "-p", str(root))
    assert_user_error(result, *needles)
    assert not out.exists() and not list(tmp_path.glob(".trial.npz*"))
