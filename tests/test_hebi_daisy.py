"""The hebi-daisy adapter (issue 17) against HEBI's imitation group (hebi-py's offline stand-in
for the modules: positions follow commands), with a fake motion-capture server on 127.0.0.1
feeding poses over the udp-json protocol."""

import json
import socket
import threading
import time
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import assert_user_error, configure, run_python
from hypothesis import given, settings
from hypothesis import strategies as st

from coadapt_lab.adapters.hebi_daisy import HebiDaisyAdapter, HebiDaisyImitation, module_names
from coadapt_lab.adapters.joint_calibration import JointCalibration
from coadapt_lab.adapters.pose_sources import UdpJsonPoseSource, open_pose_source
from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.adapters.rollout import run_episode
from coadapt_lab.episodes.episode_file import write_episode_file
from coadapt_lab.errors import AdapterError
from coadapt_lab.project.config import SimConfig
from coadapt_lab.project.directory import start_design
from coadapt_lab.resources import robot_description_path
from coadapt_lab.robots.tasks import WalkForward
from coadapt_lab.trials.ingest import import_files

pytest.importorskip("hebi")
FAST = SimConfig(control_hz=100.0, episode_steps=12)  # a short, fast trial: the loop, not the gait


def imitation(**options):
    adapter = HebiDaisyImitation(sim=options.pop("sim", FAST), soft_start_s=0.05, **options)
    adapter.mount(adapter.model.design)
    return adapter


class FakeMocap:
    """A motion-capture bridge: sends `pose_at(t)` as JSON datagrams at 200 Hz until stopped
    (or, returning None, sends nothing: a dropout)."""

    def __init__(self, port, pose_at):
        self.port, self.pose_at = port, pose_at
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        started = time.monotonic()
        while self.running:
            pose = self.pose_at(time.monotonic() - started)
            if pose is not None:
                message = {"position": list(pose[:3]), "orientation": list(pose[3:])}
                sender.sendto(json.dumps(message).encode(), ("127.0.0.1", self.port))
            time.sleep(0.005)
        sender.close()

    def stop(self):
        self.running = False
        self.thread.join()


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def upright(x=0.0):
    return np.array([x, 0.0, 0.24, 0.0, 0.0, 0.0, 1.0])


def test_the_observation_layout_and_module_names_are_the_simulations():
    adapter = imitation()
    try:
        assert adapter.spec.observation_names == PyBulletSimAdapter(FAST).spec.observation_names
        assert adapter.spec.action_names == PyBulletSimAdapter(FAST).spec.action_names
        names = module_names(adapter.model)
        assert names[:3] == ["L1_J1_base", "L1_J2_shoulder", "L1_J3_elbow"] and names[-1] == "L6_J3_elbow"
    finally:
        adapter.close()


def test_a_full_trial_is_a_valid_episode_that_imports(project, tmp_path):
    start_design(project, project.design_space.original().as_dict(), "initial")
    port = free_port()
    mocap = FakeMocap(port, lambda t: upright(0.1 * t))  # walks forward at 0.1 m/s
    adapter = imitation(
        sim=SimConfig(control_hz=20.0, episode_steps=20), pose_source=UdpJsonPoseSource(f"127.0.0.1:{port}")
    )
    try:
        time.sleep(0.1)
        rng = np.random.default_rng(0)
        episode, interrupted = run_episode(
            adapter, lambda obs: rng.uniform(-1, 1, 18), 0, WalkForward(), source="hebi-daisy"
        )
    finally:
        adapter.close()
        mocap.stop()
    assert not interrupted and episode.n_steps == 20 and episode.truncated
    assert episode.base_poses[-1, 0] > episode.base_poses[0, 0] + 0.05  # the mocap's motion, measured
    path = tmp_path / "bench-trial.npz"
    metadata = {"robot": "daisy", "design_id": 1, "adapter": "hebi-daisy", "pose_source": "udp-json"}
    write_episode_file(path, episode, metadata, 20.0, with_rewards=False)
    report = import_files(project, [path], train=False)
    assert report.rejected == [] and len(report.imported) == 1  # the importer's rules hold


