"""Rerun recordings, read back with rerun's own reader: entities, step counts, rewards, link
transforms against the model's forward kinematics and the simulation; the proposals recording;
`view`; and that a recording failure never costs an episode."""

import logging

import numpy as np
import pytest
from conftest import assert_user_error, run_cli
from test_ingest import episode_arrays, small, write_file

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.adapters.rollout import run_episode
from coadapt_lab.project.directory import episode_path, start_design
from coadapt_lab.propose.proposer import ProposalOptions, propose_next
from coadapt_lab.review.layout import RobotNames
from coadapt_lab.review.recording import read_recording, record_episode, record_proposals
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.rotations import quat_to_matrix
from coadapt_lab.robots.tasks import WalkForward
from coadapt_lab.trials.ingest import import_files, store_episode


def column(batches, name):
    return np.concatenate(
        [np.asarray(b.column(name).to_pylist(), dtype=object) for b in batches if name in b.schema.names]
    )


def transforms(batches):
    """(steps, 4, 4) from the Transform3D columns of a link's chunks, in step order."""
    rows = []
    for batch in batches:
        if "step" not in batch.schema.names:
            continue
        steps = batch.column("step").to_pylist()
        translations = batch.column("Transform3D:translation").to_pylist()
        rotations = batch.column("Transform3D:quaternion").to_pylist()
        for step, t, r in zip(steps, translations, rotations):
            m = np.eye(4)
            m[:3, :3] = quat_to_matrix(np.asarray(r[0]))
            m[:3, 3] = t[0]
            rows.append((step, m))
    rows.sort(key=lambda row: row[0])
    return np.array([m for _, m in rows])


@pytest.fixture
def lab(project):
    project = small(project, sim__episode_steps=25)
    start_design(project, project.design_space.original().as_dict(), "initial")
    return project


def simulated_episode(project):
    adapter = PyBulletSimAdapter(project.config.sim)
    adapter.mount(project.design_space.original())
    rng = np.random.default_rng(0)
    episode, _ = run_episode(adapter, lambda obs: rng.uniform(-0.3, 0.3, 18), 0, WalkForward())
    last_frames = adapter.link_world_frames()
    adapter.close()
    return episode, last_frames


