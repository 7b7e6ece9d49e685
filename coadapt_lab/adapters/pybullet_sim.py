"""Any described robot simulated in PyBullet (DIRECT mode, one private physics client each): the
HEBI Daisy hexapod, the paper's planar Half-Cheetah, Walker and Hopper, a lab's own robot.

The body comes from the robot model's URDF; a planar robot's root hangs from the world by two
sliders and a hinge (urdf.py), a floating one is free. One command per control step (20 Hz on
Daisy), physics at the configured rate or finer: a design whose light joints cannot be integrated
stably at the configured step gets a divided one (`Actuators.stable_substeps`). On a
position-controlled robot (Daisy) actions in [-1, 1] map to joint targets through the robot model
(0 = stand pose), and every physics step applies the torque of each joint's position controller
(`coadapt_lab.robots.actuators`: HEBI's gains, output limits and the motors' torque-speed line), the
target rate-limited to the joint's top speed. On a torque-controlled one (the planar tasks) an
action is a torque, held over the control step, as the paper's code applies it. Limits are never
raised to make a design work.
"""

from __future__ import annotations

import itertools
import math
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, NamedTuple

import numpy as np

from coadapt_lab.adapters.base import AdapterSpec
from coadapt_lab.errors import AdapterError
from coadapt_lab.project.config import SimConfig
from coadapt_lab.robots.actuators import Actuators
from coadapt_lab.robots.description import robot_description
from coadapt_lab.robots.designs import Design, DesignSpace
from coadapt_lab.robots.feedforward import StanceFeedForward
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.observation import build_observation, euler_from_quaternion
from coadapt_lab.robots.urdf import PLANAR_JOINTS, urdf_path


@contextmanager
def silenced(fd: int = 1) -> Iterator[None]:
    """Silence C-level writes to a file descriptor (PyBullet's banners) for the duration."""
    (sys.stdout if fd == 1 else sys.stderr).flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


with silenced(1), silenced(2):  # the import prints a build-time banner
    import pybullet
    from pybullet_utils import bullet_client

GRAVITY = 9.81  # m/s^2
START_CLEARANCE = 0.001  # m: the start pose's lowest point at least this far above the ground
VELOCITY_CAP = 1000.0  # rad/s (m/s on a planar root's sliders): numerical overflow only


