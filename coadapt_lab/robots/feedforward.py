"""The feed-forward efforts HEBI's own Daisy controller adds to each module's position loop
(HebiRobotics/hebi-python-examples, kits/daisy/components/leg.py and hexapod.py): the weight of
the leg's own links (gravity compensation), and its foot's share of the body's weight through the
leg's Jacobian, shared over the feet that are down in inverse proportion to their horizontal
distance from the body's vertical axis. Without it a position loop holds the body only by
sagging (gains18's kp: the stock Daisy stands 57 mm below its nominal height in the simulation).

Which feet are down: the kit takes it from its gait; a learned policy has none, so it is read from
the measured angles and the chassis's tilt, the same on the robot and in the simulation: the feet
within STANCE_BAND of the lowest, and never fewer than the lowest three (a share taken from the
policy's commanded feet instead put the whole weight on one or two legs whenever its targets
spread and pushed the body over: docs/task.md, "Does it learn to walk?"). A chassis down on the
ground (within CHASSIS_DOWN of the lowest foot's sole) carries the body itself: no foot gets a
share then, or the legs push the feet into the ground against the chassis (a short-shanked
design's light lower segments chattered on 5.5 % of physics steps so)."""

from __future__ import annotations

import numpy as np

from coadapt_lab.robots.leg_statics import Legs, LegState
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.rotations import quat_to_matrix

GRAVITY = 9.81  # m/s^2
STANCE_BAND = 0.02  # m: a foot this close to the lowest carries a share
MIN_STANCE = 3  # the lowest feet that always carry: the fewest that hold a body up
CHASSIS_DOWN = 0.005  # m: a chassis this close to the lowest foot's sole is on the ground


class StanceFeedForward:
    """Per-joint feed-forward efforts (N*m, the joints' order) for a legged robot's position
    loops, from its measured joint angles and the direction of gravity in its chassis frame."""

    def __init__(self, model: RobotModel):
        self.model = model
        self.legs = Legs(model)

    @classmethod
    def of(cls, model: RobotModel) -> StanceFeedForward | None:
        """The feed-forward the robot's description asks for (`[robot] feedforward`), or None."""
        return cls(model) if model.description.feedforward == "stance-weight" else None

    def efforts_at(self, positions: np.ndarray, orientation: np.ndarray | None) -> np.ndarray:
        """`efforts` for a chassis at `orientation` (x, y, z, w in the world; None: level), as
        both adapters read it from their pose."""
        rotation = np.eye(3) if orientation is None else quat_to_matrix(np.asarray(orientation, dtype=float))
        return self.efforts(positions, rotation.T @ [0.0, 0.0, -GRAVITY])

    def efforts(self, positions: np.ndarray, gravity: np.ndarray) -> np.ndarray:
        """positions: (n_joints,) rad; gravity: (3,) m/s^2 in the chassis frame (level: (0, 0, -9.81))."""
        legs = self.legs
        efforts = np.zeros(self.model.n_joints)
        efforts[legs.index] = self.leg_efforts(
            legs.state(np.asarray(positions, dtype=float)[legs.index]), gravity
        )
        return efforts

    def leg_efforts(self, state: LegState, gravity: np.ndarray, down: np.ndarray | None = None) -> np.ndarray:
        """The same, (legs, joints), for legs already placed; `down` (legs,) bool says which
        feet are on the ground where that is known (the support check's pinned feet), instead of
        reading it from their heights."""
        legs = self.legs
        up = -gravity / np.linalg.norm(gravity)
        heights = state.feet @ up
        torques = -legs.gravity_torques(state, gravity)
        sole = heights.min() - self.model.foot_radius  # the lowest foot's, along up
        if self.model.root_lowest(up) - sole > CHASSIS_DOWN:  # the chassis clear of the ground
            stance = (
                (heights <= heights.min() + STANCE_BAND) | (heights <= np.sort(heights)[MIN_STANCE - 1])
                if down is None
                else down
            )
            across = np.linalg.norm(state.feet - heights[:, None] * up, axis=1)  # from the body's axis
            shares = np.where(stance, 1.0 / np.maximum(across, 1e-6), 0.0)
            pushes = (shares / shares.sum())[:, None] * (legs.total_mass * np.linalg.norm(gravity)) * up
            # each leg's statics: motor, weight and ground torques (rows . the ground's force) sum to zero
            torques -= np.einsum("ljk,lk->lj", state.jacobians(), pushes)
        return torques