@settings(max_examples=15, deadline=None)
@given(st.lists(st.lists(st.floats(-3, 3), min_size=18, max_size=18), min_size=1, max_size=6))
def test_commands_never_leave_the_limits_nor_outrun_the_joints(actions):
    adapter = imitation()
    try:
        adapter.reset(0)
        soft_start = len(adapter.sent)
        for action in actions:
            adapter.step(np.array(action))
        sent = np.array(adapter.sent)
    finally:
        adapter.close()
    model = adapter.model
    assert np.all(sent >= model.lower_limits - 1e-9) and np.all(sent <= model.upper_limits + 1e-9)
    changes = np.abs(np.diff(sent[soft_start - 1 :], axis=0))
    assert np.all(changes <= model.max_speeds / FAST.control_hz + 1e-9)


@pytest.mark.parametrize(
    "pose_at, reason",
    [
        (
            lambda t: upright() if t < 0.15 else np.array([0, 0, 0.2, 0.0, np.sin(0.45), 0.0, np.cos(0.45)]),
            "tilt 52 deg",
        ),
        (lambda t: upright() if t < 0.15 else None, "pose source udp-json lost"),
    ],
    ids=["tilt", "mocap dropout"],
)
def test_a_safety_stop_ends_the_trial_with_its_reason_and_clears_the_commands(pose_at, reason):
    port = free_port()
    mocap = FakeMocap(port, pose_at)
    adapter = imitation(
        sim=SimConfig(control_hz=20.0, episode_steps=40), pose_source=UdpJsonPoseSource(f"127.0.0.1:{port}")
    )
    try:
        time.sleep(0.1)
        episode, interrupted = run_episode(
            adapter, lambda obs: np.zeros(18), 0, WalkForward(), source="hebi-daisy"
        )
        assert interrupted and episode.truncated and 0 < episode.n_steps < 40
        assert episode.metadata["stop_reason"].startswith(reason), episode.metadata["stop_reason"]
        with pytest.raises(AdapterError, match="before reset"):
            adapter.step(np.zeros(18))  # stopped: nothing more is commanded until a new reset
    finally:
        adapter.close()
        mocap.stop()


def test_discovery_without_modules_and_a_wrong_sized_group_are_one_line_each(monkeypatch):
    with pytest.raises(AdapterError, match="no HEBI group of family Daisy .* found no modules"):
        HebiDaisyAdapter(lookup_timeout_s=0.3, pose_source=UdpJsonPoseSource(f"127.0.0.1:{free_port()}"))
    import hebi

    monkeypatch.setattr(
        hebi.Lookup,
        "get_group_from_names",
        lambda self, families, names: hebi.util.create_imitation_group(12),
    )
    with pytest.raises(AdapterError, match="has 12 modules: expected 18"):
        HebiDaisyAdapter(lookup_timeout_s=0.3, pose_source=UdpJsonPoseSource(f"127.0.0.1:{free_port()}"))


def test_pose_sources_are_named_in_one_line(monkeypatch):
    monkeypatch.delenv("COADAPT_POSE_SOURCE", raising=False)
    with pytest.raises(AdapterError, match="no pose source: set COADAPT_POSE_SOURCE"):
        open_pose_source()
    with pytest.raises(AdapterError, match="unknown pose source 'vicon'"):
        open_pose_source("vicon:1.2.3.4")
    assert open_pose_source("udp-json:127.0.0.1:9999").address == ("127.0.0.1", 9999)


class ImitationAsRobot(HebiDaisyImitation):
    """HEBI's imitation group as the tool sees a real robot: the pre-trial checklist applies."""

    def __init__(self, **options):
        super().__init__(soft_start_s=0.05, **options)
        self.spec = replace(self.spec, extra={**self.spec.extra, "simulated": False})


# the console entry point with the robot above installed as a lab's plug-in adapter would be
WITH_BENCH_ROBOT = (
    "import coadapt_lab.adapters.registry as registry; "
    "registry.BUILT_IN['bench-daisy'] = 'test_hebi_daisy:ImitationAsRobot'; "
    "from coadapt_lab.cli import main; main()"
)