class PyBulletSimAdapter:
    """HardwareAdapter for a simulated robot; also the engine of the Gymnasium environments."""

    def __init__(self, sim: SimConfig | None = None, robot: str = "daisy"):
        self.config = sim or SimConfig()
        self.robot = robot
        self.task = robot_description(robot).task
        self.design_space = DesignSpace.for_robot(robot)
        # physics steps per control step: the configured ones, which mount() may divide further
        self.n_substeps = max(1, round(self.config.physics_hz / self.config.control_hz))
        self.physics_hz = self.config.control_hz * self.n_substeps
        original = RobotModel(self.design_space.original(), robot)
        self.spec = AdapterSpec(
            observation_names=original.observation_names,
            # what an action commands: a joint target, or a joint torque
            action_names=tuple(f"{j}/{original.command_name}" for j in original.joint_names),
            control_hz=self.config.control_hz,
            episode_steps=self.config.episode_steps,
            can_mount=True,
        )
        self._client: Any = None
        self.model: RobotModel | None = None
        self._body = -1
        self._plane = -1
        self._ready = False
        self._start_yaw = 0.0  # rad, the heading at reset: yaw is observed from it
        self._orientation: Any = (0.0, 0.0, 0.0, 1.0)  # the root's (x, y, z, w) the last observation read

    # lifecycle ---------------------------------------------------------------------------
    def mount(self, design: Design) -> None:
        """Build the design's body (validated again here: a bad design never reaches physics)."""
        design = self.design_space.validate(design.values).with_build(design.build)
        self.model = RobotModel(design, self.robot)
        self.actuators = Actuators.of(self.model)
        self._torque_control = self.model.description.control == "torque"
        self._feedforward = StanceFeedForward.of(self.model)
        if self._client is None:
            with silenced():  # PyBullet's C code prints to stdout, which is for data
                self._client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        p = self._client
        self._calls = _BoundCalls.of(p)
        p.resetSimulation()
        p.setGravity(0, 0, -GRAVITY)
        p.setPhysicsEngineParameter(numSolverIterations=self.config.solver_iterations, enableConeFriction=0)
        p.setDefaultContactERP(self.config.contact_erp)
        plane_shape = p.createCollisionShape(pybullet.GEOM_PLANE)
        self._plane = p.createMultiBody(0, plane_shape)
        p.changeDynamics(self._plane, -1, lateralFriction=self.config.floor_friction)
        self._body = p.loadURDF(
            str(urdf_path(self.model)),
            basePosition=[0, 0, 0 if self.model.planar else 1],
            flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
            useFixedBase=self.model.planar,
        )
        index = {p.getJointInfo(self._body, j)[1].decode(): j for j in range(p.getNumJoints(self._body))}
        self._joint_ids = [index[name.replace("/", "_")] for name in self.model.joint_names]
        # a planar root is the child of the last planar joint; a floating one is the base (-1)
        self._planar_ids = [index[name] for name, _, _ in PLANAR_JOINTS] if self.model.planar else []
        self._root = self._planar_ids[-1] if self.model.planar else -1
        # friction on every link, each in a call of its own: PyBullet 3.2.7 drops a lateralFriction
        # given in the same call as maxJointVelocity (the links kept its default 0.5)
        for link in range(-1, p.getNumJoints(self._body)):
            p.changeDynamics(self._body, link, lateralFriction=self.config.link_friction)
        for j, joint in zip(self._joint_ids, self.model.joints):
            p.changeDynamics(
                self._body,
                j,
                # PyBullet's velocity cap (one per body) out of the way: a joint it clamps gains
                # energy from nowhere (the Hopper flew to 3-14 m on it); each position-controlled
                # joint meets its own top speed in the torque-speed line
                maxJointVelocity=VELOCITY_CAP,
                jointLowerLimit=joint.lower,
                jointUpperLimit=joint.upper,
            )
        if self._torque_control:
            # a torque motor's joint keeps its MJCF's passive damping (PyBullet's loader drops it):
            # without it a light link in flight spins past its limit and the limit's correction
            # adds energy (the Hopper gained 162 J in a control step); a call of its own, as above
            for j, joint in zip(self._joint_ids, self.model.joints):
                p.changeDynamics(self._body, j, jointDamping=joint.actuator.damping)
        # PyBullet's own joint motors off (the planar root's too): the actuator model applies
        # every torque itself
        free = self._joint_ids + self._planar_ids
        p.setJointMotorControlArray(self._body, free, pybullet.VELOCITY_CONTROL, forces=[0.0] * len(free))
        # the physics step: the configured one, divided where a light joint needs it
        configured = max(1, round(self.config.physics_hz / self.config.control_hz))
        self.n_substeps = self.actuators.stable_substeps(
            self._effective_inertias(), self.config.control_hz, configured
        )
        self.physics_hz = self.config.control_hz * self.n_substeps
        p.setTimeStep(1.0 / self.physics_hz)
        self._ready = False

    def _effective_inertias(self) -> np.ndarray:
        """Each actuated joint's lightest effective inertia (kg*m^2) over its working range, with
        the rest of the body free (a floating base included): 1 / (M^-1)_ii of PyBullet's
        joint-space mass matrix M, the inertia a torque on that joint alone meets in flight, at
        each of `_working_poses`. A foot on the ground only adds to it, so this is the light case
        the step must handle. (At the stand pose alone a short upper segment's shoulder read
        heavier than it is with its lower segment folded in, and chattered on 4.4 % of steps.)"""
        assert self.model is not None
        p, body = self._client, self._body
        movable = [
            j for j in range(p.getNumJoints(body)) if p.getJointInfo(body, j)[2] != pybullet.JOINT_FIXED
        ]
        columns = [movable.index(j) - len(movable) for j in self._joint_ids]  # from the end: after the base's
        lightest = np.full(len(self._joint_ids), np.inf)
        for pose in self._working_poses():
            positions = dict(zip(self._joint_ids, pose.tolist()))
            mass_matrix = np.array(p.calculateMassMatrix(body, [positions.get(j, 0.0) for j in movable]))
            lightest = np.minimum(lightest, 1.0 / np.diag(np.linalg.inv(mass_matrix))[columns])
        return lightest

    def _working_poses(self) -> Iterator[np.ndarray]:
        """The stand pose and, on a robot of limbs, every corner and middle of the action range
        taken alike on all limbs (each joint of a limb at -1, 0 or +1: 27 poses for Daisy's three
        joints a leg). A planar body's joints differ one from the next: its stand pose alone."""
        assert self.model is not None
        yield self.model.stand_pose
        if not self.model.limbs:
            return
        kinds = [name.split("/", 1)[1] for name in self.model.joint_names]
        kind_of = [sorted(set(kinds), key=kinds.index).index(kind) for kind in kinds]
        for levels in itertools.product((-1.0, 0.0, 1.0), repeat=max(kind_of) + 1):
            yield self.model.action_to_positions(np.array(levels)[kind_of])

    def close(self) -> None:
        if self._client is not None:
            self._client.disconnect()
            self._client = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: the client may be gone already
            pass

    # episodes ----------------------------------------------------------------------------
    def reset(self, seed: int) -> tuple[np.ndarray, dict[str, Any]]:
        """Randomised start state from `seed`: joint noise, a small drop, yaw noise."""
        if self.model is None:
            raise AdapterError(f"{self.robot} simulation: reset() before mount(design)")
        rng = np.random.default_rng(seed)
        p, model, cfg = self._client, self.model, self.config
        noise = rng.uniform(-cfg.start_joint_noise, cfg.start_joint_noise, model.n_joints)
        start = np.clip(model.stand_pose + noise, model.lower_limits, model.upper_limits)
        # and clear of the ground in the start pose itself: a foot the noise puts into the ground
        # is thrown out by the contact (the Hopper's first physics step gained up to 290 J so)
        height = max(
            model.standing_height() + cfg.start_drop_height, model.standing_height(start) + START_CLEARANCE
        )
        if model.planar:  # x, z and pitch: it cannot turn
            for j, q in zip(self._planar_ids, (0.0, height, 0.0)):
                p.resetJointState(self._body, j, q, 0.0)
        else:
            yaw = rng.uniform(-cfg.start_yaw_noise, cfg.start_yaw_noise)
            p.resetBasePositionAndOrientation(
                self._body, [0, 0, height], p.getQuaternionFromEuler([0, 0, yaw])
            )
            p.resetBaseVelocity(self._body, [0, 0, 0], [0, 0, 0])
        for j, q in zip(self._joint_ids, start):
            p.resetJointState(self._body, j, float(q), 0.0)
        if cfg.settle_steps:
            self._settle()
        self._targets = start.tolist()
        self._torques = [0.0] * model.n_joints
        self._ready = True
        self._joint_states = p.getJointStates(self._body, self._joint_ids)
        self._start_yaw = euler_from_quaternion(self._root_state()[1])[2]  # yaw is observed from here
        return self._observe()

    def _settle(self) -> None:
        """Let the body fall and come to rest at low gravity, each joint held at its start angle
        by its motor (a velocity motor at zero speed, up to the joint's effort limit), then
        release the joints and restore gravity: the paper's code starts its Half-Cheetah so."""
        p, joints, n = self._client, self._joint_ids, len(self._joint_ids)
        assert self.model is not None
        p.setGravity(0, 0, -self.config.settle_gravity)
        held = self.model.effort_limits.tolist()
        p.setJointMotorControlArray(
            self._body, joints, pybullet.VELOCITY_CONTROL, targetVelocities=[0.0] * n, forces=held
        )
        for _ in range(self.config.settle_steps * self.n_substeps):
            p.stepSimulation()
        p.setJointMotorControlArray(self._body, joints, pybullet.VELOCITY_CONTROL, forces=[0.0] * n)
        p.setGravity(0, 0, -GRAVITY)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        if not self._ready or self.model is None:
            raise AdapterError(f"{self.robot} simulation: step() before reset()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.spec.n_act,):
            raise AdapterError(
                f"{self.robot} simulation: action must have shape ({self.spec.n_act},), got {action.shape}"
            )
        # plain Python from here to the observation: at 3-18 joints numpy's calls cost more than
        # the arithmetic, and this runs at every control step
        values = action.tolist()
        if not all(map(math.isfinite, values)):
            raise AdapterError(f"{self.robot} simulation: action contains NaN or inf")
        n_clipped = sum(1 for a in values if abs(a) > 1.0)
        calls, body, joints = self._calls, self._body, self._joint_ids
        if self._torque_control:  # held for every physics step of the control step, as the paper's code
            self._torques = self.model.joint_torques(values)
            for _ in range(self.n_substeps):
                calls.apply_torques(body, joints, pybullet.TORQUE_CONTROL, forces=self._torques)
                calls.step()
            self._joint_states = calls.joint_states(body, joints)
            observation, info = self._observe()
            info["n_clipped"] = n_clipped
            return observation, info
        commanded = self.model.joint_targets(values)
        dt = 1.0 / self.physics_hz
        follow = self.actuators.follow
        ramp = self.config.rate_limit_targets
        targets, states = self._targets, self._joint_states  # the states the last observation read
        extra = self._feedforward_efforts(states)
        for _ in range(self.n_substeps):
            targets, self._torques = follow(targets if ramp else commanded, commanded, states, dt, extra)
            calls.apply_torques(body, joints, pybullet.TORQUE_CONTROL, forces=self._torques)
            calls.step()
            states = calls.joint_states(body, joints)
        self._targets, self._joint_states = targets, states
        observation, info = self._observe()
        info["n_clipped"] = n_clipped
        return observation, info

    def _feedforward_efforts(self, states: Any) -> list[float] | None:
        """The description's feed-forward efforts for this control step, from the joints' states
        and the chassis's tilt at its start, as the last observation read them (held over its
        physics steps, as a command is)."""
        if self._feedforward is None:
            return None
        return self._feedforward.efforts_at(
            np.array([state[0] for state in states]), self._orientation
        ).tolist()

    def _observe(self) -> tuple[np.ndarray, dict[str, Any]]:
        """The observations (joint positions, velocities, then the base values the description
        lists) and the info dict (base pose, termination, joint torques)."""
        assert self.model is not None
        states = self._joint_states
        position, orientation, linear, angular = self._root_state()
        self._orientation = orientation  # where the next control step's feed-forward starts from
        pose = (*position, *orientation)
        observation = build_observation(
            self.model,
            [s[0] for s in states],
            [s[1] for s in states],
            pose,
            linear,
            angular,
            self._start_yaw,
        )
        chassis_contact = bool(self._calls.contacts(self._body, self._plane, self._root, -1))
        flipped = self.task.flipped(orientation)
        terminated = (self.config.terminate_on_flip and flipped) or (
            self.config.terminate_on_chassis_contact and chassis_contact
        )
        info = {
            "base_pose": np.array(pose),
            "terminated": bool(terminated),
            "flipped": flipped,
            "chassis_contact": chassis_contact,
            "joint_torques": np.array(self._torques),
            "n_clipped": 0,
        }
        return observation, info

    def _root_state(self) -> tuple[Any, Any, Any, Any]:
        """The root link's world position, orientation (x, y, z, w), linear and angular velocity."""
        calls = self._calls
        if self._root == -1:
            return (*calls.base_pose(self._body), *calls.base_velocity(self._body))
        state = calls.link_state(self._body, self._root, computeLinkVelocity=1)
        return state[4], state[5], state[6], state[7]

    # model queries used by tests and recordings --------------------------------------------
    def link_world_frames(self) -> dict[str, np.ndarray]:
        """World 4x4 transform of every URDF link frame as PyBullet reports it."""
        assert self.model is not None
        p = self._client
        frames = {}
        position, orientation, _, _ = self._root_state()
        frames[self.model.description.root] = _pose_matrix(position, orientation, p)
        for j, joint in zip(self._joint_ids, self.model.joints):
            state = p.getLinkState(self._body, j, computeForwardKinematics=True)
            frames[joint.child] = _pose_matrix(state[4], state[5], p)
        return frames

    def total_mass(self) -> float:
        """The robot's mass as PyBullet has it (a planar root's carriages left out)."""
        p = self._client
        return sum(p.getDynamicsInfo(self._body, j)[0] for j in [self._root, *self._joint_ids])


class _BoundCalls(NamedTuple):
    """The PyBullet calls of the control loop, bound to one client once: a BulletClient looks
    each one up anew on every call, which costs more than some of the calls."""

    joint_states: Callable[..., Any]
    apply_torques: Callable[..., Any]
    step: Callable[..., Any]
    link_state: Callable[..., Any]
    base_pose: Callable[..., Any]
    base_velocity: Callable[..., Any]
    contacts: Callable[..., Any]

    @classmethod
    def of(cls, p: Any) -> _BoundCalls:
        return cls(
            p.getJointStates,
            p.setJointMotorControlArray,
            p.stepSimulation,
            p.getLinkState,
            p.getBasePositionAndOrientation,
            p.getBaseVelocity,
            p.getContactPoints,
        )


def _pose_matrix(position: Any, orientation: Any, p: Any) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, :3] = np.array(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
    matrix[:3, 3] = position
    return matrix
