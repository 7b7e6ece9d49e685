"""A watch on every physics step of a simulated robot: whether the step is fine enough for its
joints (chatter: a joint's speed change flipping sign by more than 1 rad/s each way on
consecutive steps), energy the body gains beyond the motors' work (energy from nowhere), and how
fast each joint turns against its own top speed. bench/physics_audit.py runs it across each
robot's design space; the tests hold the simulation to it. It reads the adapter through its bound
PyBullet calls, so the simulation it watches runs exactly as it would unwatched."""

from __future__ import annotations

import numpy as np

from coadapt_lab.adapters.pybullet_sim import GRAVITY, PyBulletSimAdapter

CHATTER_SPEED_CHANGE = 1.0  # rad/s each way


class PhysicsProbe:
    """Watches every physics step of an adapter through its bound PyBullet calls (the torques it
    applies, each physics step it takes): chatter, energy beyond the motors' work, joint speeds."""

    def __init__(self, adapter: PyBulletSimAdapter):
        self.adapter = adapter
        p, body = adapter._client, adapter._body
        self.links = list(range(p.getNumJoints(body)))
        dynamics = [p.getDynamicsInfo(body, link) for link in [-1, *self.links]]
        self.masses = np.array([d[0] for d in dynamics])
        self.inertias = np.array([d[2] for d in dynamics])  # principal, in each link's inertial frame
        self.top_speeds = adapter.actuators.max_speed
        self._calls = adapter._calls
        adapter._calls = self._calls._replace(apply_torques=self._apply, step=self._step)
        self.physics_steps = self.chatter_steps = 0
        self.fastest = 0.0
        self.control_step_excess: list[float] = []
        self._excess = 0.0
        self._torques: list[float] = []

    def release(self) -> None:
        """The adapter's own calls back: it runs unwatched from here."""
        self.adapter._calls = self._calls

    def start(self) -> None:
        """After a reset: the state every later step is measured from."""
        states = self._calls.joint_states(self.adapter._body, self.adapter._joint_ids)
        self._positions = np.array([s[0] for s in states])
        self._speeds = np.array([s[1] for s in states])
        self._last_change = np.zeros_like(self._speeds)
        self._energy = self.energy()

    def end_control_step(self) -> None:
        self.control_step_excess.append(self._excess)
        self._excess = 0.0

    @property
    def chatter_share(self) -> float:
        """The share of physics steps at which some joint chattered."""
        return self.chatter_steps / max(1, self.physics_steps)

    @property
    def largest_excess(self) -> float:
        """The most energy (J) the body gained beyond the motors' work in one control step."""
        return max(self.control_step_excess, default=0.0)

    def energy(self) -> float:
        """Kinetic and potential energy (J) of every link of the body."""
        p, body = self.adapter._client, self.adapter._body
        position, orientation = p.getBasePositionAndOrientation(body)
        linear, angular = p.getBaseVelocity(body)
        frames = [(position, orientation, linear, angular)]
        frames += [(s[0], s[1], s[6], s[7]) for s in p.getLinkStates(body, self.links, computeLinkVelocity=1)]
        total = 0.0
        for (com, rotation, v, w), mass, inertia in zip(frames, self.masses, self.inertias):
            if mass == 0.0:  # a fixed base
                continue
            axes = np.array(p.getMatrixFromQuaternion(rotation)).reshape(3, 3)
            w_local = axes.T @ np.asarray(w)
            total += 0.5 * mass * float(np.dot(v, v)) + 0.5 * float(w_local @ (np.asarray(inertia) * w_local))
            total += mass * GRAVITY * com[2]
        return total

    def _apply(self, body: int, joints: list[int], mode: int, forces: list[float]) -> None:
        self._torques = forces
        self._calls.apply_torques(body, joints, mode, forces=forces)

    def _step(self) -> None:
        """One physics step, then the joints' states read afresh (the adapter itself may read
        them only once per control step)."""
        self._calls.step()
        adapter = self.adapter
        states = self._calls.joint_states(adapter._body, adapter._joint_ids)
        positions = np.array([s[0] for s in states])
        speeds = np.array([s[1] for s in states])
        change = speeds - self._speeds
        flips = ((change > CHATTER_SPEED_CHANGE) & (self._last_change < -CHATTER_SPEED_CHANGE)) | (
            (change < -CHATTER_SPEED_CHANGE) & (self._last_change > CHATTER_SPEED_CHANGE)
        )
        self.physics_steps += 1
        self.chatter_steps += bool(flips.any())
        self.fastest = max(self.fastest, float(np.max(np.abs(speeds) / self.top_speeds)))
        work = float(np.dot(self._torques, positions - self._positions))
        energy = self.energy()
        self._excess += energy - self._energy - work
        self._positions, self._speeds, self._last_change, self._energy = positions, speeds, change, energy


def watch_random_actions(adapter: PyBulletSimAdapter, seed: int) -> tuple[PhysicsProbe, np.ndarray]:
    """One episode of uniform random actions on the mounted design, watched; and its base poses."""
    probe = PhysicsProbe(adapter)
    rng = np.random.default_rng(seed)
    poses = [adapter.reset(seed)[1]["base_pose"]]
    probe.start()
    for _ in range(adapter.spec.episode_steps):
        poses.append(adapter.step(rng.uniform(-1, 1, adapter.spec.n_act))[1]["base_pose"])
        probe.end_control_step()
    probe.release()
    return probe, np.array(poses)