def trials_on(project, *args):
    """ingest-episodes on a project, stdin not a terminal (as in a script or CI)."""
    return run_python(
        WITH_BENCH_ROBOT, "ingest-episodes", "-p", str(project.root), *args,
        timeout=300, env={"PYTHONPATH": str(Path(__file__).parent)},
    )  # fmt: skip


@pytest.fixture
def short_trials(project):
    start_design(project, project.design_space.original().as_dict(), "initial")
    opened = configure(
        project,
        sim__episode_steps=8,
        schedule__eval_every=0,
        # the loop, not the learning: a handful of updates on small networks between trials
        sac__hidden_size=32,
        sac__batch_size=32,
        schedule__individual_updates_per_episode=3,
        schedule__population_updates_per_episode=2,
    )
    yield opened
    opened.close()


def test_a_designs_first_trial_on_a_robot_waits_for_its_checklist(short_trials):
    refused = trials_on(short_trials, "--adapter", "bench-daisy", "--no-train")
    assert_user_error(refused, "pre-trial checklist of design-0001 is not confirmed", "--yes")
    assert short_trials.store.counts() == {}  # no trial ran

    confirmed = trials_on(short_trials, "--adapter", "bench-daisy", "--no-train", "--yes")
    assert confirmed.returncode == 0, confirmed.stderr
    assert "Before the first trial of design-0001 on bench-daisy" in confirmed.stderr
    for item in ("carries design-0001 as proposed", "area around the robot is clear", "e-stop is at hand"):
        assert item in confirmed.stderr
    # no mocap, no IMU on the imitation group: the checklist says the tilt stop is not live
    assert "NOT a tilt: the pose source leg-odometry measures no orientation" in confirmed.stderr
    assert short_trials.store.counts()[1][0] == 1
    assert any(e["command"] == "checklist" for e in short_trials.store.events())

    again = trials_on(short_trials, "--adapter", "bench-daisy", "--no-train")  # confirmed once
    assert again.returncode == 0, again.stderr
    assert "Before the first trial" not in again.stderr
    assert short_trials.store.counts()[1][0] == 2


