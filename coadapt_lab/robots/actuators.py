"""The actuators of a robot, as the simulation runs them and a robot meets them.

A torque-controlled joint (the paper's planar tasks) applies its action times its effort limit
(RobotModel.joint_torques). A position-controlled one (Daisy) follows HEBI's position controller (hardware/daisy/robot.toml, from Daisy's
gains18.xml): an explicit torque `kp * (target - q) - damping * dq`, clipped to the controller's
output limit and, in the direction the joint moves, to the motor's torque-speed line (peak torque
at rest, none at top speed, braking beyond it: a load cannot drive a geared motor much past its
top speed). Against the motion only the output limit applies. The commanded target itself moves towards
each new command at no more than the joint's top speed, as a real command stream would: a policy
cannot ask a joint to jump a radian in one 50 ms step.

An explicit torque is only as good as the physics step it is held for. On a light segment the
torque-speed line's slope (peak torque / top speed) and the controller's gains act as a damping
and a spring far stiffer than a 240 Hz step can integrate: the joint's speed flips sign at every
step ("chatter"), energy appears from nowhere. `stable_substeps` divides each control step finely
enough for every joint, from the joint's effective inertia; HEBI's modules close the loop in
firmware at about 1 kHz, so a finer step is closer to the robot, not further from it.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from coadapt_lab.robots.model import RobotModel

LINE_STEP_LIMIT = 1.9  # (peak / top speed) * h / I: below the explicit damping's limit of 2
CONTROLLER_STEP_LIMIT = 0.5  # (kp * h^2 + damping * h) / I
# damping * h / I of a torque motor's joint (its passive damping, an explicit torque in PyBullet):
# below 1 a joint's speed decays without flipping sign. The paper's Half-Cheetah at its own step: 0.86
PASSIVE_DAMPING_STEP_LIMIT = 1.0
# rad/s: the most a joint's full torque may change its free speed in one physics step. The paper's
# own Half-Cheetah under its torque control reaches 27 (the front foot, 0.0165 / 4 s steps): no
# design is stepped more coarsely than that
TORQUE_STEP_LIMIT = 30.0
MAX_SUBSTEPS = 96  # 1,920 Hz at 20 Hz control: enough for every design of Daisy's space


@dataclass(frozen=True)
class Actuators:
    """Per-joint gains and limits, arrays of shape (n_joints,)."""

    kp: np.ndarray  # N*m/rad
    damping: np.ndarray  # N*m*s/rad: the position controller's, or a torque motor's joint's passive damping
    effort_limit: np.ndarray  # N*m
    peak_torque: np.ndarray  # N*m
    max_speed: np.ndarray  # rad/s
    torque_control: np.ndarray  # bool: the action is the torque (no position controller)

    @classmethod
    def of(cls, model: RobotModel) -> Actuators:
        actuators = [j.actuator for j in model.joints]
        return cls(
            kp=np.array([a.position_kp for a in actuators]),
            damping=np.array([a.damping for a in actuators]),
            effort_limit=np.array([a.effort_limit for a in actuators]),
            peak_torque=np.array([a.peak_torque for a in actuators]),
            max_speed=np.array([a.max_speed for a in actuators]),
            torque_control=np.array([a.control == "torque" for a in actuators]),
        )

    def stable_substeps(self, inertias: np.ndarray, control_hz: float, at_least: int) -> int:
        """The physics steps per control step that integrate every joint's controller stably:
        at least `at_least`, more where a joint's effective inertia (kg*m^2, about its axis with the
        rest of the body free) is too light for the step h. Semi-implicit Euler on I*dv = tau*h
        keeps a damping c from flipping the speed's sign while c*h/I < 1 and is stable while it
        is below 2; the torque-speed line is a damping of peak/top, allowed up to
        LINE_STEP_LIMIT. The controller's spring and damping together, (kp*h^2 + damping*h)/I, are
        held to CONTROLLER_STEP_LIMIT, which keeps their response well below the step's rate (the
        limits are measured by bench/physics_audit.py: chatter below 2 % on every design). A torque
        motor's joint has no controller, only its passive damping, held to
        PASSIVE_DAMPING_STEP_LIMIT (no sign flip), so the paper's planar bodies keep its step.
        Whatever the control, a joint's full torque may change its speed by at most
        TORQUE_STEP_LIMIT in one step (a light segment under a torque motor: the Hopper with short
        segments gained 880 kJ in one control step at 242 Hz)."""
        line = self.peak_torque / self.max_speed
        n = max(1, at_least)
        while True:
            h = 1.0 / (control_hz * n)
            line_ok = np.all(line * h / inertias <= LINE_STEP_LIMIT)
            controller_ok = np.all(
                np.where(
                    self.torque_control,
                    self.damping * h / inertias <= PASSIVE_DAMPING_STEP_LIMIT,
                    (self.kp * h * h + self.damping * h) / inertias <= CONTROLLER_STEP_LIMIT,
                )
            )
            torque_ok = np.all(self.effort_limit * h / inertias <= TORQUE_STEP_LIMIT)
            if (line_ok and controller_ok and torque_ok) or n >= MAX_SUBSTEPS:
                return n
            n += 1

    @functools.cached_property
    def _per_joint(self) -> tuple[tuple[float, float, float, float, float], ...]:
        """(kp, damping, output limit, peak torque, top speed) of each joint as Python floats."""
        columns = (self.kp, self.damping, self.effort_limit, self.peak_torque, self.max_speed)
        return tuple(zip(*(column.tolist() for column in columns)))

    # Runs at every physics step of the simulation, joint by joint in plain Python and in one pass:
    # for the 3 to 18 joints of a robot that is several times faster than numpy's calls.
    def follow(
        self,
        targets: Iterable[float],
        commanded: Iterable[float],
        joint_states: Iterable[Sequence[float]],
        dt: float,
        feedforward: Sequence[float] | None = None,
    ) -> tuple[list[float], list[float]]:
        """One physics step of the controllers: each joint's target moved from `targets` towards
        `commanded` by at most `dt` seconds at its top speed, and the torque (N*m) each
        controller applies for that target at the joint's state (position in rad, speed in rad/s,
        anything after: PyBullet's getJointStates), with `feedforward` efforts (N*m) added
        before the output limit as a module adds a commanded effort. Targets equal to the
        commands do not move."""
        moved, torques = [], []
        extras = feedforward if feedforward is not None else (0.0,) * len(self._per_joint)
        for (kp, damping, limit, peak, top), now, wanted, state, extra in zip(
            self._per_joint, targets, commanded, joint_states, extras
        ):
            change, reach = wanted - now, top * dt
            target = now + (reach if change > reach else -reach if change < -reach else change)
            position, velocity = state[0], state[1]
            torque = kp * (target - position) - damping * velocity + extra
            torque = limit if torque > limit else -limit if torque < -limit else torque
            if velocity:
                # most torque along the motion: the torque-speed line, negative (braking) past top speed
                along = peak * (1.0 - abs(velocity) / top)
                along = -limit if along < -limit else along
                if velocity > 0 and torque > along:
                    torque = along
                elif velocity < 0 and torque < -along:
                    torque = -along
            moved.append(target)
            torques.append(torque)
        return moved, torques
