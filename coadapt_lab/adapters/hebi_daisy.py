"""The HEBI Daisy hexapod on the bench (docs/hebi-daisy.md): 18 X-series modules of family
`Daisy` named L1_J1_base ... L6_J3_elbow, driven through hebi-py at 200 Hz feedback, with the
body pose from a pose source (adapters/pose_sources.py).

Actions map to joint targets through the same robot model as the simulation (the design's
limits and stand pose), sent with the same feed-forward efforts the simulation adds
(robots/feedforward.py: HEBI's own controller's), and observations are built by the same code
(observation.py). Safety: a slow soft
start to the stand pose before each trial that stops on a joint it cannot move (an effort near
the module's limit, or the joint left behind its command), naming it; targets clipped to the joint limits and moved no
faster than each joint's top speed; the modules' efforts limited to the actuators' outputs;
a lost pose, a module that stops answering or a tilt past the limit stops the trial at once
(commands cleared, the episode stored truncated with the reason, as Ctrl-C does). The tilt comes
from the pose source where it measures one and from the base modules' IMUs where they report,
whichever is larger; `live_stops()` says which stops hold on this robot.

`hebi-daisy-imitation` runs the same loop against HEBI's own offline stand-in for the modules
(`hebi.util.create_imitation_group`: positions follow commands): a dry run without a robot.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np

from coadapt_lab.adapters.base import AdapterSpec
from coadapt_lab.adapters.chassis_imu import ChassisImu, reports_orientation
from coadapt_lab.adapters.joint_calibration import JointCalibration
from coadapt_lab.adapters.leg_odometry import LegOdometryPoseSource
from coadapt_lab.adapters.pose_sources import ENV_VAR, PoseLost, open_pose_source
from coadapt_lab.errors import AdapterError
from coadapt_lab.project.config import SimConfig
from coadapt_lab.resources import robot_description_path
from coadapt_lab.robots.designs import Design, DesignSpace
from coadapt_lab.robots.feedforward import StanceFeedForward
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.observation import build_observation, euler_from_quaternion

FAMILY = "Daisy"
# beside robot.toml: how HEBI's stock kit mounts its modules (joint_calibration.py)
KIT_CALIBRATION = "hebi-kit-calibration.toml"
FEEDBACK_HZ = 200.0  # HEBI's Daisy controller
COMMAND_LIFETIME_MS = 500  # modules stop acting on a command this old (they go limp)
SOFT_START_S = 3.0  # to the stand pose before each trial, at the least
SOFT_START_SPEED = 0.4  # rad/s: no joint moves faster in the soft start, slow enough to follow
# the soft start stops when a module pushes this share of its effort limit (it meets something it
# cannot move) or a joint falls this far behind its command
SOFT_START_EFFORT_SHARE = 0.9
SOFT_START_TRACKING_RAD = 0.3
TILT_LIMIT_RAD = math.radians(40)  # roll or pitch past this stops the trial
FEEDBACK_TIMEOUT_MS = 100  # no feedback for this long: a module dropped out


def module_names(model: RobotModel) -> list[str]:
    """HEBI's module names in the model's joint order: leg3/shoulder -> L3_J2_shoulder."""
    names = []
    for joint in model.joint_names:
        limb, _, short = joint.partition("/")
        in_limb = [j for j in model.joint_names if j.startswith(f"{limb}/")]
        names.append(f"L{limb.removeprefix('leg')}_J{in_limb.index(joint) + 1}_{short}")
    return names


def _hebi() -> Any:
    import contextlib
    import io

    try:
        with contextlib.redirect_stdout(io.StringIO()):  # it prints a note about pynput on import
            import hebi
    except ImportError:
        raise AdapterError(
            "the hebi-daisy adapter needs hebi-py: pip install --no-deps hebi-py==2.16.1 pyyaml "
            "(docs/hebi-daisy.md says why --no-deps)"
        ) from None
    return hebi


class HebiDaisyAdapter:
    """HardwareAdapter for a real Daisy (or, with `imitation`, HEBI's imitation group)."""

    imitation = False
    dry_run_adapter = "hebi-daisy-imitation"  # what `ingest-episodes --dry-run` runs instead
    checklist = (
        "the area around the robot is clear, and nobody stands within reach of a leg",
        "the e-stop is at hand (a stop clears the commands; the modules go limp 0.5 s later: "
        "the robot stands on the ground or a stand, never held up by its legs alone)",
        f"the pose source ({ENV_VAR}) is running; for motion capture, the rigid body's +x is the "
        "robot's front (legs 1 and 2) and the robot stands level (leg odometry's reference)",
    )

    def __init__(
        self,
        sim: SimConfig | None = None,
        robot: str = "daisy",
        pose_source: Any = None,
        lookup_timeout_s: float = 5.0,
        soft_start_s: float = SOFT_START_S,
        soft_start_speed: float = SOFT_START_SPEED,
        tilt_limit_rad: float = TILT_LIMIT_RAD,
        calibration: JointCalibration | None = None,
    ):
        if robot != "daisy":
            raise AdapterError(f"the hebi-daisy adapter drives a Daisy, not {robot!r}")
        self.hebi = _hebi()
        self.config = sim or SimConfig()
        self.model = RobotModel(DesignSpace.for_robot(robot).original(), robot)
        self.names = module_names(self.model)
        self.calibration = calibration or JointCalibration.from_environment(
            self.model.joint_names, robot_description_path(robot).parent / KIT_CALIBRATION
        )
        self.soft_start_s, self.soft_start_speed = soft_start_s, soft_start_speed
        self.tilt_limit_rad = tilt_limit_rad
        self.group = self._imitation_group() if self.imitation else self._discover(lookup_timeout_s)
        self.group.feedback_frequency = FEEDBACK_HZ
        self.group.command_lifetime = COMMAND_LIFETIME_MS
        # the imitation group's modules have no IMU: its default is leg odometry on a level body
        self.pose_source = pose_source or (
            LegOdometryPoseSource("level")
            if self.imitation and not os.environ.get(ENV_VAR)
            else open_pose_source()
        )
        self.spec = AdapterSpec(
            observation_names=self.model.observation_names,
            action_names=tuple(f"{j}/target" for j in self.model.joint_names),
            control_hz=self.config.control_hz,
            episode_steps=self.config.episode_steps,
            can_mount=False,
            extra={
                "pose_source": self.pose_source.name,
                "modules": "HEBI imitation group" if self.imitation else FAMILY,
                "simulated": self.imitation,
                "joint_calibration": self.calibration.source,
            },
        )
        n = len(self.names)
        self._command = self.hebi.GroupCommand(n)
        self._feedback = self.hebi.GroupFeedback(n)
        self._limit_efforts()
        self._imu = ChassisImu(self.model.base_joints)
        self._orientations: np.ndarray | None = None
        self.has_imu = self._base_modules_report_orientation()
        self.pose_source.start()
        self._ready = False
        self._targets = self.model.stand_pose.copy()
        self._previous_pose: np.ndarray | None = None
        self._start_yaw = 0.0
        self.sent: list[np.ndarray] = []  # every position command of the last trial (the tests read it)
        self.sent_efforts: list[np.ndarray] = []  # and the feed-forward efforts sent with it in the trial
        self._feedforward = StanceFeedForward.of(self.model)
        self._positions = self.model.stand_pose.copy()  # the latest measured angles

    # discovery -----------------------------------------------------------------------------
    def _imitation_group(self) -> Any:
        return self.hebi.util.create_imitation_group(len(self.names))

    def _discover(self, timeout_s: float) -> Any:
        lookup = self.hebi.Lookup()
        deadline = time.monotonic() + timeout_s
        while True:
            group = lookup.get_group_from_names([FAMILY], self.names)
            if group is not None:
                break
            if time.monotonic() > deadline:
                found = sorted(f"{e.family}/{e.name}" for e in lookup.entrylist)
                raise AdapterError(
                    f"no HEBI group of family {FAMILY} with modules {self.names[0]} ... {self.names[-1]} "
                    f"answered within {timeout_s:g} s; found {', '.join(found) or 'no modules'} "
                    "(check the network, the module names and the family)"
                )
            time.sleep(0.25)
        if group.size != len(self.names):
            raise AdapterError(f"the HEBI group has {group.size} modules: expected {len(self.names)}")
        return group

    def _limit_efforts(self) -> None:
        """The position controller's gains and output limits of the robot description
        (gains18.xml's kp and max_output), sent once."""
        kp = np.array([j.actuator.position_kp for j in self.model.joints])
        limits = self.model.effort_limits
        self._command.position_kp = kp
        self._command.position_max_output = limits
        self._command.position_min_output = -limits
        self.group.send_command(self._command)
        self._command.clear()

    def _base_modules_report_orientation(self) -> bool:
        feedback = self.group.get_next_feedback(timeout_ms=FEEDBACK_TIMEOUT_MS, reuse_fbk=self._feedback)
        return feedback is not None and reports_orientation(
            np.array(feedback.orientation), self.model.base_joints
        )

    def live_stops(self) -> str:
        """Which safety stops hold with this pose source and these modules, for the checklist."""
        limit = f"{math.degrees(self.tilt_limit_rad):.0f} deg"
        tilt = [
            f"the pose source {self.pose_source.name}" if self.pose_source.measures_orientation else "",
            "the base modules' IMUs" if self.has_imu else "",
        ]
        tilt_line = (
            f"a tilt past {limit} (from {' and '.join(t for t in tilt if t)})"
            if any(tilt)
            else f"NOT a tilt: the pose source {self.pose_source.name} measures no orientation and the "
            "base modules report no IMU, so watch for a fall and stop it yourself"
        )
        return (
            f"the trial stops by itself on a lost pose, a module that stops answering, and {tilt_line}; "
            "the e-stop is the stop for everything else"
        )

    # the trial loop ------------------------------------------------------------------------
    def mount(self, design: Design) -> None:
        """The design on the robot (as built): its joint limits, stand pose and statics."""
        self.model = RobotModel(design, self.model.robot)
        self._feedforward = StanceFeedForward.of(self.model)

    def _feedforward_efforts(self, pose: np.ndarray | None) -> np.ndarray | None:
        """The description's feed-forward efforts for the next control period, from the latest
        measured angles and the pose's tilt (level where it has none), as the simulation sends them."""
        if self._feedforward is None:
            return None
        return self._feedforward.efforts_at(
            np.nan_to_num(self._positions), None if pose is None else pose[3:7]
        )

    def first_commands(self) -> list[dict[str, Any]]:
        """Where the soft start before a trial takes each joint: the mounted design's stand pose,
        in the description's frame and as each module is sent it (its own sign and zero), for a
        lab to read before the robot is powered (`ingest-episodes --dry-run`)."""
        modules = self.calibration.to_modules(self.model.stand_pose)
        return [
            {"joint": name, "module": module, "target_rad": float(target), "module_rad": float(sent)}
            for name, module, target, sent in zip(
                self.model.joint_names, self.names, self.model.stand_pose, modules
            )
        ]

    def reset(self, seed: int) -> tuple[np.ndarray, dict[str, Any]]:
        """A soft start to the stand pose (seed unused: a real start is what it is)."""
        self._soft_start()
        self._targets = self.model.stand_pose.copy()
        self.pose_source.begin_trial(self.model)
        reading = self._reading_before_trial()
        self._imu.begin()
        self._imu.rotation(self._orientations)  # the reference: the body stands level here
        try:
            pose = self.pose_source.pose()
        except PoseLost as exc:
            self._clear()
            raise AdapterError(
                f"pose source {self.pose_source.name} has no pose before the trial: {exc}"
            ) from None
        self._start_yaw = euler_from_quaternion(pose[3:])[2]
        self._previous_pose = pose
        self._ready = True
        self._deadline = time.monotonic()
        return self._observe(*reading, pose)

    def _soft_start(self) -> None:
        self.sent, self.sent_efforts = [], []
        self.move_to(self.model.stand_pose, "soft start", self.soft_start_s)

    def measured(self) -> tuple[np.ndarray, np.ndarray]:
        """The joints' positions and efforts now, in the description's frame (NaN where unread)."""
        positions, _, efforts = self._reading_before_trial()
        return positions, efforts

    def move_to(self, goal: np.ndarray, what: str, at_least_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """From the measured pose to `goal` (description frame) on a cosine ramp no faster than
        the soft start's speed; a joint that cannot follow stops it (AdapterError naming the
        joint, commands cleared). Returns the last reading's positions and efforts."""
        positions = self._reading_before_trial()[0]
        start = np.where(np.isfinite(positions), positions, goal)
        travel = float(np.abs(goal - start).max())
        # a cosine ramp's top speed is pi/2 times its mean
        duration = max(at_least_s, math.pi / 2 * travel / self.soft_start_speed)
        n_ticks = max(1, round(duration * FEEDBACK_HZ))
        for tick in range(1, n_ticks + 1):
            blend = 0.5 - 0.5 * math.cos(math.pi * tick / n_ticks)
            target = start + blend * (goal - start)
            self._send(target)
            reading = self._read()
            if reading[0] is None:
                self._clear()
                raise AdapterError(
                    f"{what} stopped: no feedback from the modules for {FEEDBACK_TIMEOUT_MS} ms "
                    "(a module dropped out); the commands are cleared"
                )
            problem = self._joint_that_cannot_follow(target, reading[0], reading[2])
            if problem:
                self._clear()
                raise AdapterError(
                    f"{what} stopped after {tick / FEEDBACK_HZ:.1f} of {duration:.1f} s: {problem} "
                    "(an obstacle in its way, or a module turning the other way: "
                    "coadapt-lab jog checks it); the commands are cleared"
                )
        return reading[0], reading[2]

    def _joint_that_cannot_follow(
        self, target: np.ndarray, positions: np.ndarray, efforts: np.ndarray
    ) -> str | None:
        """Which joint, if any, pushes near its effort limit or lags its command, and how much."""
        limits = self.model.effort_limits
        share = np.nan_to_num(np.abs(efforts)) / limits
        behind = np.nan_to_num(np.abs(positions - target))
        joint = int(np.argmax(share))
        if share[joint] >= SOFT_START_EFFORT_SHARE:
            return (
                f"{self.model.joint_names[joint]} ({self.names[joint]}) pushes {abs(efforts[joint]):.1f} N m, "
                f"{share[joint]:.0%} of its {limits[joint]:.1f} N m limit"
            )
        joint = int(np.argmax(behind))
        if behind[joint] > SOFT_START_TRACKING_RAD:
            return (
                f"{self.model.joint_names[joint]} ({self.names[joint]}) is {behind[joint]:.2f} rad from "
                f"its command (the limit is {SOFT_START_TRACKING_RAD} rad)"
            )
        return None

    def step(self, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        if not self._ready:
            raise AdapterError("hebi-daisy: step() before reset()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.spec.n_act,) or not np.all(np.isfinite(action)):
            raise AdapterError(f"hebi-daisy: action must be {self.spec.n_act} finite numbers")
        n_clipped = int(np.count_nonzero(np.abs(action) > 1.0))
        commanded = np.clip(
            self.model.action_to_positions(np.clip(action, -1, 1)),
            self.model.lower_limits,
            self.model.upper_limits,
        )
        max_step = self.model.max_speeds / self.spec.control_hz
        self._targets = self._targets + np.clip(commanded - self._targets, -max_step, max_step)
        # the period's end; a late policy restarts the clock rather than rushing the next steps
        self._deadline = max(self._deadline + 1.0 / self.spec.control_hz, time.monotonic())
        stop = None
        reading = None
        efforts = self._feedforward_efforts(self._previous_pose)
        while reading is None or time.monotonic() < self._deadline:  # the period at feedback rate
            self._send(self._targets, efforts)
            reading = self._read()
            if reading[0] is None:
                stop = f"no feedback from the modules for {FEEDBACK_TIMEOUT_MS} ms (a module dropped out)"
                break
            time.sleep(max(0.0, min(1.0 / FEEDBACK_HZ, self._deadline - time.monotonic())))
        try:
            pose = self.pose_source.pose()
        except PoseLost as exc:
            pose, stop = self._previous_pose, stop or f"pose source {self.pose_source.name} lost: {exc}"
        if stop is None:
            stop = self._tilt_stop(pose)
        if stop is not None:
            self._clear()
            self._ready = False
        positions, velocities, efforts = (
            reading
            if reading[0] is not None
            else (self._targets, np.zeros_like(self._targets), np.zeros_like(self._targets))
        )
        observation, info = self._observe(positions, velocities, efforts, pose)
        info.update(n_clipped=n_clipped, stop=stop, commanded=self._targets.copy())
        return observation, info

    def _tilt_stop(self, pose: np.ndarray) -> str | None:
        """A stop reason when the pose source's or the base IMUs' tilt (each where it measures
        one) is past the limit, naming which."""
        tilts = {}
        if self.pose_source.measures_orientation:
            tilts[f"pose source {self.pose_source.name}"] = pose[3:]
        imu = self._imu.rotation(self._orientations) if self.has_imu else None
        if imu is not None:
            tilts["the base modules' IMUs"] = imu
        for source, orientation in tilts.items():
            roll, pitch, _ = euler_from_quaternion(orientation)
            tilt = max(abs(roll), abs(pitch))
            if tilt > self.tilt_limit_rad:
                return (
                    f"tilt {math.degrees(tilt):.0f} deg past the {math.degrees(self.tilt_limit_rad):.0f} "
                    f"deg limit ({source})"
                )
        return None

    def _observe(
        self, positions: Any, velocities: Any, efforts: Any, pose: np.ndarray
    ) -> tuple[np.ndarray, dict[str, Any]]:
        assert self._previous_pose is not None
        linear = (
            pose[:3] - self._previous_pose[:3]
        ) * self.spec.control_hz  # world frame, per control period
        self._previous_pose = pose
        observation = build_observation(
            self.model,
            np.nan_to_num(positions),
            np.nan_to_num(velocities),
            pose,
            linear,
            np.zeros(3),
            self._start_yaw,
        )
        return observation, {
            "base_pose": pose.copy(),
            "terminated": False,
            "joint_torques": np.nan_to_num(efforts),
            "n_clipped": 0,
        }

    # I/O -----------------------------------------------------------------------------------
    def _send(self, positions: np.ndarray, efforts: np.ndarray | None = None) -> None:
        """Targets (and feed-forward efforts, none outside a trial: the soft start and a jog are
        positions only) in the description's joint frame, sent in each module's own."""
        self._command.position = self.calibration.to_modules(positions)
        self._command.effort = None if efforts is None else self.calibration.efforts_to_modules(efforts)
        self.group.send_command(self._command)
        self.sent.append(positions.copy())
        if efforts is not None:
            self.sent_efforts.append(efforts.copy())

    def _read(self) -> tuple[Any, Any, Any]:
        feedback = self.group.get_next_feedback(timeout_ms=FEEDBACK_TIMEOUT_MS, reuse_fbk=self._feedback)
        if feedback is None:
            return None, None, None
        positions, velocities, efforts = self.calibration.from_modules(
            np.array(feedback.position), np.array(feedback.velocity), np.array(feedback.effort)
        )
        self._orientations = np.array(feedback.orientation)
        self._positions = positions
        self.pose_source.feed(np.nan_to_num(positions), efforts, self._orientations)
        return positions, velocities, efforts

    def _reading_before_trial(self) -> tuple[Any, Any, Any]:
        reading = self._read()
        if reading[0] is None:
            self._clear()
            raise AdapterError(
                f"no feedback from the modules for {FEEDBACK_TIMEOUT_MS} ms before the trial (check power and network)"
            )
        return reading

    def _clear(self) -> None:
        """Stop commanding: the modules hold nothing once the command lifetime runs out."""
        self._command.clear()
        self.group.send_command(self._command)

    def close(self) -> None:
        self._clear()
        self.pose_source.close()


class HebiDaisyImitation(HebiDaisyAdapter):
    """The same loop against HEBI's imitation group: a dry run, no robot needed."""

    imitation = True