def test_a_dry_run_runs_the_loop_on_the_imitation_group_and_stores_nothing(short_trials):
    before = (short_trials.root / "coadapt.db").read_bytes()
    result = trials_on(short_trials, "--adapter", "hebi-daisy", "--dry-run", "--episodes", "2", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["adapter"] == "hebi-daisy-imitation" and report["stored"] is False
    assert [t["steps"] for t in report["trials"]] == [8, 8]  # whole trials, valid as files
    assert all(t["policy"] == "population" for t in report["trials"])
    assert (short_trials.root / "coadapt.db").read_bytes() == before
    assert "Before the first trial" not in result.stderr  # a dry run moves no robot
    # what the robot would ask and be sent first, readable before it is powered
    assert "as proposed" in report["checklist"][0] and any("e-stop" in item for item in report["checklist"])
    commands = {c["joint"]: c for c in report["first_commands"]}
    assert len(commands) == 18 and commands["leg2/elbow"]["module"] == "L2_J3_elbow"
    assert commands["leg2/elbow"]["module_rad"] == pytest.approx(-commands["leg2/elbow"]["target_rad"])
    assert commands["leg1/elbow"]["module_rad"] == pytest.approx(commands["leg1/elbow"]["target_rad"])
    refused = trials_on(short_trials, "tests/data/none.npz", "--dry-run")
    assert (
        refused.returncode == 2
        and "--dry-run, --yes and --sync are for trials on an --adapter" in refused.stderr
    )


def test_the_stock_kits_signs_are_sent_by_default():
    """Without a lab's file the modules get HEBI's kit mounting (hardware/daisy/
    hebi-kit-calibration.toml, held to HEBI's model in test_hebi_kit.py): on the stand pose a
    right elbow is sent +1.83 rad, near the kit's own right seed +1.9, not the -1.83 that would
    drive it 3.7 rad the wrong way."""
    adapter = imitation()
    try:
        run_episode(adapter, lambda obs: np.zeros(18), 0, WalkForward())
        modules = np.array(adapter.group.get_next_feedback().position)
    finally:
        adapter.close()
    names, stand = adapter.model.joint_names, adapter.model.stand_pose
    for leg in range(1, 7):
        elbow, shoulder = names.index(f"leg{leg}/elbow"), names.index(f"leg{leg}/shoulder")
        right = leg % 2 == 0
        assert modules[elbow] == pytest.approx(-stand[elbow] if right else stand[elbow])
        assert modules[shoulder] == pytest.approx(stand[shoulder] if right else -stand[shoulder])
        assert abs(modules[elbow] - (1.9 if right else -1.9)) < 0.2
    assert adapter.spec.extra["joint_calibration"].endswith("hardware/daisy/hebi-kit-calibration.toml")


def test_a_trial_sends_the_feed_forward_efforts_in_the_modules_signs_and_a_soft_start_none():
    """The efforts the simulation adds to its position loops (robots/feedforward.py), from the
    measured angles, each in its module's own sign; the soft start before the trial is positions
    only."""
    adapter = imitation()
    try:
        adapter.reset(0)
        assert adapter.sent and adapter.sent_efforts == []  # the soft start
        adapter.step(np.zeros(18))
        sent = np.array(adapter._command.effort)
    finally:
        adapter.close()
    expected = adapter._feedforward.efforts(adapter.model.stand_pose, np.array([0.0, 0.0, -9.81]))
    np.testing.assert_allclose(adapter.sent_efforts[-1], expected, atol=0.05)
    np.testing.assert_allclose(sent, adapter.calibration.sign * adapter.sent_efforts[-1], atol=1e-6)
    names = adapter.model.joint_names
    left, right = names.index("leg1/shoulder"), names.index("leg2/shoulder")
    assert sent[left] == pytest.approx(-sent[right], rel=0.05)  # mirrored modules, mirrored efforts
    assert abs(sent[left]) > 2.0  # N*m: the shoulder carries its share of the body


def test_a_labs_calibration_turns_and_shifts_the_joints_it_names_over_the_kits(tmp_path, monkeypatch):
    path = tmp_path / "calibration.toml"
    path.write_text('["leg1/elbow"]\nsign = -1\n\n["leg2/elbow"]\nzero = 0.1\n')
    monkeypatch.setenv("COADAPT_JOINT_CALIBRATION", str(path))
    adapter = imitation()
    try:
        episode, _ = run_episode(adapter, lambda obs: np.zeros(18), 0, WalkForward())  # the stand pose
        observation = episode.observations[-1]
        modules = np.array(adapter.group.get_next_feedback().position)  # the imitation follows commands
    finally:
        adapter.close()
    names, stand = adapter.model.joint_names, adapter.model.stand_pose
    kit = JointCalibration.load(robot_description_path("daisy").parent / "hebi-kit-calibration.toml", names)
    flipped, elbow = names.index("leg1/elbow"), names.index("leg2/elbow")
    assert abs(stand[flipped]) > 0.1 and kit.sign[flipped] == 1  # the change shows
    assert modules[flipped] == pytest.approx(-stand[flipped])  # the lab's sign, over the kit's
    assert modules[elbow] == pytest.approx(
        kit.sign[elbow] * stand[elbow] + 0.1
    )  # the kit's sign, the lab's zero
    others = [i for i in range(18) if i not in (flipped, elbow)]
    assert np.allclose(modules[others], kit.to_modules(stand)[others])
    assert np.allclose(observation[:18], stand, atol=1e-6)  # the policy sees the description's frame
    assert episode.metadata["joint_calibration"] == f"{path} over {kit.source}"

    for text, message in (
        ('["leg1/shoulder"]\nsign = 2\n', "leg1/shoulder.sign = 2: expected 1 or -1"),
        ('["leg9/knee"]\nsign = -1\n', "expected a table named for a joint"),
        ('["leg1/elbow"]\nzero = "up"\n', "leg1/elbow.zero = 'up': expected an angle within"),
        ('["leg1/elbow"]\nzero = 100.0\n', "leg1/elbow.zero = 100.0: expected an angle within"),
        ('["leg1/elbow"]\nzero = 1e300\n', "leg1/elbow.zero = 1e.300: expected an angle within"),
    ):
        path.write_text(text)
        with pytest.raises(AdapterError, match=message):
            imitation()


class AlteredFeedback:
    """HEBI's imitation group, its feedback changed by `altered` (a subclass's): positions follow
    commands as before, the rest is what the subclass says."""

    def __init__(self, group):
        self.group = group

    def __setattr__(self, name, value):
        if name in ("feedback_frequency", "command_lifetime"):
            setattr(self.group, name, value)
        else:
            super().__setattr__(name, value)

    def send_command(self, command):
        self.group.send_command(command)

    def get_next_feedback(self, timeout_ms=None, reuse_fbk=None):
        position = np.array(self.group.get_next_feedback(timeout_ms=timeout_ms).position)
        feedback = SimpleNamespace(
            position=position, velocity=np.zeros_like(position), effort=np.zeros_like(position),
            orientation=np.full((len(position), 4), np.nan),
        )  # fmt: skip
        self.altered(feedback)
        return feedback

    def altered(self, feedback):
        raise NotImplementedError


class ModuleAgainstAnObstacle(AlteredFeedback):
    """One module stopped part way: it reads no further than `stop_at` (module rad, coming from
    below) and, if `pushes`, bears its whole effort limit."""

    def __init__(self, group, index, stop_at, limit, pushes):
        super().__init__(group)
        self.index, self.stop_at, self.limit, self.pushes = index, stop_at, limit, pushes

    def altered(self, feedback):
        if feedback.position[self.index] > self.stop_at:
            feedback.position[self.index] = self.stop_at
            feedback.effort[self.index] = self.limit if self.pushes else 0.0


@pytest.mark.parametrize(
    "pushes, message",
    [
        (True, r"leg2/elbow \(L2_J3_elbow\) pushes \d+\.\d N m, 100% of its \d+\.\d N m limit"),
        (False, r"leg2/elbow \(L2_J3_elbow\) is 0\.\d\d rad from its command \(the limit is 0\.3 rad\)"),
    ],
    ids=["effort", "tracking"],
)
def test_a_soft_start_that_meets_an_obstacle_stops_and_names_the_joint(pushes, message):
    """The right elbow from 0 (leg straight out) towards its stand pose (module +1.83 rad) meets
    something at module 0.8 rad: the soft start stops there, says which joint, clears the
    commands, and starts no trial."""
    adapter = imitation(soft_start_speed=5.0)
    try:
        elbow = adapter.model.joint_names.index("leg2/elbow")
        limit = adapter.model.effort_limits[elbow]
        adapter.group = ModuleAgainstAnObstacle(adapter.group, elbow, 0.8, limit, pushes)
        command = adapter.hebi.GroupCommand(18)
        command.position = np.zeros(18)
        adapter.group.send_command(command)  # the legs straight out, where a lab left them
        with pytest.raises(AdapterError, match=f"soft start stopped after .* s: {message}") as stopped:
            adapter.reset(0)
        assert "coadapt-lab jog checks it); the commands are cleared" in str(stopped.value)
        sent = np.array(adapter.sent)
        assert abs(sent[-1, elbow]) < 1.2  # it stopped near the obstacle, not at the stand pose
        assert np.isnan(adapter.group.group.get_next_feedback().position).all()  # cleared
        with pytest.raises(AdapterError, match="before reset"):
            adapter.step(np.zeros(18))
    finally:
        adapter.close()


def test_the_soft_start_ramps_from_the_measured_pose_no_faster_than_its_speed():
    adapter = imitation(soft_start_speed=8.0)
    try:
        command = adapter.hebi.GroupCommand(18)
        command.position = np.zeros(18)
        adapter.group.send_command(command)
        adapter.reset(0)
        sent = np.array(adapter.sent)
    finally:
        adapter.close()
    assert np.abs(sent[0]).max() < 0.01  # it begins where the modules are
    np.testing.assert_allclose(sent[-1], adapter.model.stand_pose)
    assert np.abs(np.diff(sent, axis=0)).max() <= 8.0 / 200 + 1e-9
    # 1.83 rad at a top speed of 8 rad/s on a cosine ramp: pi/2 * 1.83 / 8 = 0.36 s at 200 Hz
    assert len(sent) == pytest.approx(0.36 * 200, abs=2)


class ModulesWithImus(AlteredFeedback):
    """The base modules report an IMU orientation (w x y z): `orientation_at(t)` seconds after
    the group was made."""

    def __init__(self, group, base_modules, orientation_at):
        super().__init__(group)
        self.base_modules, self.orientation_at = base_modules, orientation_at
        self.started = time.monotonic()

    def altered(self, feedback):
        feedback.orientation[self.base_modules] = self.orientation_at(time.monotonic() - self.started)


class ImitationWithImus(HebiDaisyImitation):
    orientation_at = None

    def _imitation_group(self):
        return ModulesWithImus(super()._imitation_group(), [0, 3, 6, 9, 12, 15], self.orientation_at)


def test_the_tilt_stop_reads_the_base_imus_when_the_pose_source_has_no_orientation():
    """leg-odometry:level says nothing of tilt; the base modules' IMUs do, and stop the trial.
    Without them (the plain imitation group) the checklist says the tilt stop is not live."""
    level = imitation(pose_source=open_pose_source("leg-odometry:level"))
    try:
        assert not level.has_imu and "NOT a tilt" in level.live_stops()
    finally:
        level.close()

    tilted = np.array([np.cos(0.45), np.sin(0.45), 0.0, 0.0])  # 52 deg about x, w x y z
    ImitationWithImus.orientation_at = staticmethod(lambda t: np.array([1.0, 0, 0, 0]) if t < 0.4 else tilted)
    adapter = ImitationWithImus(
        sim=SimConfig(control_hz=20.0, episode_steps=40), soft_start_s=0.05,
        pose_source=open_pose_source("leg-odometry:level"),
    )  # fmt: skip
    try:
        assert adapter.has_imu
        assert "a tilt past 40 deg (from the base modules' IMUs)" in adapter.live_stops()
        episode, interrupted = run_episode(adapter, lambda obs: np.zeros(18), 0, WalkForward())
    finally:
        adapter.close()
    assert interrupted and 0 < episode.n_steps < 40
    assert episode.metadata["stop_reason"] == "tilt 52 deg past the 40 deg limit (the base modules' IMUs)"
    assert np.allclose(episode.base_poses[:, 3:], [0, 0, 0, 1])  # the pose source never saw it


def test_the_udp_receiver_survives_any_datagram_and_drops_late_ones():
    """Hostile datagrams (booleans for coordinates, 400-digit numbers, nesting 100,000 deep, not
    JSON, too large) are counted and skipped, the receiver goes on, and with a seq a late
    datagram never overwrites a newer pose."""
    port = free_port()
    source = UdpJsonPoseSource(f"127.0.0.1:{port}")
    source.start()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(payload):
        sender.sendto(
            payload if isinstance(payload, bytes) else json.dumps(payload).encode(), ("127.0.0.1", port)
        )

    def settled(check):
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and not check():
            time.sleep(0.01)
        return check()

    try:
        hostile = [
            {"position": [True, False, True], "orientation": [0, 0, 0, 1]},
            b'{"position": [' + b"9" * 400 + b', 0, 0], "orientation": [0, 0, 0, 1]}',
            b"[" * 2000 + b"]" * 2000,  # deeper than the JSON parser follows, within a datagram
            b"\xff\xfe not json",
            b" " * 5000,
            {"position": [0, 0, 0.2], "orientation": [0, 0, 0, 1], "seq": "one"},
        ]
        for payload in hostile:
            send(payload)
        assert settled(lambda: source.rejected == len(hostile))
        send({"position": [1.0, 0, 0.2], "orientation": [0, 0, 0, 1], "seq": 10})
        assert settled(lambda: source.pose()[0] == 1.0 if source._latest else False)
        send({"position": [0.5, 0, 0.2], "orientation": [0, 0, 0, 1], "seq": 9})  # late
        assert settled(lambda: source.late == 1)
        assert source.pose()[0] == 1.0
        send({"position": [2.0, 0, 0.2], "orientation": [0, 0, 0, 1], "seq": 11})
        assert settled(lambda: source.pose()[0] == 2.0)
    finally:
        sender.close()
        source.close()