def test_a_simulated_episode_reads_back_with_its_steps_rewards_and_link_transforms(lab):
    episode, sim_frames = simulated_episode(lab)
    episode_id = store_episode(lab, 1, episode)
    path = record_episode(lab, episode_id, 1, episode)
    assert path == episode_path(lab.recordings_dir, 1, episode_id) and path.is_file()
    data = read_recording(path)
    model = RobotModel(lab.design_space.original(), "daisy")
    names = RobotNames(model)
    for link in model.links:
        assert f"/{names.link_entity(link.name)}" in data
    assert "/world/robot/middle-left/upper" in data  # leg3: the middle pair's left leg
    for name in ("/rewards/reward", "/rewards/return", "/design", "/world/trail", "/joints/front-left/shoulder/target",
                 "/joints/front-left/shoulder/measured", "/world/robot/chassis/heading", "/episode", "/events"):  # fmt: skip
        assert name in data, sorted(data)
    rewards = column(data["/rewards/reward"], "Scalars:scalars")
    assert len(rewards) == episode.n_steps
    assert np.allclose([r[0] for r in rewards], episode.rewards, atol=1e-6)
    upper = transforms(data["/world/robot/middle-left/upper"])
    assert len(upper) == episode.n_steps + 1
    for step in (0, episode.n_steps // 2, episode.n_steps):
        expected = model.forward_kinematics(
            episode.observations[step, :18].astype(float), episode.base_poses[step].astype(float)
        )["leg3/upper"]
        assert np.allclose(upper[step], expected, atol=1e-5)
    assert np.allclose(upper[-1], sim_frames["leg3/upper"], atol=1e-4)  # and the simulation agrees


def test_an_imported_robot_file_is_recorded_by_forward_kinematics(lab, tmp_path):
    path = write_file(tmp_path / "robot.npz", episode_arrays(np.random.default_rng(0)))
    report = import_files(lab, [path], train=False, on_stored=lambda e, d, ep: record_episode(lab, e, d, ep))
    recorded = read_recording(episode_path(lab.recordings_dir, 1, report.imported[0][1]))
    assert len(transforms(recorded["/world/robot/chassis"])) == 16


def test_the_proposals_recording_holds_each_proposals_search(project):
    project = small(project, proposal__pso_particles=20, proposal__pso_iterations=5)
    propose_next(project, ProposalOptions("q", "pso", "random"))
    project.store.set_design_status(1, "retired")
    data = read_recording(record_proposals(project))
    assert "/designs/params/mm/front_upper" in data and "/designs/summary" in data


def test_view_prints_the_files_and_names_a_corrupt_recording(lab):
    episode, _ = simulated_episode(lab)
    record_episode(lab, store_episode(lab, 1, episode), 1, episode)
    result = run_cli("view", "--design", "1", "--print", "-p", str(lab.root))
    assert result.returncode == 0 and "episode-0001.rrd" in result.stdout and "rerun" in result.stdout
    (lab.recordings_dir / "design-0001" / "episode-0002.rrd").write_bytes(b"not a recording")
    assert_user_error(
        run_cli("view", "--design", "1", "--print", "-p", str(lab.root)), "episode-0002.rrd", "not a readable"
    )
    assert_user_error(run_cli("view", "--episode", "9", "--print", "-p", str(lab.root)), "episode-0009")


def test_a_failed_recording_is_a_warning_and_the_episode_is_kept(lab, caplog):
    lab.recordings_dir.rmdir()
    lab.recordings_dir.write_text("a file where the folder should be")
    episode, _ = simulated_episode(lab)
    episode_id = store_episode(lab, 1, episode)
    with caplog.at_level(logging.WARNING, logger="coadapt_lab"):
        assert record_episode(lab, episode_id, 1, episode) is None
    assert "could not record episode-0001" in caplog.text
    assert lab.store.episode(episode_id).n_steps == episode.n_steps


# what the viewer shows (issue 16) -------------------------------------------------------------
def _blueprint_views(path):
    """(kind, name, origin) of every view in the file's blueprint, and the container names."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    (blueprint,) = reader.blueprints()
    views, containers = [], []
    for chunk in reader.stream(store=blueprint).collect().stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "ViewBlueprint:class_identifier" in names:
            views.append(
                tuple(
                    batch.column(f"ViewBlueprint:{c}").to_pylist()[0][0]
                    for c in ("class_identifier", "display_name", "space_origin")
                )
            )
        if "ContainerBlueprint:display_name" in names:
            containers.append(batch.column("ContainerBlueprint:display_name").to_pylist()[0][0])
    return views, containers, reader.recordings()[0].application_id, blueprint.application_id


def _blueprint_values(path, component):
    """Every value of one component (e.g. "TimeAxis:view_range") in the file's blueprint."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    (blueprint,) = reader.blueprints()
    values = []
    for chunk in reader.stream(store=blueprint).collect().stream():
        batch = chunk.to_record_batch()
        if component in batch.schema.names:
            (value,) = batch.column(component).to_pylist()[0]
            values.append(value)
    return values


def test_every_plot_of_an_episode_runs_past_its_end_where_its_legend_sits(lab):
    """The legends in the top right corner, over the room past the episode's end: at the left
    they hid the first second of every plot; at the very end of the axis rerun halves the last
    tick's label (issue 38)."""
    episode, _ = simulated_episode(lab)
    path = record_episode(lab, store_episode(lab, 1, episode), 1, episode)
    seconds = episode.n_steps / episode.metadata["control_hz"]
    axes = [(v["start"], v["end"]) for v in _blueprint_values(path, "TimeAxis:view_range")]
    assert len(axes) == 19  # reward and return, and each of 18 joints
    assert set(axes) == {(0, round(seconds * 1.25 * 1e9))}
    from rerun.blueprint.components import Corner2D

    assert _blueprint_values(path, "PlotLegend:corner") == [Corner2D.RightTop.value] * 19


def _properties(data, group):
    (batch,) = [b for b in data[f"/__properties/{group}"]]
    return {
        name: batch.column(name).to_pylist()[0][0]
        for name in batch.schema.names
        if ":" not in name and name != "rerun.controls.RowId"
    }


def test_an_episode_recording_carries_its_layout_and_says_what_it_is(lab):
    episode, _ = simulated_episode(lab)
    path = record_episode(lab, store_episode(lab, 1, episode), 1, episode)
    views, containers, app_id, blueprint_app = _blueprint_views(path)
    assert app_id == blueprint_app and app_id.endswith("-episodes")
    kinds = {(kind, name): origin for kind, name, origin in views}
    label = f"design-0001/{path.stem}"
    assert kinds[("3D", f"robot — {label}")] == "/world"  # the view names what it shows
    reward_title = "reward and return — reward 1 = 0.066 m forward in a step, return the sum"
    assert kinds[("TimeSeries", reward_title)] == "/rewards"  # rerun 0.41 draws no axis titles
    assert kinds[("TimeSeries", "shoulder (moves upper), rad")].startswith("/joints/")
    joint_views = [origin for kind, _, origin in views if origin.startswith("/joints/")]
    assert len(joint_views) == 18 and "/joints/rear-right/elbow" in joint_views
    assert {"front-left", "middle-right", "rear-right"} <= set(containers)
    assert ("TextDocument", "design", "/design") in views and ("TextLog", "events", "/events") in views

    data = read_recording(path)
    facts = _properties(data, "episode")
    assert facts["source"] == "simulation" and facts["purpose"] == "train"
    assert facts["steps"] == episode.n_steps and facts["seed"] == 0
    assert facts["truncated"] is True and facts["end"] == "time limit: truncated"
    design = _properties(data, "design")
    assert design["label"] == "design-0001" and design["front_upper"] == "325.0 mm"
    assert _properties(data, "tool")["coadapt_lab"]
    rows = [b for b in data["/rewards/reward"] if "time" in b.schema.names]
    nanos = rows[0].column("time").cast("int64").to_pylist()
    assert nanos[20] == 1_050_000_000  # step 21 at 20 Hz: exact, from integer steps


def test_a_fall_is_an_event_at_its_step(lab, tmp_path):
    fallen = episode_arrays(np.random.default_rng(1))
    fallen.base_poses[9:, 2] = 0.05  # the chassis drops below fall_height (0.08 m) at step 9
    fallen.observations[9:, 42] = 0.05
    report = import_files(lab, [write_file(tmp_path / "fall.npz", fallen)], train=False)
    path = record_episode(lab, report.imported[0][1], 1, lab.store.episode(report.imported[0][1]))
    events = read_recording(path)["/events"]
    logged = sorted(
        (step, text[0])
        for b in events
        for step, text in zip(b.column("step").to_pylist(), b.column("TextLog:text").to_pylist())
    )
    assert (9, "fell: base 0.050 m high, below 0.08 m") in logged
    assert logged[-1][0] == fallen.n_steps and logged[-1][1].startswith("end: time limit")
    assert _properties(read_recording(path), "episode")["source"].startswith("recorded file")


def test_proposals_have_their_own_layout_and_follow_an_ingest(lab):
    lab = small(lab, schedule__eval_every=1)
    lab.close()
    root = str(lab.root)
    # --sync: the proposals are the subject here, training beside the trial is test_background_training's
    result = run_cli("ingest-episodes", "--adapter", "daisy-sim", "--episodes", "1", "--sync", "-p", root)
    assert result.returncode == 0, result.stderr
    path = lab.recordings_dir / "proposals.rrd"
    views, _, app_id, _ = _blueprint_views(path)
    assert app_id.endswith("-proposals")
    assert ("TimeSeries", "best evaluation: return", "/designs/return") in views
    assert ("TimeSeries", "critic: predicted value", "/designs/predicted") in views
    assert ("TimeSeries", "parameters (mm)", "/designs/params/mm") in views
    assert ("TimeSeries", "parameters (deg)", "/designs/params/deg") in views
    data = read_recording(path)
    best = column(data["/designs/return"], "Scalars:scalars")
    status = __import__("json").loads(run_cli("status", "--json", "-p", root).stdout)
    assert [b[0] for b in best] == [pytest.approx(status["designs"][0]["best_evaluation"]["return"])]
    upper = column(data["/designs/params/mm/front_upper"], "Scalars:scalars")
    assert [u[0] for u in upper] == [pytest.approx(325.0)]  # mm, as the lab reads it
    assert ("BarChart", "search for the design at the cursor: best predicted value per iteration",
            "/proposals/search") in views  # fmt: skip
    colours = [
        column(data[f"/designs/params/{unit}/{name}"], "SeriesPoints:colors")[0][0]
        for name, unit in (("front_upper", "mm"), ("front_lower", "mm"), ("middle_upper", "mm"),
                           ("middle_lower", "mm"), ("rear_upper", "mm"), ("rear_lower", "mm"),
                           ("front_base_offset", "deg"), ("middle_base_offset", "deg"), ("rear_base_offset", "deg"))
    ]  # fmt: skip
    assert len(set(colours)) == 9  # every parameter its own colour
    (plane,) = column(data["/designs/plane"], "Points2D:positions")  # a lone design: at the centre
    assert np.allclose(plane, [[0.0, 0.0]])


def test_the_proposals_plots_keep_every_design_inside_and_the_legend_clear_of_them():
    """The design axis runs from 0 to well past the last design (no point on an edge, the legend's
    right-hand corner over no design, and at least 8 designs wide: closer, rerun labels every
    tick "#1"); each value axis spans its values with a margin."""
    from coadapt_lab.review.layout import design_axis, value_axis

    for n_designs in (2, 5, 30):
        view_range = design_axis(n_designs).view_range.as_arrow_array().to_pylist()[0]
        start, end = view_range["start"], view_range["end"]
        assert start == 0 and end >= max(8, 1.35 * (n_designs + 1))
    low, high = value_axis([-3.96, 1.92]).range.as_arrow_array().to_pylist()[0]
    assert low < -3.96 - 0.5 and high > 1.92 + 0.5
    assert value_axis([]) is None
    low, high = value_axis([0.5]).range.as_arrow_array().to_pylist()[0]
    assert low < 0.5 < high


def test_view_compare_puts_two_designs_best_evaluations_side_by_side(lab):
    from coadapt_lab.episodes.episode import Episode

    episode, _ = simulated_episode(lab)
    evaluation = Episode(**{**episode.__dict__, "purpose": "eval"})
    store_episode(lab, 1, evaluation)
    longer = lab.design_space.from_mapping({"front_upper": 0.4}, base=lab.design_space.original())
    start_design(lab, longer.as_dict(), "manual")
    root = str(lab.root)
    assert_user_error(
        run_cli("view", "--compare", "1", "2", "--print", "-p", root), "design-0002", "no evaluation"
    )
    store_episode(lab, 2, Episode(**{**evaluation.__dict__, "actions": evaluation.actions * 0.5}))
    result = run_cli("view", "--compare", "1", "2", "--print", "-p", root)
    assert result.returncode == 0, result.stderr
    assert "compare-design-0001-design-0002.rrd" in result.stdout
    data = read_recording(lab.recordings_dir / "compare-design-0001-design-0002.rrd")
    first = transforms(data["/world/design-0001/robot/chassis"])
    second = transforms(data["/world/design-0002/robot/chassis"])
    gap = first[0, 1, 3] - second[0, 1, 3]
    assert np.allclose(second[:, 1, 3], first[:, 1, 3] - gap, atol=1e-5)  # side by side, same motion
    # far enough apart that the robots never meet: the gap beyond the wider one's span
    frames = RobotModel(longer, "daisy").forward_kinematics(RobotModel(longer, "daisy").stand_pose)
    span = max(f[1, 3] for f in frames.values()) - min(f[1, 3] for f in frames.values())
    assert gap > span + 0.2
    assert {"/returns/design-0001", "/returns/design-0002", "/designs", "/events"} <= set(data)
    # which robot is which: each named above its body, in the colour of its return's line
    for label in ("design-0001", "design-0002"):
        (name,) = column(data[f"/world/{label}/robot/chassis/name"], "Points3D:labels")[0]
        line = column(data[f"/returns/{label}"], "SeriesLines:colors")[0][0]
        upper = column(data[f"/world/{label}/robot/front-left/upper"], "Mesh3D:albedo_factor")[0][0]
        assert name == label and upper == line
    events = [
        t
        for b in data["/events"]
        if "TextLog:text" in b.schema.names
        for t in b.column("TextLog:text").to_pylist()
    ]
    assert sorted(e[0].split(":")[0] for e in events) == ["design-0001", "design-0002"]  # each one's end
    table = column(data["/designs"], "TextDocument:text")[0][0]
    assert "| return |" in table and "| forward |" in table and "| fell |" in table
    (batch,) = data["/__properties/compared"]
    assert batch.column("designs").to_pylist()[0] == ["design-0001", "design-0002"]
    compared = lab.recordings_dir / "compare-design-0001-design-0002.rrd"
    views = {name: origin for _, name, origin in _blueprint_views(compared)[0]}
    assert views["return — the sum of rewards, 1 = 0.066 m forward in a step"] == "/returns"
    seconds = evaluation.n_steps / evaluation.metadata["control_hz"]
    axes = [(v["start"], v["end"]) for v in _blueprint_values(compared, "TimeAxis:view_range")]
    assert axes == [(0, round(seconds * 1.25 * 1e9))]  # past the end, where the legend sits


def test_the_proposals_recording_follows_each_stored_episode_during_a_run(lab):
    """proposals.rrd is brought up to date as each episode is stored, not after the batch: when
    the first evaluation is stored, the recording already shows its return."""
    from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
    from coadapt_lab.review.hooks import episode_recorder
    from coadapt_lab.trials.ingest import run_trials

    lab = small(lab, schedule__eval_every=1)
    recorder = episode_recorder(lab, True)
    seen = []

    def on_stored(episode_id, design_id, episode):
        recorder(episode_id, design_id, episode)
        data = read_recording(lab.recordings_dir / "proposals.rrd")
        batches = data.get("/designs/return", [])
        points = sum(b.num_rows for b in batches if "Scalars:scalars" in b.schema.names)
        seen.append((episode.purpose, points))

    adapter = PyBulletSimAdapter(lab.config.sim)
    try:
        run_trials(lab, adapter, "daisy-sim", 2, on_stored=on_stored)
    finally:
        adapter.close()
    assert seen == [("train", 0), ("eval", 1), ("train", 1), ("eval", 1)], seen


@pytest.mark.parametrize(("robot", "joint", "title"), [
    ("daisy", "leg1/shoulder", "shoulder (moves upper), rad"),
    ("half-cheetah", "bthigh", "bthigh (moves bthigh), torque N*m, angle rad"),
])  # fmt: skip
def test_a_joint_s_plot_names_its_units_in_its_title(robot, joint, title):
    """rerun 0.41 draws no axis titles: a position joint's plot holds angles, a torque joint's
    its commanded torque beside its measured angle."""
    space = DesignSpace.for_robot(robot)
    assert RobotNames(RobotModel(space.original(), robot)).joint_title(joint) == title
